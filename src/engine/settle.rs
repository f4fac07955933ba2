//! Early exit of settled points: during the transient, a point whose section hits already
//! repeat with a period `p <= max_period`, to far below the classification tolerance, skips
//! the rest of its transient and starts recording at once (`--no-early-exit` turns it off).
//!
//! The test ([`Settle::observe`], and `settle_observe` in `shaders/rk4.wgsl`, its twin
//! operation for operation in f32) keeps O(1) memory per lane, so the GPU kernel can run it
//! without a history buffer: a reference hit, the period it was taken at, a candidate lag
//! `p` and the span of periods verified so far.
//!
//! 1. Searching: each hit is compared with the reference. The first within the tolerance,
//!    `k <= max_period` periods after it, makes `k` the candidate lag (the smallest, since
//!    earlier hits were not close). With none within `max_period` periods the reference
//!    moves to the current hit.
//! 2. Verifying: every `p`-th hit must again be within the tolerance of the previous
//!    return; each success extends the verified span by `p` and moves the reference. One
//!    failure starts the search again. A return counts towards the span when it is converged
//!    ([`SettleRule::converged`]), or, in f32, when the orbit has not drifted from the hit
//!    the span started at ([`SettleRule::still`]); otherwise the span starts again there.
//! 3. Settled once the span covers at least `2 max_period` periods, at the first period from
//!    which the rest of the transient is a whole number of cycles (`transient - done` a
//!    multiple of `p`): the recorded hits then start at the same phase of the cycle as after
//!    the full transient, and so does the final state a continuation chain carries on.
//!
//! Closeness is the max norm over all eight state components (velocities included, which
//! is stricter than the classifier's position norm) below `eps * max(1, |reference|)`, where
//! `eps` is [`SETTLE_TOL_F64`] or [`SETTLE_TOL_F32`] by the engine's precision, and never
//! above `tol / 100`. The comparison is done in the engine's own precision, so `cpu-f32`
//! and the GPU settle at the same period.
//!
//! Because the Poincaré map is deterministic, a return of every `p`-th hit to within `eps`
//! means the whole cycle repeats to that order: the skipped periods would only have
//! contracted the remaining error further, far below `tol`. How often it changes a class,
//! measured on the seed studies and the maps of `results/`, is in `docs/performance.md`.

use crate::model::{State, DIM};
use crate::plan::Numerics;

/// Settling tolerance of the f64 engines (relative to `max(1, |state|)`): about 10^4 above
/// the rounding noise of a settled f64 orbit, 10^5 below the default `--tol`.
pub const SETTLE_TOL_F64: f64 = 1e-9;

/// Settling tolerance of the f32 engines (`cpu-f32`, GPU): about 10 f32 ulps at 1, above the
/// rounding noise a settled f32 orbit keeps, 100 times below the default `--tol`.
pub const SETTLE_TOL_F32: f64 = 1e-6;

/// Rounding floor of f64 hits (relative): a return this close counts at any rate.
pub const SETTLE_FLOOR_F64: f64 = 1e-12;

/// Rounding floor of f32 hits: only an exact repeat. A floor of a few ulps also passes a
/// slow approach whose step is that small (a period doubling's halves merging); in f32 the
/// drift test ([`SettleRule::still`]) tells the two apart.
pub const SETTLE_FLOOR_F32: f64 = 0.0;

/// The settling rule of a run: tolerance, precision, the largest period looked for and the
/// transient's length (what a settled lane's skip is aligned to).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SettleRule {
    pub eps: f64,
    /// A return within this (times the scale) counts whatever the convergence rate: the
    /// rounding floor of the precision.
    pub floor: f64,
    /// Above the floor a return counts only if the error left, estimated from the ratio of
    /// successive return distances, is below this (times the scale).
    pub rem: f64,
    pub f32: bool,
    pub max_period: u32,
    pub transient: u32,
}

