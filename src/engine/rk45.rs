//! The reference engine: adaptive Dormand–Prince 5(4) in f64, one point per rayon task.
//!
//! Each forcing period is one [`Dopri5::integrate`] call over local time `[0, T]`, so every
//! section time is hit exactly and the forcing phase `Omega t` never grows beyond `2 pi`. The
//! step size carries from one period to the next. The largest step is `T / 16` so the
//! controller cannot step over a whole forcing cycle. A point diverges at the first accepted
//! state with the journal at a pole, or when the integrator gives up (step underflow).

use super::metrics::{Metrics, Recorder};
use super::run::{drive_one, PeriodStepper, PointRun, StepObserver, Stoppable};
use super::PointEngine;
use super::Stop;
use crate::integrate::dopri5::{Dopri5, Options, Stats};
use crate::integrate::rk4::{steps_per_period, ForcingTable, Stage};
use crate::integrate::tangent::{start_vector, Benettin, Dual};
use crate::model::{self, Coeffs, Params, State};
use crate::plan::Plan;

/// Dormand–Prince reference engine.
#[derive(Debug, Default)]
pub struct Rk45Engine {
    pub stop: Stop,
}

/// The reference solver for one point: the plan's tolerances, steps of at most `T / 16`.
fn solver<const N: usize>(plan: &Plan, period: f64) -> Dopri5<N> {
    Dopri5::new(Options {
        rtol: plan.numerics.rtol,
        atol: plan.numerics.atol,
        h_max: period / 16.0,
        max_steps: 10_000_000,
    })
}

/// One point's Dormand–Prince run, plain (`N = 8`) or with the tangent (`N = 16`: the
/// tangent's right-hand side `J(s) v` from dual numbers, renormalised every period as in
/// the fixed-step engines). The driver's observer is not called: adaptive steps are not
/// the fixed-step series `inspect` shows.
pub struct Rk45Point<const N: usize> {
    coeffs: Coeffs<f64>,
    omega: f64,
    period: f64,
    solver: Dopri5<N>,
    y: [f64; N],
    benettin: Benettin,
    params: Params,
    /// The fixed-step grid of the recorded periods' metrics (the RK4 engines' `N` steps of
    /// `T / N`), sampled from each accepted step's dense output.
    grid: ForcingTable<f64>,
    recorder: Recorder<f64>,
}

impl<const N: usize> Rk45Point<N> {
    pub fn new(plan: &Plan, params: &Params, start: State<f64>) -> Self {
        let period = params.period();
        let v0 = start_vector::<8>();
        Rk45Point {
            coeffs: Coeffs::new(params),
            omega: params.omega,
            period,
            solver: solver::<N>(plan, period),
            y: std::array::from_fn(|i| if i < 8 { start[i] } else { v0[i - 8] }),
            benettin: Benettin::default(),
            params: *params,
            grid: ForcingTable::new(steps_per_period(period, plan.numerics.max_step)),
            recorder: Recorder::new(params),
        }
    }

    /// The solver's counters so far.
    pub fn stats(&self) -> Stats {
        self.solver.stats
    }

    fn duals(&self) -> [Dual<f64>; 8] {
        std::array::from_fn(|i| Dual::new(self.y[i], self.y[i + 8]))
    }
}

