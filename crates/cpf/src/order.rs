//! The order in which the coordinate particle filter samples its blocks
//! within a frame: the paper's open question.
//!
//! * [`BlockOrder::Fixed`]: the blocks' own order, every frame (the paper).
//! * [`BlockOrder::Random`]: a fresh uniformly random permutation every
//!   frame, drawn from a stream keyed by (seed, frame).
//! * [`BlockOrder::Auto`]: most informative blocks first, learned online.
//!   After every block the filter measures how much that block's likelihood
//!   concentrated the weights, `ln(ESS_before / ESS_after)` (0 for a block
//!   that tells the particles nothing, e.g. a hidden object's; large for a
//!   visible object's coordinate with a large prediction error); each
//!   block's score is an exponential moving average of it over frames
//!   ([`AUTO_SMOOTHING`]), and each frame samples the blocks by decreasing
//!   score (ties, and the first frame, in the fixed order).
//!
//! * [`BlockOrder::Model`]: the model ranks the groups each frame
//!   ([`Model::group_priorities`](crate::Model::group_priorities)).
//!
//! All three reorder whole groups ([`Blocks::with_groups`]; by default every block
//! is its own group) and keep a group's blocks together: `Random` permutes
//! the groups and keeps the blocks' order inside each; `Auto` ranks the
//! groups by the sum of their blocks' scores and the blocks inside a group
//! by their own.
//!
//! Why informative first: a block is weighted with the likelihood of the
//! *partial* state, in which the coordinates not sampled yet sit at their
//! predicted value. The blocks whose coordinates carry the largest
//! prediction error are the ones whose likelihood discriminates most, and
//! they also bias every other block's partial likelihood the most while
//! they stay unsampled. Sampling (and resampling on) them first lets the
//! later blocks be scored against a state that is already close.

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::FilterError;
use crate::blocks::Blocks;
use crate::rng::hash2;

/// Weight of the newest frame in [`BlockOrder::Auto`]'s moving average of
/// each block's information.
pub const AUTO_SMOOTHING: f64 = 0.3;

/// How the blocks are ordered in each frame (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BlockOrder {
    /// The blocks' own order, every frame (the paper; the default).
    #[default]
    Fixed,
    /// A new random permutation every frame.
    Random,
    /// Most informative first, learned online from each block's ESS drop.
    Auto,
    /// The model ranks the groups each frame
    /// ([`Model::group_priorities`](crate::Model::group_priorities); the
    /// depth tracker: nearest box first, so occluders are sampled before
    /// what they hide).
    Model,
}

impl BlockOrder {
    /// Every order, in a fixed order.
    pub const ALL: [BlockOrder; 4] = [
        BlockOrder::Fixed,
        BlockOrder::Random,
        BlockOrder::Auto,
        BlockOrder::Model,
    ];

    /// Lower-case name: `fixed`, `random`, `auto`, `model`.
    pub fn name(self) -> &'static str {
        match self {
            BlockOrder::Fixed => "fixed",
            BlockOrder::Random => "random",
            BlockOrder::Auto => "auto",
            BlockOrder::Model => "model",
        }
    }
}

impl std::fmt::Display for BlockOrder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for BlockOrder {
    type Err = FilterError;

    /// Parses a [`BlockOrder::name`].
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        BlockOrder::ALL
            .into_iter()
            .find(|o| o.name() == s.trim())
            .ok_or_else(|| {
                FilterError::InvalidParameter(format!(
                    "unknown block order {s:?} (expected fixed, random, auto or model)"
                ))
            })
    }
}

/// The per-filter state of a block order: this frame's permutation and, for
/// [`BlockOrder::Auto`], the learned scores.
#[derive(Debug, Clone, Default)]
pub(crate) struct OrderState {
    /// Block ids in this frame's sampling order.
    pub order: Vec<usize>,
    /// Per block id: moving average of `ln(ESS_before / ESS_after)`.
    score: Vec<f64>,
    /// Per block id: whether `score` has been measured yet.
    seen: Vec<bool>,
}

impl OrderState {
    /// Fills [`OrderState::order`] for `frame`.
    ///
    /// `priorities` (for [`BlockOrder::Model`]): per group id, higher first.
    pub fn plan(
        &mut self,
        kind: BlockOrder,
        blocks: &Blocks,
        seed: u64,
        frame: u64,
        priorities: Option<&[f64]>,
    ) {
        let n = blocks.len();
        self.order.clear();
        self.order.extend(0..n);
        if self.score.len() != n {
            self.score = vec![0.0; n];
            self.seen = vec![false; n];
        }
        if kind == BlockOrder::Fixed {
            return;
        }
        // Groups in order of first appearance; `slot[b]` = block b's group.
        let mut ids: Vec<usize> = Vec::new();
        let slot: Vec<usize> = (0..n)
            .map(|b| {
                let g = blocks.group(b);
                ids.iter().position(|&x| x == g).unwrap_or_else(|| {
                    ids.push(g);
                    ids.len() - 1
                })
            })
            .collect();
        // rank[g]: where group g goes (lower first).
        let mut rank: Vec<f64> = (0..ids.len()).map(|g| g as f64).collect();
        match kind {
            BlockOrder::Fixed => {}
            BlockOrder::Model => {
                let Some(p) = priorities.filter(|p| ids.iter().all(|&g| g < p.len())) else {
                    return;
                };
                let mut by_priority: Vec<usize> = (0..ids.len()).collect();
                by_priority.sort_by(|&a, &b| p[ids[b]].total_cmp(&p[ids[a]]));
                for (r, &g) in by_priority.iter().enumerate() {
                    rank[g] = r as f64;
                }
            }
            BlockOrder::Random => {
                let mut rng = ChaCha8Rng::seed_from_u64(hash2(hash2(0x0BDE_5EED, seed), frame));
                rank.shuffle(&mut rng);
            }
            BlockOrder::Auto => {
                let mut sum = vec![0.0; ids.len()];
                for b in 0..n {
                    sum[slot[b]] += self.score[b];
                }
                // Stable: ties keep the fixed order.
                let mut by_score: Vec<usize> = (0..ids.len()).collect();
                by_score.sort_by(|&a, &b| sum[b].total_cmp(&sum[a]));
                for (r, &g) in by_score.iter().enumerate() {
                    rank[g] = r as f64;
                }
            }
        }
        let score = &self.score;
        let within = |a: usize, b: usize| match kind {
            BlockOrder::Auto => score[b].total_cmp(&score[a]),
            _ => std::cmp::Ordering::Equal,
        };
        // Stable: a group's blocks keep their fixed order unless `Auto`
        // ranks them.
        self.order.sort_by(|&a, &b| {
            rank[slot[a]]
                .total_cmp(&rank[slot[b]])
                .then_with(|| within(a, b))
        });
    }