impl SettleRule {
    /// The rule of `numerics` for an engine of precision f32 (`f32`) or f64; `None` when
    /// early exit is off.
    pub fn of(numerics: &Numerics, f32: bool) -> Option<Self> {
        numerics.settles().then(|| {
            let base = if f32 { SETTLE_TOL_F32 } else { SETTLE_TOL_F64 };
            SettleRule {
                eps: base.min(numerics.tol * 1e-2),
                floor: if f32 {
                    SETTLE_FLOOR_F32
                } else {
                    SETTLE_FLOOR_F64
                },
                rem: numerics.tol * 1e-2,
                f32,
                max_period: numerics.max_period,
                transient: numerics.transient,
            }
        })
    }

    /// The tolerance as the f32 kernel sees it (`DispatchParams::settle_eps`).
    pub fn eps_f32(&self) -> f32 {
        self.eps as f32
    }

    /// The max-norm distance of hit `b` from the reference `a`, and the scale
    /// `max(1, |a|)`, in the rule's precision (f32 values held in f64 exactly).
    pub fn distance(&self, a: &State<f64>, b: &State<f64>) -> (f64, f64) {
        if self.f32 {
            let (mut d, mut s) = (0f32, 1f32);
            for i in 0..DIM {
                let r = a[i] as f32;
                s = s.max(r.abs());
                d = d.max((b[i] as f32 - r).abs());
            }
            (d as f64, s as f64)
        } else {
            let (mut d, mut s) = (0f64, 1f64);
            for i in 0..DIM {
                s = s.max(a[i].abs());
                d = d.max((b[i] - a[i]).abs());
            }
            (d, s)
        }
    }

    /// Is a return at distance `d` (scale `s`) within the tolerance?
    pub fn close(&self, d: f64, s: f64) -> bool {
        match self.f32 {
            true => (d as f32) < self.eps as f32 * s as f32,
            false => d < self.eps * s,
        }
    }

    /// The f32 drift test: has the orbit stayed within the tolerance of the hit `from` that
    /// its verified span started at? Rounding keeps f32 returns a few ulps apart with a
    /// ratio that is noise, so the rate test of [`SettleRule::converged`] rarely passes; but
    /// a settled f32 orbit does not move, while a slow approach (a period doubling's halves
    /// merging) drifts by its step times the span: over the 2 x max-period periods a span
    /// needs it passes only if the step is below `eps / (2 max_period)`, below f32 rounding
    /// at the default tolerances. Always false for f64 (its rate test works).
    pub fn still(&self, from: &State<f64>, h: &State<f64>) -> bool {
        if !self.f32 {
            return false;
        }
        let (d, s) = self.distance(from, h);
        self.close(d, s)
    }

    /// Does a return at distance `d`, after one at `prev`, count as converged: at the
    /// rounding floor, or contracting (ratio `r = d / prev < 1`) with the error left,
    /// `d r / (1 - r)` for a geometric approach, below `rem`? A slow approach (a period
    /// doubling's halves merging with a multiplier near 1) does not count, however small
    /// each step.
    pub fn converged(&self, d: f64, prev: f64, s: f64) -> bool {
        if self.f32 {
            let (d, prev, s) = (d as f32, prev as f32, s as f32);
            if d <= self.floor as f32 * s {
                return true;
            }
            let r = d / prev;
            prev > 0.0 && r < 1.0 && d * r / (1.0 - r) < self.rem as f32 * s
        } else {
            if d <= self.floor * s {
                return true;
            }
            let r = d / prev;
            prev > 0.0 && r < 1.0 && d * r / (1.0 - r) < self.rem * s
        }
    }
}

/// One lane's settling test (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settle {
    reference: State<f64>,
    /// Completed periods when the reference was taken.
    at: u32,
    /// Candidate period, 0 while searching.
    lag: u32,
    /// Periods verified so far.
    span: u32,
    /// Distance of the last return.
    prev: f64,
    /// The hit the verified span started from (f32 rule: the drift test).
    span_ref: State<f64>,
}

impl Settle {
    /// A test whose first reference is the start state (the hit of period "0").
    pub fn new(start: State<f64>) -> Self {
        Settle {
            reference: start,
            at: 0,
            lag: 0,
            span: 0,
            prev: 0.0,
            span_ref: start,
        }
    }

