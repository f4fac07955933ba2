//! Dormand–Prince 5(4) with adaptive steps: the accuracy reference of this project.
//!
//! Tableau: J. R. Dormand and P. J. Prince, "A family of embedded Runge–Kutta formulae",
//! J. Comput. Appl. Math. 6 (1980) 19–26; coefficients as printed in Hairer, Nørsett and
//! Wanner, *Solving Ordinary Differential Equations I*, 2nd ed., Table II.5.2 (the same as
//! MATLAB's `ode45`, which the seed paper used). The 5th-order solution is propagated (local
//! extrapolation); the last stage is evaluated at the new point and reused as the first stage
//! of the next step (FSAL).
//!
//! Step control is the standard one of Hairer's `DOPRI5`: the error is the RMS over
//! components of `e_i / (atol + rtol max(|y0_i|, |y1_i|))`, the new step
//! `h * clamp(0.9 err^(-1/5), 0.2, 10)`, and no growth right after a rejection.
//! [`Dopri5::integrate`] stops exactly at the requested end time by clipping the last step;
//! the clipped step does not shrink the step carried to the next call.

const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
// 5th-order weights, also row 7 of the tableau (FSAL).
const B1: f64 = 35.0 / 384.0;
const B3: f64 = 500.0 / 1113.0;
const B4: f64 = 125.0 / 192.0;
const B5: f64 = -2187.0 / 6784.0;
const B6: f64 = 11.0 / 84.0;
// Error weights: b - b_hat, with b_hat the embedded 4th-order weights.
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;

/// Tolerances and limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    pub rtol: f64,
    pub atol: f64,
    /// Largest step allowed (also the first step tried when no better guess exists).
    pub h_max: f64,
    /// Give up after this many steps in one [`Dopri5::integrate`] call.
    pub max_steps: u64,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            rtol: 1e-10,
            atol: 1e-12,
            h_max: f64::INFINITY,
            max_steps: 10_000_000,
        }
    }
}

/// Work counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    pub evaluations: u64,
    pub accepted: u64,
    pub rejected: u64,
}

/// Why an integration stopped early.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    #[error("step size underflow at t = {t} (h = {h})")]
    StepTooSmall { t: f64, h: f64 },
    #[error("more than {0} steps")]
    TooManySteps(u64),
    #[error("non-finite state at t = {t}")]
    NonFinite { t: f64 },
}

/// An adaptive integrator for `N`-dimensional systems; keeps its step size and FSAL stage
/// between calls to [`Dopri5::integrate`].
#[derive(Debug, Clone)]
pub struct Dopri5<const N: usize> {
    pub opts: Options,
    pub stats: Stats,
    h: Option<f64>,
}

impl<const N: usize> Dopri5<N> {
    pub fn new(opts: Options) -> Self {
        Dopri5 {
            opts,
            stats: Stats::default(),
            h: None,
        }
    }

    #[inline(always)]
    fn error_norm(&self, y0: &[f64; N], y1: &[f64; N], err: &[f64; N]) -> f64 {
        let mut acc = 0.0;
        for i in 0..N {
            let sc = self.opts.atol + self.opts.rtol * y0[i].abs().max(y1[i].abs());
            let r = err[i] / sc;
            acc += r * r;
        }
        (acc / N as f64).sqrt()
    }

    /// Hairer's starting step guess (HNW I, II.4): from the sizes of `y`, `f` and a second
    /// derivative estimate.
    fn initial_step(
        &mut self,
        f: &mut impl FnMut(f64, &[f64; N]) -> [f64; N],
        t: f64,
        y: &[f64; N],
        f0: &[f64; N],
    ) -> f64 {
        let sc: [f64; N] = std::array::from_fn(|i| self.opts.atol + self.opts.rtol * y[i].abs());
        let norm = |v: &[f64; N]| {
            (v.iter().zip(&sc).map(|(a, s)| (a / s).powi(2)).sum::<f64>() / N as f64).sqrt()
        };
        let d0 = norm(y);
        let d1 = norm(f0);
        let h0 = if d0 < 1e-5 || d1 < 1e-5 {
            1e-6
        } else {
            0.01 * d0 / d1
        };
        let h0 = h0.min(self.opts.h_max);
        let y1: [f64; N] = std::array::from_fn(|i| y[i] + h0 * f0[i]);
        let f1 = f(t + h0, &y1);
        self.stats.evaluations += 1;
        let df: [f64; N] = std::array::from_fn(|i| f1[i] - f0[i]);
        let d2 = norm(&df) / h0;
        let h1 = if d1.max(d2) <= 1e-15 {
            (h0 * 1e-3).max(1e-6)
        } else {
            (0.01 / d1.max(d2)).powf(1.0 / 5.0)
        };
        (100.0 * h0).min(h1).min(self.opts.h_max)
    }

