//! The robot simulator's motion law for joint angles: each coordinate is a
//! bounded sum of sinusoids mapped into a sub-range of its limits.
//!
//! Coordinate `c` follows
//!
//! ```text
//! s_c(t) = Σ_k a_k sin(ω_k t + φ_k) / Σ_k a_k            ∈ [−1, 1]
//! q_c(t) = centre_c + half_c · tanh(g · s_c(t)) / tanh(g)
//! ```
//!
//! with [`TERMS`] terms of random weights `a_k`, frequencies and phases, and
//! a squashing gain `g` (0: linear; larger values dwell longer near the
//! ends of the range, as fingers that open and close do). Always
//! `|q_c − centre_c| ≤ half_c`: `[centre − half, centre + half]` is chosen
//! inside the joint's limits ([`sub_range`]), so the motion never leaves
//! them, without clamping. The speed is at most
//! `half · g / tanh(g) · Σ a_k ω_k / Σ a_k`; frequencies are scaled down
//! where that would exceed the configured bound. Smooth (infinitely differentiable) and
//! deterministic given the seed — deliberately *not* the tracker's process
//! model (a Wiener process on the joint angles).

use std::f64::consts::PI;

use rand::RngExt;

/// Sinusoids per coordinate.
pub const TERMS: usize = 3;

/// One sinusoid `a · sin(ω t + φ)`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Term {
    weight: f64,
    omega: f64,
    phase: f64,
}

/// The motion of one joint coordinate (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct JointMotion {
    centre: f64,
    half: f64,
    terms: [Term; TERMS],
    total: f64,
    gain: f64,
}

impl JointMotion {
    /// A random motion over `[centre − half, centre + half]` with
    /// frequencies drawn from `freq` (Hz) and squashing gain `gain` (≥ 0),
    /// its frequencies then all scaled down by a common factor if needed so
    /// that the speed never exceeds `max_speed`. `half` must be ≥ 0 and
    /// `max_speed` > 0.
    pub fn new<R: rand::Rng>(
        rng: &mut R,
        centre: f64,
        half: f64,
        freq: (f64, f64),
        gain: f64,
        max_speed: f64,
    ) -> Self {
        let mut terms = [Term {
            weight: 0.0,
            omega: 1.0,
            phase: 0.0,
        }; TERMS];
        for t in &mut terms {
            *t = Term {
                weight: rng.random_range(0.2..1.0),
                omega: 2.0 * PI * rng.random_range(freq.0..=freq.1),
                phase: rng.random_range(0.0..2.0 * PI),
            };
        }
        let mut m = JointMotion {
            centre,
            half,
            total: terms.iter().map(|t| t.weight).sum(),
            terms,
            gain,
        };
        let bound = m.speed_bound();
        if bound > max_speed {
            let k = max_speed / bound;
            for t in &mut m.terms {
                t.omega *= k;
            }
        }
        m
    }

    /// The coordinate's value at time `t` (seconds).
    pub fn value(&self, t: f64) -> f64 {
        let s: f64 = self
            .terms
            .iter()
            .map(|k| k.weight * (k.omega * t + k.phase).sin())
            .sum();
        self.centre + self.half * self.squash(s / self.total)
    }

    /// `tanh(g s) / tanh(g)` (`s` for a gain near 0): maps [−1, 1] onto
    /// itself, steepest at 0 with slope `g / tanh(g)`.
    fn squash(&self, s: f64) -> f64 {
        if self.gain < 1e-6 {
            s
        } else {
            (self.gain * s).tanh() / self.gain.tanh()
        }
    }

    /// The most the value changes per second.
    pub fn speed_bound(&self) -> f64 {
        let slope = if self.gain < 1e-6 {
            1.0
        } else {
            self.gain / self.gain.tanh()
        };
        self.half * slope * self.terms.iter().map(|k| k.weight * k.omega).sum::<f64>() / self.total
    }

    /// The interval the value stays in.
    pub fn range(&self) -> (f64, f64) {
        (self.centre - self.half, self.centre + self.half)
    }
}

/// The sub-range `[centre − half, centre + half]` of the limits `[lo, hi]`
/// that a coordinate moves in when it should swing by up to `width` either
/// side of `around`: the intersection of `[around − width, around + width]`
/// with the limits shrunk by `margin` of their span (unbounded limits are
/// not shrunk). Returns `(centre, half)`.
pub fn sub_range(lo: f64, hi: f64, around: f64, width: f64, margin: f64) -> (f64, f64) {
    let span = hi - lo;
    let (lo, hi) = if span.is_finite() {
        (lo + margin * span, hi - margin * span)
    } else {
        (lo, hi)
    };
    let a = (around - width).max(lo);
    let b = (around + width).min(hi);
    if a >= b {
        // `around` is at (or beyond) a shrunk limit: stand still there.
        let c = around.clamp(lo.min(hi), hi.max(lo));
        return (c, 0.0);
    }
    (0.5 * (a + b), 0.5 * (b - a))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn motion_stays_in_range_and_under_the_speed_bound() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for i in 0..50 {
            let gain = [0.0, 1.0, 2.5][i % 3];
            let m = JointMotion::new(&mut rng, 0.3, 0.5, (0.1, 0.6), gain, 0.8);
            assert!(m.speed_bound() <= 0.8 + 1e-12);
            let (lo, hi) = m.range();
            let dt = 1e-3;
            let mut seen = (f64::INFINITY, f64::NEG_INFINITY);
            for i in 0..20_000 {
                let t = i as f64 * dt;
                let v = m.value(t);
                assert!((lo..=hi).contains(&v), "{v} outside [{lo}, {hi}]");
                let speed = (m.value(t + dt) - v).abs() / dt;
                assert!(speed <= m.speed_bound() + 1e-9, "{speed}");
                seen = (seen.0.min(v), seen.1.max(v));
            }
            // It really moves across a good part of its range.
            assert!(seen.1 - seen.0 > 0.3 * (hi - lo), "{seen:?}");
        }
    }

    #[test]
    fn sub_ranges_stay_inside_the_limits() {
        assert_eq!(sub_range(-1.0, 1.0, 0.0, 0.5, 0.0), (0.0, 0.5));
        let (c, h) = sub_range(0.0, 2.0, 0.1, 1.0, 0.05);
        assert!((c - h - 0.1).abs() < 1e-12 && (c + h - 1.1).abs() < 1e-12);
        let (c, h) = sub_range(0.0, 1.0, 1.0, 0.5, 0.1);
        assert!((c - 0.7).abs() < 1e-12 && (h - 0.2).abs() < 1e-12);
        let (c, h) = sub_range(f64::NEG_INFINITY, f64::INFINITY, 2.0, 0.3, 0.05);
        assert!((c - 2.0).abs() < 1e-12 && (h - 0.3).abs() < 1e-12);
        let (c, h) = sub_range(0.0, 0.0, 0.0, 0.3, 0.05);
        assert_eq!((c, h), (0.0, 0.0));
    }
}