    /// The hit `h` after `done` completed periods; true once the lane has settled.
    pub fn observe(&mut self, done: u32, h: &State<f64>, rule: &SettleRule) -> bool {
        let k = done - self.at;
        let (d, s) = rule.distance(&self.reference, h);
        let close = rule.close(d, s);
        let mut moved = true;
        if self.lag == 0 {
            if close {
                // The first return: no ratio yet, so it counts only at the floor.
                let floor = rule.converged(d, 0.0, s);
                (self.lag, self.span, self.prev) = (k, if floor { k } else { 0 }, d);
                self.span_ref = *h;
            } else if k < rule.max_period {
                moved = false;
            }
        } else if k == self.lag {
            if close {
                let counted = rule.converged(d, self.prev, s) || rule.still(&self.span_ref, h);
                self.span = match counted {
                    true => self.span + k,
                    false => 0,
                };
                if !counted {
                    self.span_ref = *h;
                }
                self.prev = d;
            } else {
                (self.lag, self.span, self.prev) = (0, 0, 0.0);
            }
        } else {
            moved = false;
        }
        if moved {
            (self.reference, self.at) = (*h, done);
        }
        // The skip must be whole cycles, so recording starts at the phase of the cycle it
        // would have started at after the full transient (the final state a continuation
        // chain carries is then the same point of the cycle).
        self.lag != 0
            && self.span >= 2 * rule.max_period
            && (rule.transient - done).is_multiple_of(self.lag)
    }