    /// Integrate `y' = f(t, y)` from `t0` to exactly `t1` (`t1 > t0`), updating `y`.
    pub fn integrate(
        &mut self,
        f: impl FnMut(f64, &[f64; N]) -> [f64; N],
        t0: f64,
        t1: f64,
        y: &mut [f64; N],
    ) -> Result<(), Error> {
        self.integrate_until(f, t0, t1, y, |_| false).map(|_| ())
    }

    /// As [`Dopri5::integrate`], calling `accepted` with each accepted step; stop after the
    /// first one for which it returns true: `Ok(Some(t))` then, `Ok(None)` when `t1` was
    /// reached.
    #[inline(always)] // into the caller's FMA build (`engine::rk45`)
    pub fn integrate_until(
        &mut self,
        mut f: impl FnMut(f64, &[f64; N]) -> [f64; N],
        t0: f64,
        t1: f64,
        y: &mut [f64; N],
        mut accepted: impl FnMut(Accepted<'_, N>) -> bool,
    ) -> Result<Option<f64>, Error> {
        let mut t = t0;
        let mut k1 = f(t, y);
        self.stats.evaluations += 1;
        let mut h = match self.h {
            Some(h) => h,
            None => self.initial_step(&mut f, t, y, &k1),
        };
        let mut just_rejected = false;
        let mut steps = 0u64;
        while t < t1 {
            steps += 1;
            if steps > self.opts.max_steps {
                return Err(Error::TooManySteps(self.opts.max_steps));
            }
            let remaining = t1 - t;
            // Clip at the boundary; a step within rounding of the end lands on it exactly.
            let last = h >= remaining * (1.0 - 1e-12);
            let hs = if last { remaining } else { h };
            if hs <= f64::EPSILON * t.abs().max(1.0) {
                return Err(Error::StepTooSmall { t, h: hs });
            }

            let t_new = if last { t1 } else { t + hs };
            let (y_new, k7, err) = trial(&mut f, (t, t_new, hs), y, &k1);
            self.stats.evaluations += 6;
            let en = self.error_norm(y, &y_new, &err);
            if !en.is_finite() {
                // A non-finite error estimate: shrink hard, or give up if the state itself blew up.
                if y_new.iter().any(|v| !v.is_finite()) && hs < 1e-12 {
                    return Err(Error::NonFinite { t });
                }
                h = hs * 0.2;
                just_rejected = true;
                self.stats.rejected += 1;
                continue;
            }
            let fac = (0.9 * en.powf(-0.2)).clamp(0.2, 10.0);
            if en <= 1.0 {
                self.stats.accepted += 1;
                let step = Accepted {
                    t0: t,
                    y0: y,
                    f0: &k1,
                    t1: t_new,
                    y1: &y_new,
                    f1: &k7,
                };
                let stop = accepted(step);
                t = t_new;
                *y = y_new;
                k1 = k7;
                let grow = if just_rejected { fac.min(1.0) } else { fac };
                // A clipped last step says little about the natural step: keep the larger.
                let h_next = (hs * grow).min(self.opts.h_max);
                h = if last { h.max(h_next) } else { h_next };
                just_rejected = false;
                if stop {
                    self.h = Some(h);
                    return Ok(Some(t));
                }
            } else {
                self.stats.rejected += 1;
                h = hs * fac.min(1.0);
                just_rejected = true;
            }
        }
        self.h = Some(h);
        Ok(None)
    }
}

/// An accepted step from `(t0, y0)` to `(t1, y1)`, with the slopes at both ends.
#[derive(Debug, Clone, Copy)]
pub struct Accepted<'a, const N: usize> {
    pub t0: f64,
    pub y0: &'a [f64; N],
    pub f0: &'a [f64; N],
    pub t1: f64,
    pub y1: &'a [f64; N],
    pub f1: &'a [f64; N],
}

impl<const N: usize> Accepted<'_, N> {
    /// The cubic Hermite interpolant through both ends and their slopes at `t` in
    /// `[t0, t1]`, its first `M` components: the step's dense output, accurate to
    /// O(h^4), which is below the step's own error for the tolerances used here.
    pub fn at<const M: usize>(&self, t: f64) -> [f64; M] {
        let h = self.t1 - self.t0;
        let th = (t - self.t0) / h;
        let (t2, t3) = (th * th, th * th * th);
        let (a0, b0) = (2.0 * t3 - 3.0 * t2 + 1.0, (t3 - 2.0 * t2 + th) * h);
        let (a1, b1) = (3.0 * t2 - 2.0 * t3, (t3 - t2) * h);
        std::array::from_fn(|i| {
            a0 * self.y0[i] + b0 * self.f0[i] + a1 * self.y1[i] + b1 * self.f1[i]
        })
    }
}

