//! `bifurcations.csv` of a finished `--floquet` scan ([`crate::sink::bifurcations`]), each
//! located bifurcation bisected `--refine N` times first.
//!
//! A bisection runs the point halfway between the bracket's ends (the other parameters the
//! pair's) on the CPU in f64 ([`crate::engine::cpu::run_point`], the scan's numerics), and
//! keeps the half whose ends differ in class. Each run starts where the sweep would have
//! started it: from the plan's initial state for fresh starts, and under continuation from
//! the final state of the bracket's end on the sweep's side (read from `hits.mcap`'s
//! `/points`, then carried along as the bracket moves), so it follows the sweep's branch.
//! A class is a poor witness right at a bifurcation: the critical multiplier is near the
//! circle, so a run that jumps half a bracket converges too slowly to be classified (K 1.11
//! of the seed's sweep, started from K 1.10's state: not yet P2 after 1000 periods, while the
//! P2 orbit is stable to K 1.1137), and one that does not jump stays in its class a little
//! past the change (K 1.115: still P2, modulus 1.0008). So the value written is where a
//! least-squares line through the critical multiplier's modulus at every bisection run on the
//! sweep's side reaches 1 (two close runs alone are too noisy a slope), when that lies
//! between the pair; else the last bracket's midpoint.

use std::path::Path;

use rayon::prelude::*;

use crate::bifurcation::{critical_modulus, fitted_crossing, side_target, Bifurcation, Located};
use crate::classify::run_class;
use crate::engine::cpu::run_point;
use crate::engine::run::Stop;
use crate::floquet::Floquet;
use crate::jobs::hits::{row, row_final_states};
use crate::model::{Params, State, PARAM_NAMES};
use crate::plan::{Plan, StartMode};

/// Find, refine (with `--refine`) and write the bifurcations of the scan in `dir`; returns
/// how many there are.
pub fn write_bifurcations(plan: &Plan, dir: &Path) -> anyhow::Result<usize> {
    let mut found = crate::sink::bifurcations::find(plan, dir)?;
    if plan.numerics.refine > 0 && !found.is_empty() {
        let finals = row_final_states(plan, dir)?;
        if finals.is_none() && plan.start != StartMode::Fresh {
            crate::notice(
                "--refine: no hits.mcap (--no-hits), so each bisection starts from the plan's \
                 initial state rather than the state the sweep carried",
            );
        }
        found = found
            .into_par_iter()
            .map(|b| refine(plan, b, finals.as_deref()))
            .collect();
    }
    crate::sink::bifurcations::write(plan, dir, &found)?;
    Ok(found.len())
}

/// `b` bisected `plan.numerics.refine` times.
fn refine(plan: &Plan, b: Bifurcation, finals: Option<&[State<f64>]>) -> Bifurcation {
    let ax = &plan.axes[b.axis];
    let idx = PARAM_NAMES
        .iter()
        .position(|n| *n == ax.name)
        .expect("an axis");
    let base = plan.point_params(b.from);
    let at = |x: f64| -> Params {
        let mut p = base;
        p.set(idx, x);
        p
    };
    let i = plan.coords(b.from)[b.axis];
    // The sweep's side: where it came from (the higher end for a backward sweep).
    let forward = !b.backward;
    let (mut near, mut far) = match forward {
        true => (ax.value(i), ax.value(i + 1)),
        false => (ax.value(i + 1), ax.value(i)),
    };
    let (near_code, far_code) = match forward {
        true => (b.from_period, b.to_period),
        false => (b.to_period, b.from_period),
    };
    let near_point = if forward { b.from } else { b.to };
    let mut start = match (plan.start, finals) {
        (StartMode::Fresh, _) | (_, None) => plan.initial,
        (_, Some(f)) => f[row(plan, near_point, b.backward)],
    };
    let stop = Stop::default();
    let target = side_target(b.kind, near_code, far_code);
    // (value, critical modulus) of the runs on the sweep's side, nearest the change last.
    let mut seen: Vec<(f64, f64)> = Vec::new();
    // The near end itself first (rerun from its own final state), so that a bracket whose
    // every bisection fell on the far side still has two points to fit.
    for k in 0..=plan.numerics.refine {
        let mid = if k == 0 { near } else { 0.5 * (near + far) };
        let params = at(mid);
        let run = run_point::<f64>(plan, &params, start, &stop);
        let class = run_class(&run, &plan.numerics);
        if class.code() != near_code {
            // (The near end rerun in another class moves nothing.)
            if k > 0 {
                far = mid;
            }
            continue;
        }
        near = mid;
        if plan.start != StartMode::Fresh && run.diverged_at.is_none() {
            start = run.final_state;
        }
        let floquet = Floquet::of_run(&params, &plan.numerics, &run, class);
        if let (Some(t), Some(f)) = (target, floquet) {
            seen.push((mid, critical_modulus(&f.multipliers, t)));
        }
    }
    let (lo, hi) = (
        ax.value(i).min(ax.value(i + 1)),
        ax.value(i).max(ax.value(i + 1)),
    );
    let extrapolated = fitted_crossing(&seen).filter(|x| (lo..=hi).contains(x));
    Bifurcation {
        at: extrapolated.unwrap_or(0.5 * (near + far)),
        located: Located::Refined,
        ..b
    }
}