    /// Records block `id`'s information `ln(ess_before / ess_after)`.
    pub fn observe(&mut self, id: usize, ess_before: f64, ess_after: f64) {
        if !(ess_before > 0.0 && ess_after > 0.0) {
            return;
        }
        let info = (ess_before / ess_after).ln().max(0.0);
        if self.seen[id] {
            self.score[id] += AUTO_SMOOTHING * (info - self.score[id]);
        } else {
            self.score[id] = info;
            self.seen[id] = true;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn per(n: usize) -> Blocks {
        Blocks::per_coordinate(n).unwrap()
    }

    #[test]
    fn names_parse_back() {
        for o in BlockOrder::ALL {
            assert_eq!(o.name().parse::<BlockOrder>().unwrap(), o);
        }
        assert!("best".parse::<BlockOrder>().is_err());
    }

    #[test]
    fn random_is_a_permutation_keyed_by_seed_and_frame() {
        let mut s = OrderState::default();
        s.plan(BlockOrder::Random, &per(20), 3, 7, None);
        let a = s.order.clone();
        let mut sorted = a.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..20).collect::<Vec<_>>());
        s.plan(BlockOrder::Random, &per(20), 3, 7, None);
        assert_eq!(s.order, a);
        s.plan(BlockOrder::Random, &per(20), 3, 8, None);
        assert_ne!(s.order, a);
    }

    #[test]
    fn auto_puts_informative_blocks_first_and_starts_fixed() {
        let mut s = OrderState::default();
        s.plan(BlockOrder::Auto, &per(4), 0, 0, None);
        assert_eq!(s.order, [0, 1, 2, 3]);
        // Block 2 halves the ESS, block 3 divides it by 4, others nothing.
        for (id, after) in [(0, 100.0), (1, 100.0), (2, 50.0), (3, 25.0)] {
            s.observe(id, 100.0, after);
        }
        s.plan(BlockOrder::Auto, &per(4), 0, 1, None);
        assert_eq!(s.order, [3, 2, 0, 1]);
        // The average moves towards new evidence by AUTO_SMOOTHING.
        for _ in 0..20 {
            s.observe(0, 100.0, 10.0);
        }
        s.plan(BlockOrder::Auto, &per(4), 0, 2, None);
        assert_eq!(s.order[0], 0);
        s.plan(BlockOrder::Fixed, &per(4), 0, 3, None);
        assert_eq!(s.order, [0, 1, 2, 3]);
    }

    #[test]
    fn groups_stay_together() {
        // Three objects of two blocks each.
        let blocks = per(6).with_groups(vec![0, 0, 1, 1, 2, 2]).unwrap();
        let together = |o: &[usize]| {
            o.chunks(2)
                .all(|c| blocks.group(c[0]) == blocks.group(c[1]) && c[0] < c[1])
        };
        let mut s = OrderState::default();
        let mut seen = std::collections::HashSet::new();
        for frame in 0..30 {
            s.plan(BlockOrder::Random, &blocks, 1, frame, None);
            assert!(together(&s.order), "{:?}", s.order);
            seen.insert(s.order.clone());
        }
        assert!(seen.len() > 1);
        // Object 2's blocks tell the most, then object 0's; inside object 2
        // its second block more than its first.
        for (id, after) in [
            (0, 50.0),
            (1, 90.0),
            (2, 100.0),
            (3, 100.0),
            (4, 60.0),
            (5, 10.0),
        ] {
            s.observe(id, 100.0, after);
        }
        s.plan(BlockOrder::Auto, &blocks, 1, 0, None);
        assert_eq!(s.order, [5, 4, 0, 1, 2, 3]);
        // The model ranks object 1 first, then 2; a short vector or none
        // keeps the fixed order.
        s.plan(BlockOrder::Model, &blocks, 1, 0, Some(&[0.0, 2.0, 1.0]));
        assert_eq!(s.order, [2, 3, 4, 5, 0, 1]);
        s.plan(BlockOrder::Model, &blocks, 1, 0, Some(&[0.0, 2.0]));
        assert_eq!(s.order, [0, 1, 2, 3, 4, 5]);
        s.plan(BlockOrder::Model, &blocks, 1, 0, None);
        assert_eq!(s.order, [0, 1, 2, 3, 4, 5]);
    }
}