/// One trial step of the tableau from `(t, y)` with slope `k1`, of size `hs`, ending at
/// `t_new` (`t1` exactly on a clipped last step): the 5th-order state, its slope (the next
/// step's `k1`, first same as last) and the embedded error estimate. The step-size control
/// is the caller's.
#[inline(always)]
fn trial<const N: usize>(
    f: &mut impl FnMut(f64, &[f64; N]) -> [f64; N],
    (t, t_new, hs): (f64, f64, f64),
    y: &[f64; N],
    k1: &[f64; N],
) -> ([f64; N], [f64; N], [f64; N]) {
    let y2: [f64; N] = std::array::from_fn(|i| y[i] + hs * A21 * k1[i]);
    let k2 = f(t + C2 * hs, &y2);
    let y3: [f64; N] = std::array::from_fn(|i| y[i] + hs * (A31 * k1[i] + A32 * k2[i]));
    let k3 = f(t + C3 * hs, &y3);
    let y4: [f64; N] =
        std::array::from_fn(|i| y[i] + hs * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]));
    let k4 = f(t + C4 * hs, &y4);
    let y5: [f64; N] = std::array::from_fn(|i| {
        y[i] + hs * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i])
    });
    let k5 = f(t + C5 * hs, &y5);
    let y6: [f64; N] = std::array::from_fn(|i| {
        y[i] + hs * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i])
    });
    let k6 = f(t + hs, &y6);
    let y_new: [f64; N] = std::array::from_fn(|i| {
        y[i] + hs * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i])
    });
    let k7 = f(t_new, &y_new);
    let err: [f64; N] = std::array::from_fn(|i| {
        hs * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i])
    });
    (y_new, k7, err)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrate::reference::{assert_order, ForcedOscillator};

    fn run(rtol: f64, atol: f64) -> (f64, Stats) {
        let prob = ForcedOscillator::default();
        let mut y = prob.y0();
        let mut d = Dopri5::<2>::new(Options {
            rtol,
            atol,
            ..Options::default()
        });
        d.integrate(|t, y| prob.rhs(t, y), 0.0, prob.t_end, &mut y)
            .unwrap();
        let ex = prob.exact(prob.t_end);
        ((y[0] - ex[0]).abs().max((y[1] - ex[1]).abs()), d.stats)
    }

    #[test]
    fn matches_analytic_solution_at_reference_tolerance() {
        let (err, stats) = run(1e-10, 1e-12);
        assert!(err < 1e-8, "error {err}");
        assert!(stats.accepted > 10 && stats.evaluations >= 6 * stats.accepted);
    }

    #[test]
    fn fifth_order_behaviour() {
        // With steps fixed by h_max (tolerances loose enough never to bind), the global error
        // falls like h^5.
        let prob = ForcedOscillator::default();
        let err = |h: f64| {
            let mut y = prob.y0();
            let mut d = Dopri5::<2>::new(Options {
                rtol: 1.0,
                atol: 1.0,
                h_max: h,
                ..Options::default()
            });
            d.integrate(|t, y| prob.rhs(t, y), 0.0, prob.t_end, &mut y)
                .unwrap();
            prob.error_at_end(&y)
        };
        let e: Vec<f64> = [0.4, 0.2, 0.1].iter().map(|&h| err(h)).collect();
        assert_order(&e, 4.6..5.6);
    }

    #[test]
    fn tolerance_controls_error() {
        let (e_loose, s_loose) = run(1e-6, 1e-8);
        let (e_tight, s_tight) = run(1e-10, 1e-12);
        assert!(e_tight < e_loose / 100.0, "{e_tight} vs {e_loose}");
        assert!(s_tight.accepted > s_loose.accepted);
    }

    #[test]
    fn lands_exactly_on_end_time() {
        let mut seen_last = 0.0;
        let mut y = [1.0, 0.0];
        let mut d = Dopri5::<2>::new(Options::default());
        d.integrate(
            |t, y| {
                seen_last = t;
                [y[1], -y[0]]
            },
            0.0,
            std::f64::consts::PI,
            &mut y,
        )
        .unwrap();
        assert_eq!(seen_last, std::f64::consts::PI);
        assert!((y[0] + 1.0).abs() < 1e-9);
    }
}
