//! The simulator's motion law: smooth random velocities made of sinusoids.
//!
//! Each box gets, per axis, a linear velocity and a body-frame angular
//! velocity that are sums of [`TERMS`] sinusoids with random amplitudes,
//! frequencies (0.1–0.6 Hz) and phases. This is deliberately *not* the
//! tracker's process model (a damped random walk on velocity): the motion is
//! smooth and deterministic given the seed.
//!
//! Amplitudes are scaled so that each axis's speed never exceeds
//! `max / √3`, hence the norm never exceeds `max`. A step integrates the
//! velocity exactly over the frame interval, so the displacement over one
//! frame is at most `max_speed · dt` and the rotation angle at most
//! `max_angular_speed · dt`.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::RngExt;

/// Sinusoids per coordinate.
pub const TERMS: usize = 3;

/// Lowest and highest frequency of a term, Hz.
const FREQ_RANGE: (f64, f64) = (0.1, 0.6);

/// One sinusoid `a · sin(ω t + φ)`.
#[derive(Debug, Clone, Copy)]
struct Term {
    amplitude: f64,
    omega: f64,
    phase: f64,
}

impl Term {
    /// `∫_{t0}^{t1} a sin(ω t + φ) dt`, exactly.
    fn integral(&self, t0: f64, t1: f64) -> f64 {
        self.amplitude / self.omega
            * ((self.omega * t0 + self.phase).cos() - (self.omega * t1 + self.phase).cos())
    }

    /// `a · sin(ω t + φ)`.
    fn value(&self, t: f64) -> f64 {
        self.amplitude * (self.omega * t + self.phase).sin()
    }
}

/// A smooth vector-valued signal bounded in norm: three coordinates, each a
/// sum of [`TERMS`] sinusoids.
#[derive(Debug, Clone)]
pub struct SmoothSignal {
    axes: [[Term; TERMS]; 3],
}

impl SmoothSignal {
    /// A random signal whose norm never exceeds `max_norm`.
    pub fn random<R: rand::Rng>(rng: &mut R, max_norm: f64) -> Self {
        let per_axis = max_norm / 3f64.sqrt();
        let mut axes = [[Term {
            amplitude: 0.0,
            omega: 1.0,
            phase: 0.0,
        }; TERMS]; 3];
        for axis in axes.iter_mut() {
            // Random weights, normalised so that the amplitudes sum to the
            // per-axis bound times a random fill factor in [0.6, 1].
            let weights: [f64; TERMS] = std::array::from_fn(|_| rng.random_range(0.2..1.0));
            let total: f64 = weights.iter().sum();
            let fill = rng.random_range(0.6..1.0);
            for (term, w) in axis.iter_mut().zip(weights) {
                let f = rng.random_range(FREQ_RANGE.0..FREQ_RANGE.1);
                *term = Term {
                    amplitude: per_axis * fill * w / total,
                    omega: 2.0 * std::f64::consts::PI * f,
                    phase: rng.random_range(0.0..2.0 * std::f64::consts::PI),
                };
            }
        }
        SmoothSignal { axes }
    }

    /// The signal at time `t`.
    pub fn value(&self, t: f64) -> Vector3<f64> {
        Vector3::from_fn(|i, _| self.axes[i].iter().map(|term| term.value(t)).sum())
    }

    /// `∫_{t0}^{t1}` of the signal, exactly.
    pub fn integral(&self, t0: f64, t1: f64) -> Vector3<f64> {
        Vector3::from_fn(|i, _| self.axes[i].iter().map(|term| term.integral(t0, t1)).sum())
    }
}

/// The motion of one box: a linear velocity (camera frame), an angular
/// velocity (body frame) and a direction sign that the simulator flips when
/// a step would collide.
#[derive(Debug, Clone)]
pub struct BoxMotion {
    linear: SmoothSignal,
    angular: SmoothSignal,
    /// +1 or −1: the direction the signals are followed in.
    pub direction: f64,
    /// Speed bursts ([`crate::scenario::Scenario::Fast`]); none by default.
    pub bursts: Bursts,
}

impl BoxMotion {
    /// Random motion bounded by `max_speed` (m/s) and `max_angular_speed`
    /// (rad/s).
    pub fn random<R: rand::Rng>(rng: &mut R, max_speed: f64, max_angular_speed: f64) -> Self {
        BoxMotion {
            linear: SmoothSignal::random(rng, max_speed),
            angular: SmoothSignal::random(rng, max_angular_speed),
            direction: 1.0,
            bursts: Bursts::default(),
        }
    }

    /// The pose after following the motion from `t0` to `t1` starting at
    /// `pose` (translation in the camera frame, rotation about the box
    /// centre in the box frame).
    pub fn step(&self, pose: &Isometry3<f64>, t0: f64, t1: f64) -> Isometry3<f64> {
        // The burst factors are 1 outside bursts, so this is exactly the
        // smooth motion then.
        let mid = 0.5 * (t0 + t1);
        let (kl, ka) = self.bursts.factors(
            mid,
            self.linear.value(mid).norm(),
            self.angular.value(mid).norm(),
        );
        let dp = self.linear.integral(t0, t1) * (self.direction * kl);
        let dr = self.angular.integral(t0, t1) * (self.direction * ka);
        Isometry3::from_parts(
            Translation3::from(pose.translation.vector + dp),
            pose.rotation * UnitQuaternion::from_scaled_axis(dr),
        )
    }
}

