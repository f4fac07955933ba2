//! Classical fixed-step Runge–Kutta 4 with the clock kept as an integer step counter.
//!
//! A forcing period T is split into exactly `N = ceil(T / max_step)` steps of `h = T / N`, so
//! the section time `tau_n = n T` is always a step boundary. The forcing phase is never
//! computed from an accumulated float time: [`ForcingTable`] holds `cos`/`sin` of the phase at
//! every half step of one period (`2N + 1` entries, computed in f64 and rounded once), indexed
//! by the step counter. The GPU shader (`shaders/rk4.wgsl`) uses the same table and the same
//! stage order as [`step`], which is why the f32 instance of this file is its CPU twin.

use num_traits::Float;

use crate::model::{self, Coeffs, Real, State};

/// Where within a step a stage is evaluated: the three time points of classical RK4.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// t
    Start,
    /// t + h/2
    Mid,
    /// t + h
    End,
}

/// Steps per forcing period for a maximum step: `N = ceil(T / max_step)`, at least 1.
pub fn steps_per_period(period: f64, max_step: f64) -> u32 {
    // The small slack keeps T/max_step that is an integer up to rounding from adding a step.
    let n = (period / max_step * (1.0 - 1e-12)).ceil();
    n.max(1.0) as u32
}

/// One classical RK4 step of size `h` for any right-hand side `f(stage, y)`.
///
/// The update is written `y + h/6 (k1 + 2 k2 + 2 k3 + k4)` in that order, the stage arguments
/// `y + a k` and the update's `y + h/6 (...)` each one fused multiply-add; the shader does the
/// same (`fma()`) so the f32 twin matches it operation for operation.
#[inline(always)]
pub fn step<T: Real, const N: usize>(
    f: impl FnMut(Stage, &[T; N]) -> [T; N],
    y: &[T; N],
    h: T,
) -> [T; N] {
    step_sized(f, y, StepSize::new(h))
}

/// A step size with the fractions RK4 uses, computed once per run of steps: LLVM did not
/// hoist `h / 6` out of the SIMD group's step loop, a division per step.
#[derive(Debug, Clone, Copy)]
pub struct StepSize<T> {
    h: T,
    half_h: T,
    sixth_h: T,
}

impl<T: Real> StepSize<T> {
    #[inline(always)]
    pub fn new(h: T) -> Self {
        StepSize {
            h,
            half_h: h / T::splat(2.0),
            sixth_h: h / T::splat(6.0),
        }
    }
}

/// [`step`] with its size's fractions already computed (the same operations).
#[inline(always)]
pub fn step_sized<T: Real, const N: usize>(
    mut f: impl FnMut(Stage, &[T; N]) -> [T; N],
    y: &[T; N],
    size: StepSize<T>,
) -> [T; N] {
    let StepSize { h, half_h, sixth_h } = size;
    let two = T::splat(2.0);
    let k1 = f(Stage::Start, y);
    let k2 = f(Stage::Mid, &axpy(y, half_h, &k1));
    let k3 = f(Stage::Mid, &axpy(y, half_h, &k2));
    let k4 = f(Stage::End, &axpy(y, h, &k3));
    let mut out = *y;
    each::<N>(
        #[inline(always)]
        |i| out[i] = sixth_h.mul_add(k1[i] + two * k2[i] + two * k3[i] + k4[i], y[i]),
    );
    out
}

/// `y + a k`, element by element, fused.
#[inline(always)]
fn axpy<T: Real, const N: usize>(y: &[T; N], a: T, k: &[T; N]) -> [T; N] {
    let mut out = *y;
    each::<N>(
        #[inline(always)]
        |i| out[i] = a.mul_add(k[i], y[i]),
    );
    out
}

/// `f(i)` for `i` in `0..N`, in order, eight at a time written out by hand. A plain loop is
/// what LLVM fully unrolls for 8-lane bundles, but not for 16-lane ones (the body is over its
/// size limit); its loop vectoriser then vectorises across the state components with gathers
/// and scatters, and the 16-lane SIMD group ran 13x slower (`docs/performance.md`). Written
/// out, each component's operations stay whole-bundle vector instructions.
#[inline(always)]
pub fn each<const N: usize>(mut f: impl FnMut(usize)) {
    let mut i = 0;
    while i + 8 <= N {
        f(i);
        f(i + 1);
        f(i + 2);
        f(i + 3);
        f(i + 4);
        f(i + 5);
        f(i + 6);
        f(i + 7);
        i += 8;
    }
    while i < N {
        f(i);
        i += 1;
    }
}

/// `cos`/`sin` of the forcing phase at every half step of one period.
#[derive(Debug, Clone)]
pub struct ForcingTable<T> {
    /// Steps per period.
    pub n: u32,
    /// Entry `m` is the phase `pi m / N`, `m = 0 ..= 2N`.
    pub cos_sin: Vec<(T, T)>,
}