    /// The candidate period (0 while searching).
    pub fn lag(&self) -> u32 {
        self.lag
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rule(max_period: u32) -> SettleRule {
        SettleRule {
            eps: SETTLE_TOL_F64,
            floor: SETTLE_FLOOR_F64,
            rem: 1e-6,
            f32: false,
            max_period,
            transient: 1000,
        }
    }

    fn hit(x: f64) -> State<f64> {
        let mut s = [0.0; DIM];
        s[0] = x;
        s
    }

    /// Feed hits `f(1), f(2), ...` and return the period at which the test settles.
    fn settles_at(max_period: u32, limit: u32, f: impl Fn(u32) -> f64) -> Option<u32> {
        let r = rule(max_period);
        let mut s = Settle::new(hit(f(0)));
        (1..=limit).find(|&t| s.observe(t, &hit(f(t)), &r))
    }

    #[test]
    fn a_fixed_point_settles_after_two_max_periods() {
        assert_eq!(settles_at(8, 100, |_| 0.5), Some(16));
    }

    #[test]
    fn a_cycle_settles_on_its_own_period() {
        let cycle = [0.1, 0.7, -0.3];
        let r = rule(8);
        let mut s = Settle::new(hit(cycle[0]));
        let mut at = None;
        for t in 1..100 {
            if s.observe(t, &hit(cycle[t as usize % 3]), &r) {
                at = Some(t);
                break;
            }
        }
        assert_eq!(s.lag(), 3);
        // First return at 3, then verified every 3 periods until the span reaches 16 (at 18);
        // then the first period that leaves whole cycles of the transient of 1000: 19.
        assert_eq!(at, Some(19));
        assert_eq!((1000 - 19) % 3, 0);
    }

    #[test]
    fn a_contracting_approach_settles_once_below_the_tolerance() {
        // Distance to the fixed point halves each period: below 1e-9 after 30 periods.
        let t = settles_at(4, 200, |t| 0.3 + 0.5f64.powi(t as i32)).unwrap();
        assert!((30..=45).contains(&t), "{t}");
    }

    #[test]
    fn a_slow_approach_does_not_settle_however_small_its_steps() {
        // A period-2 orbit whose halves merge with multiplier 0.99995 per return, from 3e-5
        // apart: the step per return falls below SETTLE_TOL_F64 (1e-9) after about 16,000
        // periods, with the halves still 2e-5 apart, 5 times the default --tol: a rule on the
        // step alone settles there, as P2, where the full transient gives P1. This one waits
        // until the error left is below 1e-6, beyond 20,000 periods.
        let gap = |t: u32| 3e-5 * 0.99995f64.powi(t as i32 / 2);
        let x = |t: u32| 0.2 + if t.is_multiple_of(2) { gap(t) } else { -gap(t) };
        if let Some(t) = settles_at(4, 20_000, x) {
            assert!(
                gap(t) < 1e-6,
                "settled at {t} with the halves {:e} apart",
                gap(t)
            );
        }
        // A fast approach settles as soon as its steps are small.
        let fast = settles_at(4, 6000, |t| 0.2 + 1e-4 * 0.5f64.powi(t as i32));
        assert!(fast.unwrap() < 60, "{fast:?}");
    }

    #[test]
    fn chaos_and_long_periods_never_settle() {
        // The logistic map at r = 4 is chaotic; a period 9 cycle is beyond max_period 8.
        let logistic = |t: u32| (0..t).fold(0.3, |x, _| 4.0 * x * (1.0 - x));
        assert_eq!(settles_at(8, 2000, logistic), None);
        assert_eq!(settles_at(8, 2000, |t| (t % 9) as f64 * 0.1), None);
    }

    #[test]
    fn a_broken_repeat_restarts_the_search() {
        // Constant, then a jump at 10, then constant again: settles 16 periods after the jump.
        let t = settles_at(8, 100, |t| if t < 10 { 0.1 } else { 0.2 }).unwrap();
        assert_eq!(t, 10 + 16);
    }

    /// f32 rule with the default tolerances; hits rounded to f32.
    fn settles_at_f32(limit: u32, f: impl Fn(u32) -> f64) -> Option<u32> {
        let r = SettleRule::of(&Numerics::default(), true).unwrap();
        let h = |t: u32| hit(f(t) as f32 as f64);
        let mut s = Settle::new(h(0));
        (1..=limit).find(|&t| s.observe(t, &h(t), &r))
    }

    #[test]
    fn f32_noise_settles_by_the_drift_test_and_a_slow_f32_approach_does_not() {
        // A settled f32 orbit: hits wander by a few ulps with no trend (a ratio of noise).
        let noise = |t: u32| 0.3 + [0.0, 3e-8, -6e-8, 9e-8, -3e-8][(t * 7 % 5) as usize];
        let t = settles_at_f32(500, noise).expect("a noisy fixed point settles");
        assert!(t <= 2 * 32 + 32 + 2, "{t}");
        // Period-2 orbits whose halves merge slowly: each return moves by 2e-7..4e-7 (below
        // eps = 1e-6, at a rate of noise-free geometric decay too slow for the rate test), so
        // only the drift of the span shows the approach. Settling before the transient's end
        // must give the class the full transient gives: the halves on the same side of --tol
        // (1e-4) at the settling period as at period 1000.
        for (gap0, mult) in [(2e-4, 0.9985f64), (4e-4, 0.9995), (1.2e-4, 0.999)] {
            let gap = move |t: u32| gap0 * mult.powi(t as i32 / 2);
            let x = move |t: u32| 0.2 + if t.is_multiple_of(2) { gap(t) } else { -gap(t) };
            if let Some(t) = settles_at_f32(1000, x) {
                assert_eq!(
                    gap(t) > 1e-4,
                    gap(1000) > 1e-4,
                    "{gap0} x {mult}: settled at {t} with the halves {:e} apart, {:e} at 1000",
                    gap(t),
                    gap(1000)
                );
            }
        }
    }

    #[test]
    fn f32_compares_in_f32_and_the_tolerance_follows_tol() {
        let mut n = Numerics::default();
        let r = SettleRule::of(&n, true).unwrap();
        assert_eq!(r.eps, SETTLE_TOL_F32);
        let close = |a: f64, b: f64| {
            let (d, s) = r.distance(&hit(a), &hit(b));
            r.close(d, s)
        };
        assert!(close(1.0, 1.0 + 5e-7));
        assert!(!close(1.0, 1.0 + 2e-6));
        // Scaled by the reference's size.
        assert!(close(4.0, 4.0 + 3e-6));
        n.tol = 1e-6;
        assert_eq!(SettleRule::of(&n, false).unwrap().eps, SETTLE_TOL_F64);
        assert_eq!(SettleRule::of(&n, true).unwrap().eps, n.tol * 1e-2);
        n.lyapunov = true;
        assert_eq!(SettleRule::of(&n, true), None, "never with the tangent run");
        n.lyapunov = false;
        n.early_exit = false;
        assert_eq!(SettleRule::of(&n, true), None);
    }
}
