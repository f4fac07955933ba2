//! Early exit of settled points: during the transient, a point whose section hits already
//! repeat with a period `p <= max_period`, to far below the classification tolerance, skips
//! the rest of its transient and starts recording at once (`--no-early-exit` turns it off).
//!
//! The test ([`Settle::observe`], and `settle_observe` in `shaders/rk4.wgsl`, its twin
//! operation for operation in f32) keeps O(1) memory per lane, so the GPU kernel can run it
//! without a history buffer: a reference hit, the period it was taken at, a candidate lag
//! `p`, the span of periods verified so far, the hit that span started from and, in f32,
//! two sums per state component for the span's trend.
//!
//! 1. Searching: each hit is compared with the reference. The first within the tolerance,
//!    `k <= max_period` periods after it, makes `k` the candidate lag (the smallest, since
//!    earlier hits were not close). With none within `max_period` periods the reference
//!    moves to the current hit.
//! 2. Verifying: every `p`-th hit must again be within the tolerance of the previous
//!    return; each success extends the verified span by `p` and moves the reference. One
//!    failure starts the search again. In f64 a return counts towards the span only when it
//!    is converged ([`SettleRule::converged`]); otherwise the span starts again there.
//! 3. Settled once the span covers at least `2 max_period` periods, at the first period from
//!    which the rest of the transient is a whole number of cycles (`transient - done` a
//!    multiple of `p`): the recorded hits then start at the same phase of the cycle as after
//!    the full transient, and so does the final state a continuation chain carries on. In
//!    f32 the span must also show no trend ([`Trend`]); if it does, the span starts again.
//!
//! Closeness is the max norm over all eight state components (velocities included, which
//! is stricter than the classifier's position norm) below `tol_close * max(1, |reference|)`.
//! In f64 that is [`SETTLE_TOL_F64`], never above `tol / 100`. A settled f32 orbit keeps a
//! rounding noise of its own (up to 2.3e-6 between consecutive hits on map48's Omega = 0.05
//! row, 1.4e-6 elsewhere), so in f32 returns need only be within the band
//! [`SETTLE_BAND_F32`] (never above `tol / 10`), and the least-squares drift of the span's
//! returns must be below [`SETTLE_TOL_F32`] (never above `tol / 100`): averaged over the
//! span's returns the noise cancels, and a slow approach does not. The comparison is done in
//! the engine's own precision, so `cpu-f32` and the GPU settle at the same period.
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

/// Trend tolerance of the f32 engines (`cpu-f32`, GPU): the least-squares drift over a
/// verified span must stay below this (relative), about 10 f32 ulps at 1, 100 times below
/// the default `--tol`.
pub const SETTLE_TOL_F32: f64 = 1e-6;

/// Closeness band of the f32 engines: each return within this of the last (relative). Above
/// the rounding noise of a settled f32 orbit (up to 2.3e-6 between consecutive hits on
/// map48's Omega = 0.05 row, docs/performance.md), ten times below the default `--tol`; the
/// trend test ([`SETTLE_TOL_F32`]) does the fine work.
pub const SETTLE_BAND_F32: f64 = 1e-5;

/// Rounding floor of f64 hits (relative): a return this close counts at any rate.
pub const SETTLE_FLOOR_F64: f64 = 1e-12;