impl<T: Real> ForcingTable<T> {
    pub fn new(n: u32) -> Self {
        let cos_sin = (0..=2 * n as u64)
            .map(|m| {
                let ph = std::f64::consts::PI * m as f64 / n as f64;
                (T::splat(ph.cos()), T::splat(ph.sin()))
            })
            .collect();
        ForcingTable { n, cos_sin }
    }

    /// Phase at stage `stage` of step `j` (0-based within the period).
    #[inline(always)]
    pub fn at(&self, j: u32, stage: Stage) -> (T, T) {
        let m = 2 * j as usize
            + match stage {
                Stage::Start => 0,
                Stage::Mid => 1,
                Stage::End => 2,
            };
        self.cos_sin[m]
    }
}

/// A rotor point ready to step: its coefficients, step size and forcing table.
#[derive(Debug, Clone)]
pub struct RotorStepper<T> {
    pub coeffs: Coeffs<T>,
    pub h: T,
    pub table: ForcingTable<T>,
}

impl<T: Real + Float> RotorStepper<T> {
    pub fn new(params: &model::Params, max_step: f64) -> Self {
        let period = params.period();
        let n = steps_per_period(period, max_step);
        RotorStepper {
            coeffs: Coeffs::new(params),
            h: <T as Real>::splat(period / n as f64),
            table: ForcingTable::new(n),
        }
    }

    /// Steps per period.
    pub fn n(&self) -> u32 {
        self.table.n
    }

    /// Advance one full forcing period in place. Returns `false` (and stops) as soon as the
    /// state diverges (MODEL.md: journal at a pole or non-finite state).
    #[inline]
    pub fn period(&self, s: &mut State<T>) -> bool {
        self.period_observed(s, |_, _| {})
    }

    /// [`RotorStepper::period`], calling `on_step` with the phase at its end and the state
    /// after every step that did not diverge.
    #[inline(always)]
    pub fn period_observed(
        &self,
        s: &mut State<T>,
        mut on_step: impl FnMut((T, T), &State<T>),
    ) -> bool {
        let table = &self.table;
        period_steps(
            table,
            &self.coeffs,
            self.h,
            |x| x,
            s,
            |j, s| {
                if model::is_diverged(s) {
                    return false;
                }
                on_step(table.at(j, Stage::End), s);
                true
            },
        )
    }
}

/// The steps of one forcing period: `table.n` RK4 steps of `h` of the rotor's right-hand side
/// with coefficients `coeffs`, in any arithmetic `U` that the table's entries `lift` into
/// (f32/f64 as they are, dual numbers for tangents, SIMD lanes). After step `j` (0-based
/// within the period, so its end's phase is `table.at(j, Stage::End)`)
/// `after_step(j, &mut state)` decides whether to go on; it returns `false` to stop (diverged).
/// Every fixed-step CPU path steps through this one loop. Returns whether it went on to the
/// end of the period.
#[inline(always)]
pub fn period_steps<T: Real, U: Real>(
    table: &ForcingTable<T>,
    coeffs: &Coeffs<U>,
    h: U,
    lift: impl Fn(T) -> U,
    s: &mut State<U>,
    mut after_step: impl FnMut(u32, &mut State<U>) -> bool,
) -> bool {
    let size = StepSize::new(h);
    for j in 0..table.n {
        *s = step_sized(
            #[inline(always)]
            |stage, y| {
                let (c, sn) = table.at(j, stage);
                model::rhs(coeffs, lift(c), lift(sn), y)
            },
            s,
            size,
        );
        if !after_step(j, s) {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrate::reference::{assert_order, ForcedOscillator};

    #[test]
    fn fourth_order_convergence() {
        let prob = ForcedOscillator::default();
        let errs: Vec<f64> = [50, 100, 200, 400]
            .iter()
            .map(|&n| prob.error_at_end(&prob.rk4(n)))
            .collect();
        assert_order(&errs, 3.8..4.3);
    }

    #[test]
    fn steps_per_period_is_ceiling() {
        assert_eq!(steps_per_period(1.0, 0.02), 50);
        assert_eq!(steps_per_period(1.001, 0.02), 51);
        assert_eq!(steps_per_period(0.001, 0.02), 1);
        let t = std::f64::consts::TAU / 0.75;
        assert_eq!(steps_per_period(t, 0.02), 419);
    }

    #[test]
    fn forcing_table_is_exact_at_period_ends() {
        let t = ForcingTable::<f32>::new(419);
        assert_eq!(t.cos_sin[0], (1.0, 0.0));
        let (c, s) = t.cos_sin[2 * 419];
        assert_eq!(c, 1.0);
        assert!(s.abs() < 1e-6);
        let (c, _) = t.cos_sin[419];
        assert_eq!(c, -1.0);
    }
}
