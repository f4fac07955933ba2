//! The reference engine: adaptive Dormand–Prince 5(4) in f64, one point per rayon task.
//!
//! Each forcing period is one [`Dopri5::integrate`] call over local time `[0, T]`, so every
//! section time is hit exactly and the forcing phase `Omega t` never grows beyond `2 pi`. The
//! step size carries from one period to the next. The largest step is `T / 16` so the
//! controller cannot step over a whole forcing cycle. A point diverges at the first accepted
//! state with the journal at a pole, or when the integrator gives up (step underflow).

use std::ops::Range;

use super::{next_start, par_chains, Engine, EngineInfo};
use crate::integrate::dopri5::{Dopri5, Options};
use crate::model::{self, Coeffs, State};
use crate::plan::{Plan, Tile};
use crate::section::{run_point, PointRun};

/// Dormand–Prince reference engine.
#[derive(Debug, Default)]
pub struct Rk45Engine;

/// The reference solver for one point: the plan's tolerances, steps of at most `T / 16`.
fn solver<const N: usize>(plan: &Plan, period: f64) -> Dopri5<N> {
    Dopri5::new(Options {
        rtol: plan.numerics.rtol,
        atol: plan.numerics.atol,
        h_max: period / 16.0,
        max_steps: 10_000_000,
    })
}

/// One point with Dormand–Prince on the state and its tangent (16 equations, the tangent's
/// right-hand side `J(s) v` from dual numbers); the exponent as in the fixed-step engines.
pub fn run_point_rk45_tangent(plan: &Plan, params: &model::Params, start: State<f64>) -> PointRun {
    use crate::integrate::tangent::{start_vector, Benettin, Dual};
    let c = Coeffs::<f64>::new(params);
    let dc = |x: f64| Dual::new(x, 0.0);
    let cd = c.map(dc);
    let period = params.period();
    let omega = params.omega;
    let mut solver = solver::<16>(plan, period);
    let v0 = start_vector::<8>();
    let mut y: [f64; 16] = std::array::from_fn(|i| if i < 8 { start[i] } else { v0[i - 8] });
    let n = &plan.numerics;
    let mut b = Benettin::default();
    let mut hits = Vec::new();
    let state = |y: &[f64; 16]| -> State<f64> { std::array::from_fn(|i| y[i]) };
    for p in 0..n.transient + n.record {
        let before = state(&y);
        let res = solver.integrate_until(
            |t, y| {
                let ph = omega * t;
                let s: [Dual<f64>; 8] = std::array::from_fn(|i| Dual::new(y[i], y[i + 8]));
                let f = model::rhs(&cd, dc(ph.cos()), dc(ph.sin()), &s);
                std::array::from_fn(|i| if i < 8 { f[i].v } else { f[i - 8].d })
            },
            0.0,
            period,
            &mut y,
            |y| model::is_diverged(&std::array::from_fn(|i| y[i])),
        );
        if !matches!(res, Ok(None)) {
            return PointRun {
                hits,
                diverged_at: Some(p),
                final_state: before,
                lyapunov: None,
            };
        }
        let mut d: [Dual<f64>; 8] = std::array::from_fn(|i| Dual::new(y[i], y[i + 8]));
        b.renormalise(&mut d, p >= n.transient);
        for i in 0..8 {
            y[i + 8] = d[i].d;
        }
        if p >= n.transient {
            hits.push(state(&y));
        }
    }
    PointRun {
        hits,
        diverged_at: None,
        final_state: state(&y),
        lyapunov: b.exponent(period),
    }
}

/// Integrate one point from `start` with Dormand–Prince; also returns the solver's counters.
pub fn run_point_rk45(
    plan: &Plan,
    params: &model::Params,
    start: State<f64>,
) -> (PointRun, crate::integrate::dopri5::Stats) {
    let c = Coeffs::<f64>::new(params);
    let period = params.period();
    let omega = params.omega;
    let mut solver = solver::<8>(plan, period);
    let run = run_point(
        &plan.numerics,
        start,
        |x| x,
        |s| {
            let res = solver.integrate_until(
                |t, y| {
                    let ph = omega * t;
                    model::rhs(&c, ph.cos(), ph.sin(), y)
                },
                0.0,
                period,
                s,
                model::is_diverged,
            );
            matches!(res, Ok(None))
        },
    );
    (run, solver.stats)
}

/// Integrate positions `positions` of chain `chain` with the reference, the first from
/// `start`.
pub fn run_chain_rk45(
    plan: &Plan,
    chain: u64,
    positions: Range<u32>,
    start: State<f64>,
) -> Vec<PointRun> {
    let mut out: Vec<PointRun> = Vec::new();
    for pos in positions {
        let params = plan.point_params(plan.point_of(chain, pos));
        let start = match out.last() {
            Some(prev) => next_start(plan, prev),
            None => start,
        };
        out.push(if plan.numerics.lyapunov {
            run_point_rk45_tangent(plan, &params, start)
        } else {
            run_point_rk45(plan, &params, start).0
        });
    }
    out
}

impl Engine for Rk45Engine {
    fn info(&self) -> EngineInfo {
        EngineInfo::cpu("rk45", "f64")
    }

    fn preferred_lanes(&self) -> u64 {
        rayon::current_num_threads() as u64 * 16
    }

    fn run_tile(
        &mut self,
        plan: &Plan,
        tile: &Tile,
        starts: &[State<f64>],
    ) -> anyhow::Result<Vec<PointRun>> {
        Ok(par_chains(tile, starts, |c, positions, start| {
            run_chain_rk45(plan, c, positions, start)
        }))
    }
}