/// The settling rule of a run: tolerances, precision, the largest period looked for and the
/// transient's length (what a settled lane's skip is aligned to).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SettleRule {
    /// f64: the closeness tolerance; f32: the bound on a span's drift ([`Trend`]).
    pub eps: f64,
    /// Each return within this of the last (times the scale): `eps` in f64, the wider
    /// [`SETTLE_BAND_F32`] in f32.
    pub band: f64,
    /// f64: a return within this (times the scale) counts whatever the convergence rate,
    /// the rounding floor of the precision.
    pub floor: f64,
    /// f64: above the floor a return counts only if the error left, estimated from the
    /// ratio of successive return distances, is below this (times the scale).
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
            let eps = base.min(numerics.tol * 1e-2);
            SettleRule {
                eps,
                band: match f32 {
                    true => SETTLE_BAND_F32.min(numerics.tol * 1e-1),
                    false => eps,
                },
                floor: SETTLE_FLOOR_F64,
                rem: numerics.tol * 1e-2,
                f32,
                max_period: numerics.max_period,
                transient: numerics.transient,
            }
        })
    }

    /// The drift bound as the f32 kernel sees it (`DispatchParams::settle_eps`).
    pub fn eps_f32(&self) -> f32 {
        self.eps as f32
    }

    /// The closeness band as the f32 kernel sees it (`DispatchParams::settle_band`).
    pub fn band_f32(&self) -> f32 {
        self.band as f32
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

    /// Is a return at distance `d` (scale `s`) within the band?
    pub fn close(&self, d: f64, s: f64) -> bool {
        match self.f32 {
            true => (d as f32) < self.band as f32 * s as f32,
            false => d < self.band * s,
        }
    }

    /// Does an f64 return at distance `d`, after one at `prev`, count as converged: at the
    /// rounding floor, or contracting (ratio `r = d / prev < 1`) with the error left,
    /// `d r / (1 - r)` for a geometric approach, below `rem`? A slow approach (a period
    /// doubling's halves merging with a multiplier near 1) does not count, however small
    /// each step. (f32 rounding keeps returns a few ulps apart with a ratio that is noise,
    /// so the f32 rule tests the span's trend instead.)
    pub fn converged(&self, d: f64, prev: f64, s: f64) -> bool {
        if d <= self.floor * s {
            return true;
        }
        let r = d / prev;
        prev > 0.0 && r < 1.0 && d * r / (1.0 - r) < self.rem * s
    }
}

/// The f32 rule's trend of a verified span: the least-squares line through the returns
/// `y_j = h_j - h_0` (`j` = 0 at the hit the span started from, one per lag), per state
/// component, from two running sums. A settled f32 orbit's returns scatter by its rounding
/// noise with no trend, so the fitted drift over the span, `slope (n - 1)`, is that noise
/// averaged down (its spread about `sigma sqrt(12 / n)` for `n` returns); a slow approach (a
/// period doubling's halves merging) drifts by its step times the returns, which the fit
/// keeps. All in f32, in the order of the shader's `settle_drift`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Trend {
    sy: [f32; DIM],
    sjy: [f32; DIM],
}

impl Trend {
    /// Add return `j` (>= 1) of the span that started at `from`.
    fn add(&mut self, j: u32, from: &State<f64>, h: &State<f64>) {
        let jf = j as f32;
        for c in 0..DIM {
            let y = h[c] as f32 - from[c] as f32;
            self.sy[c] += y;
            self.sjy[c] += jf * y;
        }
    }