/// The most a burst multiplies a box's smooth velocity by (so that a box
/// that was nearly still does not shoot off).
pub const MAX_BOOST: f64 = 8.0;

/// Mean time between the bursts of one box in *fast*, seconds.
pub const BURST_INTERVAL: f64 = 2.0;

/// Duration of one *fast* burst (a raised-cosine pulse), seconds.
pub const BURST_DURATION: f64 = 0.5;

/// Speed bursts of one box in *fast*: a gain on its smooth motion.
#[derive(Debug, Clone, Default)]
pub struct Bursts {
    /// Centre times of the bursts, seconds.
    centres: Vec<f64>,
    /// Peak speed (m/s) and angular speed (rad/s) of a burst.
    peak: (f64, f64),
}

impl Bursts {
    /// Random burst times over `[0, duration]`: exponential gaps of mean
    /// [`BURST_INTERVAL`].
    pub fn random<R: rand::Rng>(rng: &mut R, duration: f64, peak: (f64, f64)) -> Self {
        let mut centres = Vec::new();
        let mut t = rng.random_range(0.0..BURST_INTERVAL);
        while t < duration + BURST_DURATION {
            centres.push(t);
            let u: f64 = rng.random_range(f64::EPSILON..1.0);
            t += BURST_DURATION - BURST_INTERVAL * u.ln();
        }
        Bursts { centres, peak }
    }

    /// The factors on the smooth linear and angular velocity at time `t`,
    /// whose magnitudes are `speed` and `angular`: 1 outside the bursts;
    /// inside, blended (raised cosine) towards the factor that makes the
    /// speed the burst's peak (never slowing a box down, at most
    /// [`MAX_BOOST`]).
    pub fn factors(&self, t: f64, speed: f64, angular: f64) -> (f64, f64) {
        let p = self.pulse(t);
        if p == 0.0 {
            return (1.0, 1.0);
        }
        let boost = |v: f64, peak: f64| {
            let full = if v > 0.0 {
                (peak / v).min(MAX_BOOST)
            } else {
                1.0
            };
            1.0 + p * (full.max(1.0) - 1.0)
        };
        (boost(speed, self.peak.0), boost(angular, self.peak.1))
    }

    /// The burst envelope at time `t`: 0 outside the bursts, 1 at a
    /// burst's centre.
    pub fn pulse(&self, t: f64) -> f64 {
        let half = 0.5 * BURST_DURATION;
        self.centres
            .iter()
            .map(|&c| {
                let d = (t - c).abs();
                if d < half {
                    0.5 * (1.0 + (std::f64::consts::PI * d / half).cos())
                } else {
                    0.0
                }
            })
            .fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bursts_reach_their_peak_at_their_centres_only() {
        let b = Bursts {
            centres: vec![1.0],
            peak: (0.6, 3.0),
        };
        // At the centre the factor makes the speed the peak.
        let (kl, ka) = b.factors(1.0, 0.2, 1.0);
        assert!((kl - 3.0).abs() < 1e-12 && (ka - 3.0).abs() < 1e-12);
        // Never slower, never more than MAX_BOOST.
        assert_eq!(b.factors(1.0, 0.9, 4.0), (1.0, 1.0));
        assert_eq!(b.factors(1.0, 0.01, 0.0).0, MAX_BOOST);
        assert_eq!(b.factors(1.0 + BURST_DURATION, 0.2, 1.0), (1.0, 1.0));
        let (k, _) = b.factors(1.1, 0.2, 1.0);
        assert!(k > 1.0 && k < 3.0);
        use rand::SeedableRng as _;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let r = Bursts::random(&mut rng, 20.0, (0.6, 3.0));
        assert!(r.centres.len() >= 4, "{:?}", r.centres);
    }

    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn signal_norm_is_bounded_and_integral_matches_quadrature() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..20 {
            let s = SmoothSignal::random(&mut rng, 0.3);
            let mut t = 0.0;
            while t < 20.0 {
                assert!(s.value(t).norm() <= 0.3 + 1e-12);
                t += 0.01;
            }
            // Midpoint quadrature of the integral over [1, 1.5].
            let n = 2000;
            let h = 0.5 / n as f64;
            let q: Vector3<f64> = (0..n)
                .map(|k| s.value(1.0 + (k as f64 + 0.5) * h) * h)
                .sum();
            assert!((q - s.integral(1.0, 1.5)).norm() < 1e-8);
        }
    }

    #[test]
    fn reversing_the_direction_undoes_a_step() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut m = BoxMotion::random(&mut rng, 0.3, 1.5);
        let p0 = Isometry3::translation(0.0, 0.0, 1.5);
        let p1 = m.step(&p0, 0.0, 0.5);
        m.direction = -1.0;
        let back = m.step(&p1, 0.0, 0.5);
        assert!((back.translation.vector - p0.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&p0.rotation) < 1e-12);
    }
}