impl<const N: usize> PeriodStepper for Rk45Point<N> {
    fn lanes(&self) -> usize {
        1
    }
    fn advance<O: StepObserver>(&mut self, alive: &mut [bool], _observer: &mut O) {
        let (c, omega, period) = (self.coeffs, self.omega, self.period);
        let cd = c.map(|x| Dual::new(x, 0.0));
        let f = move |t: f64, y: &[f64; N]| -> [f64; N] {
            let (cs, sn) = ((omega * t).cos(), (omega * t).sin());
            if N == 8 {
                let s: State<f64> = std::array::from_fn(|i| y[i]);
                let f = model::rhs(&c, cs, sn, &s);
                std::array::from_fn(|i| f[i])
            } else {
                let s: [Dual<f64>; 8] = std::array::from_fn(|i| Dual::new(y[i], y[i + 8]));
                let dc = |x: f64| Dual::new(x, 0.0);
                let f = model::rhs(&cd, dc(cs), dc(sn), &s);
                std::array::from_fn(|i| if i < 8 { f[i].v } else { f[i - 8].d })
            }
        };
        let (solver, y, rec, grid) = (
            &mut self.solver,
            &mut self.y,
            &mut self.recorder,
            &self.grid,
        );
        // The next grid step whose end the metrics sample.
        let mut next = 0u32;
        // The whole integration in the FMA build: `integrate_until` is inlined into it.
        let res = model::with_fma(
            #[inline(always)]
            || {
                solver.integrate_until(f, 0.0, period, y, |step| {
                    while rec.recording() && next < grid.n {
                        let last = next + 1 == grid.n;
                        let t = period * (next + 1) as f64 / grid.n as f64;
                        if !last && t > step.t1 || last && step.t1 < period {
                            break;
                        }
                        let s: State<f64> = step.at(if last { period } else { t });
                        rec.step(grid.at(next, Stage::End), &s);
                        next += 1;
                    }
                    model::is_diverged(&std::array::from_fn(|i| step.y1[i]))
                })
            },
        );
        rec.end_period();
        alive[0] = matches!(res, Ok(None));
    }
    fn record_start(&mut self, _lane: usize, s: &State<f64>) {
        self.recorder.start(s);
    }
    fn metrics(&self, _lane: usize, record: u32) -> Option<Metrics> {
        let steps = record as u64 * self.grid.n as u64;
        self.recorder.finish(steps, &self.params)
    }
    fn state(&self, _lane: usize) -> State<f64> {
        std::array::from_fn(|i| self.y[i])
    }
    fn end_period(&mut self, recorded: &[bool]) {
        let recorded = recorded[0]; // one lane
        if N == 16 {
            let mut d = self.duals();
            self.benettin.renormalise(&mut d, recorded);
            for (i, x) in d.iter().enumerate() {
                self.y[i + 8] = x.d;
            }
        }
    }
    fn exponent(&self, _lane: usize) -> Option<f64> {
        if N == 16 {
            self.benettin.exponent(self.period)
        } else {
            None
        }
    }
}

/// One point with Dormand–Prince on the state and its tangent: the largest Lyapunov exponent
/// as in the fixed-step engines.
pub fn run_point_rk45_tangent(
    plan: &Plan,
    params: &Params,
    start: State<f64>,
    stop: &Stop,
) -> PointRun {
    let p = Rk45Point::<16>::new(plan, params, start);
    drive_one(&plan.numerics, &mut Stoppable::new(p, stop))
}

/// Integrate one point from `start` with Dormand–Prince; also returns the solver's counters.
pub fn run_point_rk45(
    plan: &Plan,
    params: &Params,
    start: State<f64>,
    stop: &Stop,
) -> (PointRun, Stats) {
    let mut p = Stoppable::new(Rk45Point::<8>::new(plan, params, start), stop);
    let run = drive_one(&plan.numerics, &mut p);
    (run, p.inner().stats())
}

impl PointEngine for Rk45Engine {
    const NAME: &'static str = "rk45";
    const CHAINS_PER_THREAD: u64 = 16;
    // Fixed-step equivalent: 5e6 lane-steps/s per thread measured
    // (`results/bench/runs/2026-12-13T0649Z-xeon-2c/report.md`; 1.9e6 on the current machine, LATEST.md).
    const RATE_PER_THREAD: f64 = 4.0e6;
    fn point(&self, plan: &Plan, params: &Params, start: State<f64>) -> PointRun {
        if plan.numerics.lyapunov {
            run_point_rk45_tangent(plan, params, start, &self.stop)
        } else {
            run_point_rk45(plan, params, start, &self.stop).0
        }
    }
    fn stop(&mut self) -> &mut Stop {
        &mut self.stop
    }
}
