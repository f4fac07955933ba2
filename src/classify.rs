//! Period classification of a point's recorded Poincaré section hits (MODEL.md, "Poincare
//! section and period").
//!
//! A point is period-p when `max_i |X_{i+p} - X_i| <= tol` over the recorded hits, for the
//! smallest such `p <= max_period`, where `X` is the position part `[xD, yD, xJ, yJ]` and
//! `|.|` is the largest absolute component difference (the max norm, so `tol` reads directly
//! as a distance in units of the air gap on any one coordinate). No such `p`: non-synchronous.
//! A point that diverged, or whose hits are not finite, is diverged whatever its hits say.
//!
//! Every engine's hits go through this one function, so engines differ only in their hits.

use serde::{Deserialize, Serialize};

use crate::model::{is_diverged, State};

/// The default `tol`: 1e-4 of the air gap.
///
/// Why: an f32 RK4 orbit at the default step agrees with the f64 reference to ~1e-5 on
/// periodic attractors (see `tests/gpu.rs` and the `validate` command), so 1e-4 leaves a
/// factor of 10 for rounding; and the transient of 500 periods decays far below it at periodic
/// points away from bifurcations, while chaotic and quasi-periodic orbits spread over 1e-2 and
/// more. Near a period-doubling point the splitting of the orbit is below any tolerance, so
/// the boundary moves by a small amount that shrinks with `tol`.
pub const DEFAULT_TOL: f64 = 1e-4;

/// A point's response class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Class {
    /// Period-p: hits repeat every `p` forcing periods (p = 1 is synchronous).
    Periodic(u32),
    /// No period up to `max_period`: quasi-periodic or chaotic.
    NonSync,
    /// The journal reached a magnet pole or the state stopped being finite.
    Diverged,
}

impl Class {
    /// The `period` column of `summary.csv`: p, 0 for non-synchronous, -1 for diverged.
    pub fn code(self) -> i32 {
        match self {
            Class::Periodic(p) => p as i32,
            Class::NonSync => 0,
            Class::Diverged => -1,
        }
    }

    /// Inverse of [`Class::code`].
    pub fn from_code(code: i32) -> Class {
        match code {
            c if c > 0 => Class::Periodic(c as u32),
            0 => Class::NonSync,
            _ => Class::Diverged,
        }
    }

    /// The `status` column of `summary.csv`.
    pub fn status(self) -> &'static str {
        match self {
            Class::Periodic(_) => "periodic",
            Class::NonSync => "nonsync",
            Class::Diverged => "diverged",
        }
    }
}

/// Largest absolute difference of the position parts of two states.
#[inline]
pub fn position_distance(a: &State<f64>, b: &State<f64>) -> f64 {
    (0..4).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max)
}

/// Classify recorded hits. `diverged` is the engine's own verdict (it stops a point at the
/// first diverged step, so `hits` may then be short).
pub fn classify(hits: &[State<f64>], diverged: bool, tol: f64, max_period: u32) -> Class {
    if diverged || hits.iter().any(is_diverged) {
        return Class::Diverged;
    }
    let n = hits.len();
    for p in 1..=(max_period as usize).min(n.saturating_sub(1)) {
        let repeats = (0..n - p).all(|i| position_distance(&hits[i + p], &hits[i]) <= tol);
        if repeats {
            return Class::Periodic(p as u32);
        }
    }
    Class::NonSync
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sequence with exact period `p`: distinct, non-trivial values within each cycle,
    /// plus a small deterministic wobble below `tol`.
    fn periodic(p: usize, n: usize, wobble: f64) -> Vec<State<f64>> {
        (0..n)
            .map(|i| {
                let k = (i % p) as f64;
                let w = wobble * ((i as f64 * 1.7).sin());
                [
                    0.1 * (k + 1.0).sin() + w,
                    0.2 * (k * 0.37).cos(),
                    0.3 + 0.05 * k.powi(2).sin(),
                    -0.04 * k,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                ]
            })
            .collect()
    }

    #[test]
    fn finds_smallest_period() {
        for p in [1, 2, 3, 4, 8, 16] {
            let hits = periodic(p, 128, 1e-6);
            assert_eq!(
                classify(&hits, false, 1e-4, 32),
                Class::Periodic(p as u32),
                "p = {p}"
            );
        }
    }

    #[test]
    fn period_above_max_is_nonsync() {
        let hits = periodic(16, 128, 0.0);
        assert_eq!(classify(&hits, false, 1e-4, 8), Class::NonSync);
    }

    #[test]
    fn wobble_above_tol_breaks_period() {
        let hits = periodic(2, 128, 1e-3);
        assert_eq!(classify(&hits, false, 1e-4, 32), Class::NonSync);
    }

    #[test]
    fn quasi_periodic_and_chaotic_are_nonsync() {
        // Irrational rotation on a circle (quasi-periodic) and the logistic map at r = 4.
        let golden = (5f64.sqrt() - 1.0) / 2.0;
        let qp: Vec<State<f64>> = (0..128)
            .map(|i| {
                let th = std::f64::consts::TAU * golden * i as f64;
                [0.0, 0.0, 0.4 * th.cos(), 0.4 * th.sin(), 0.0, 0.0, 0.0, 0.0]
            })
            .collect();
        assert_eq!(classify(&qp, false, 1e-4, 32), Class::NonSync);
        let mut x = 0.3f64;
        let chaos: Vec<State<f64>> = (0..128)
            .map(|_| {
                x = 4.0 * x * (1.0 - x);
                [0.0, 0.0, x - 0.5, 0.0, 0.0, 0.0, 0.0, 0.0]
            })
            .collect();
        assert_eq!(classify(&chaos, false, 1e-4, 32), Class::NonSync);
    }

    #[test]
    fn diverged_and_nan() {
        let hits = periodic(1, 64, 0.0);
        assert_eq!(classify(&hits, true, 1e-4, 32), Class::Diverged);
        let mut h = hits.clone();
        h[10][2] = f64::NAN;
        assert_eq!(classify(&h, false, 1e-4, 32), Class::Diverged);
        let mut h = hits.clone();
        h[5][3] = 1.0;
        assert_eq!(classify(&h, false, 1e-4, 32), Class::Diverged);
        assert_eq!(classify(&[], true, 1e-4, 32), Class::Diverged);
    }

    #[test]
    fn codes_round_trip() {
        for c in [
            Class::Periodic(1),
            Class::Periodic(7),
            Class::NonSync,
            Class::Diverged,
        ] {
            assert_eq!(Class::from_code(c.code()), c);
        }
    }
}