    /// The largest component's fitted drift over `returns` returns (the span's `n - 1`).
    fn drift(&self, returns: u32) -> f32 {
        let nm1 = returns as f32;
        let n = nm1 + 1.0;
        let sj = nm1 * n * 0.5;
        let sjj = nm1 * n * (2.0 * n - 1.0) / 6.0;
        let q = nm1 / (n * sjj - sj * sj);
        (0..DIM).fold(0f32, |m, c| {
            m.max((n * self.sjy[c] - sj * self.sy[c]).abs() * q)
        })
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
    /// Distance of the last return (f64 rule: the rate test).
    prev: f64,
    /// The hit the verified span started from.
    span_ref: State<f64>,
    /// The span's trend (f32 rule).
    trend: Trend,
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
            trend: Trend::default(),
        }
    }

    /// A new verified span from hit `h` (its `j = 0`).
    fn restart_span(&mut self, h: &State<f64>) {
        (self.span, self.span_ref, self.trend) = (0, *h, Trend::default());
    }

    /// The hit `h` after `done` completed periods; true once the lane has settled.
    pub fn observe(&mut self, done: u32, h: &State<f64>, rule: &SettleRule) -> bool {
        let k = done - self.at;
        let (d, s) = rule.distance(&self.reference, h);
        let close = rule.close(d, s);
        let mut moved = true;
        if self.lag == 0 {
            if close {
                self.restart_span(h);
                // The first return: no ratio yet, so in f64 it counts only at the floor.
                if !rule.f32 && rule.converged(d, 0.0, s) {
                    self.span = k;
                }
                (self.lag, self.prev) = (k, d);
            } else if k < rule.max_period {
                moved = false;
            }
        } else if k == self.lag {
            if !close {
                (self.lag, self.span, self.prev) = (0, 0, 0.0);
            } else if rule.f32 {
                self.span += k;
                self.trend.add(self.span / k, &self.span_ref, h);
            } else if rule.converged(d, self.prev, s) {
                (self.span, self.prev) = (self.span + k, d);
            } else {
                self.restart_span(h);
                self.prev = d;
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
        let due = self.lag != 0
            && self.span >= 2 * rule.max_period
            && (rule.transient - done).is_multiple_of(self.lag);
        if !due || !rule.f32 {
            return due;
        }
        let (_, scale) = rule.distance(&self.span_ref, h);
        if self.trend.drift(self.span / self.lag) < rule.eps_f32() * scale as f32 {
            return true;
        }
        // A trend: the orbit still moves. Verify a fresh span from here.
        self.restart_span(h);
        false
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
            band: SETTLE_TOL_F64,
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

    /// Deterministic noise, uniform in [-a, a] (a hash of `t`, so tests repeat exactly).
    fn noise(t: u32, a: f64) -> f64 {
        let x = (t as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11;
        a * (2.0 * (x as f64 / (1u64 << 53) as f64) - 1.0)
    }

    #[test]
    fn f32_noise_settles_by_the_trend_test_and_a_slow_f32_approach_does_not() {
        // A settled f32 orbit: hits wander by a few ulps with no trend.
        let ulps = |t: u32| 0.3 + [0.0, 3e-8, -6e-8, 9e-8, -3e-8][(t * 7 % 5) as usize];
        let t = settles_at_f32(500, ulps).expect("a noisy fixed point settles");
        assert!(t <= 2 * 32 + 32 + 2, "{t}");
        // The noise of map48's Omega = 0.05 points: consecutive hits up to 2.3e-6 apart,
        // above SETTLE_TOL_F32, which the rule of closeness alone never settled.
        let coarse = |t: u32| 0.3 + noise(t, 1.2e-6);
        let t = settles_at_f32(500, coarse).expect("a coarse-noise fixed point settles");
        assert!(t <= 2 * 32 + 32 + 2, "{t}");
        // Period-2 orbits whose halves merge slowly: each return moves by 2e-7..4e-7, within
        // the band and at a rate too slow for a rate test, so only the span's trend shows the
        // approach; again with that noise on top. Settling before the transient's end must
        // give the class the full transient gives: the halves on the same side of --tol
        // (1e-4) at the settling period as at period 1000.
        for a in [0.0, 1.2e-6] {
            for (gap0, mult) in [(2e-4, 0.9985f64), (4e-4, 0.9995), (1.2e-4, 0.999)] {
                let gap = move |t: u32| gap0 * mult.powi(t as i32 / 2);
                let x = move |t: u32| {
                    0.2 + if t.is_multiple_of(2) { gap(t) } else { -gap(t) } + noise(t, a)
                };
                if let Some(t) = settles_at_f32(1000, x) {
                    assert_eq!(
                        gap(t) > 1e-4,
                        gap(1000) > 1e-4,
                        "{gap0} x {mult}, noise {a:e}: settled at {t} with the halves {:e} \
                         apart, {:e} at 1000",
                        gap(t),
                        gap(1000)
                    );
                }
            }
        }
        // A slow approach to a fixed point inside the band, 3e-8 a period (6e-6 from the
        // point at period 0, 1e-4 at the default tolerance's scale would be the same test):
        // the trend keeps it from settling while the drift over a span is above 1e-6.
        let creep = |t: u32| 0.3 + 6e-6 * (1.0 - t as f64 / 200.0).max(0.0);
        let t = settles_at_f32(1000, creep).expect("settles once it stops");
        assert!(
            t >= 200 - 32,
            "settled at {t} while still moving by 3e-8 a period"
        );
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
        assert_eq!(r.band, SETTLE_BAND_F32);
        assert!(close(1.0, 1.0 + 5e-6));
        assert!(!close(1.0, 1.0 + 2e-5));
        // Scaled by the reference's size.
        assert!(close(4.0, 4.0 + 3e-5));
        n.tol = 1e-6;
        assert_eq!(SettleRule::of(&n, false).unwrap().eps, SETTLE_TOL_F64);
        assert_eq!(SettleRule::of(&n, true).unwrap().eps, n.tol * 1e-2);
        assert_eq!(SettleRule::of(&n, true).unwrap().band, n.tol * 1e-1);
        n.lyapunov = true;
        assert_eq!(SettleRule::of(&n, true), None, "never with the tangent run");
        n.lyapunov = false;
        n.early_exit = false;
        assert_eq!(SettleRule::of(&n, true), None);
    }
}
