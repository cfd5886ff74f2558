//! Sampling blocks: a partition of the noise coordinates into the groups the
//! coordinate particle filter samples one after another, and the
//! equal-budget rule that turns an evaluation budget into a particle count.

use crate::FilterError;

/// An ordered partition of the noise coordinates `0..dim` into blocks.
///
/// * [`Blocks::per_coordinate`]: one block per scalar coordinate (the paper);
/// * [`Blocks::grouped`]: consecutive groups, e.g. 6 per rigid object (the
///   authors' later tracker);
/// * [`Blocks::single`]: one block of everything, i.e. the bootstrap PF.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Blocks {
    dim: usize,
    blocks: Vec<Vec<usize>>,
    /// `sampled_after[b][j]`: coordinate j has been sampled once block b is.
    sampled_after: Vec<Vec<bool>>,
    /// Per block, the group a reordering keeps it with (default: its own).
    groups: Vec<usize>,
}

impl Blocks {
    /// Validates that `blocks` is a partition of `0..dim` into non-empty
    /// blocks (every coordinate exactly once, in any order).
    pub fn new(dim: usize, blocks: Vec<Vec<usize>>) -> Result<Self, FilterError> {
        if dim == 0 {
            return Err(FilterError::InvalidBlocks("noise dimension is 0".into()));
        }
        let mut seen = vec![false; dim];
        for (b, block) in blocks.iter().enumerate() {
            if block.is_empty() {
                return Err(FilterError::InvalidBlocks(format!("block {b} is empty")));
            }
            for &c in block {
                if c >= dim {
                    return Err(FilterError::InvalidBlocks(format!(
                        "block {b} names coordinate {c}, but the noise dimension is {dim}"
                    )));
                }
                if seen[c] {
                    return Err(FilterError::InvalidBlocks(format!(
                        "coordinate {c} appears in more than one block"
                    )));
                }
                seen[c] = true;
            }
        }
        if let Some(c) = seen.iter().position(|s| !s) {
            return Err(FilterError::InvalidBlocks(format!(
                "coordinate {c} is in no block"
            )));
        }
        let mut sampled_after = Vec::with_capacity(blocks.len());
        let mut mask = vec![false; dim];
        for block in &blocks {
            for &c in block {
                mask[c] = true;
            }
            sampled_after.push(mask.clone());
        }
        Ok(Self {
            dim,
            groups: (0..blocks.len()).collect(),
            blocks,
            sampled_after,
        })
    }

    /// One block per coordinate, in order: `[[0], [1], …, [dim−1]]`.
    pub fn per_coordinate(dim: usize) -> Result<Self, FilterError> {
        Self::new(dim, (0..dim).map(|c| vec![c]).collect())
    }

    /// Consecutive groups of `size` coordinates (`dim` must be a multiple of
    /// `size`): `grouped(12, 6)` = one block per rigid body of 6 coordinates.
    pub fn grouped(dim: usize, size: usize) -> Result<Self, FilterError> {
        if size == 0 || !dim.is_multiple_of(size) {
            return Err(FilterError::InvalidBlocks(format!(
                "noise dimension {dim} is not a multiple of the group size {size}"
            )));
        }
        Self::new(
            dim,
            (0..dim / size)
                .map(|g| (g * size..(g + 1) * size).collect())
                .collect(),
        )
    }

    /// A single block with every coordinate: the bootstrap particle filter.
    pub fn single(dim: usize) -> Result<Self, FilterError> {
        Self::new(dim, vec![(0..dim).collect()])
    }

    /// The noise dimension D.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of blocks.
    pub fn len(&self) -> usize {
        self.blocks.len()
    }

    /// Always false (a valid partition of a non-empty set has a block).
    pub fn is_empty(&self) -> bool {
        self.blocks.is_empty()
    }

    /// The coordinates of block `b`.
    pub fn block(&self, b: usize) -> &[usize] {
        &self.blocks[b]
    }

    /// All blocks in sampling order.
    pub fn iter(&self) -> impl Iterator<Item = &[usize]> {
        self.blocks.iter().map(|b| b.as_slice())
    }

    /// Assigns every block to a group (one id per block, any `usize`s):
    /// a [`BlockOrder`](crate::BlockOrder) other than `Fixed` reorders whole
    /// groups and keeps a group's blocks next to each other, for example the
    /// six coordinate blocks of one rigid object. By default every block is
    /// its own group.
    pub fn with_groups(mut self, groups: Vec<usize>) -> Result<Self, FilterError> {
        if groups.len() != self.blocks.len() {
            return Err(FilterError::InvalidBlocks(format!(
                "{} group ids for {} blocks",
                groups.len(),
                self.blocks.len()
            )));
        }
        self.groups = groups;
        Ok(self)
    }

    /// The group of block `b` (see [`Blocks::with_groups`]).
    pub fn group(&self, b: usize) -> usize {
        self.groups[b]
    }

    /// Mask of the coordinates sampled once block `b` has been sampled
    /// (blocks `0..=b`).
    pub fn sampled_after(&self, b: usize) -> &[bool] {
        &self.sampled_after[b]
    }
}

/// The equal-budget rule: particles = `evaluations / blocks` (rounded down),
/// so that every filter spends the same number of likelihood evaluations per
/// frame. An error when `evaluations < blocks`.
pub fn equal_budget(evaluations: usize, blocks: &Blocks) -> Result<usize, FilterError> {
    if evaluations < blocks.len() {
        return Err(FilterError::BudgetTooSmall {
            evaluations,
            blocks: blocks.len(),
        });
    }
    Ok(evaluations / blocks.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partitions_are_validated() {
        assert!(Blocks::new(3, vec![vec![0, 2], vec![1]]).is_ok());
        assert!(Blocks::new(3, vec![vec![0, 2]]).is_err());
        assert!(Blocks::new(3, vec![vec![0, 1], vec![1, 2]]).is_err());
        assert!(Blocks::new(3, vec![vec![0, 1, 2], vec![]]).is_err());
        assert!(Blocks::new(3, vec![vec![0, 1, 3]]).is_err());
        assert!(Blocks::new(0, vec![]).is_err());
        assert!(Blocks::grouped(12, 5).is_err());
        let g = Blocks::grouped(12, 6).unwrap();
        assert_eq!(g.len(), 2);
        assert_eq!(g.block(1), &[6, 7, 8, 9, 10, 11]);
        let p = Blocks::per_coordinate(3).unwrap();
        assert_eq!(p.sampled_after(1), &[true, true, false]);
        assert_eq!(Blocks::single(4).unwrap().len(), 1);
        assert_eq!(p.group(2), 2);
        let p = p.with_groups(vec![0, 0, 1]).unwrap();
        assert_eq!((p.group(0), p.group(1), p.group(2)), (0, 0, 1));
        assert!(p.with_groups(vec![0]).is_err());
    }

    #[test]
    fn equal_budget_rule() {
        let p = Blocks::per_coordinate(6).unwrap();
        assert_eq!(equal_budget(2000, &p).unwrap(), 333);
        assert_eq!(equal_budget(6, &p).unwrap(), 1);
        assert!(matches!(
            equal_budget(5, &p),
            Err(FilterError::BudgetTooSmall { .. })
        ));
        assert_eq!(
            equal_budget(2000, &Blocks::per_coordinate(72).unwrap()).unwrap(),
            27
        );
    }
}
