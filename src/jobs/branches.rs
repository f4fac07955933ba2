//! Branches of a `--continuation both` scan: where the two directions end on the same
//! periodic class but on different cycles, and whether the backward cycle is an image of the
//! forward one under the model's symmetry ([`crate::family`]), so one family, not
//! hysteresis (issue 37).
//!
//! At each point whose rows share a class, each row's attractor is traced from its final
//! state (from `hits.mcap`'s `/points`; f64 RK4, the scan's steps, a hit a period): p hits of
//! a cycle, `--record` of a cloud. The two are the same branch when they match by the
//! attractor rules ([`crate::attractor`]: cycles within `CYCLE_TOL_FACTOR` x `--tol` at some
//! phase, clouds by box and occupancy). Else the forward one's images under the symmetry group's elements (the quarter turn and its
//! powers, where W = 0) are tried: a match names the element. Runs of neighbouring points
//! with the same verdict are windows, as the class windows are.

use std::path::Path;

use serde::Serialize;

use crate::attractor::Feature;
use crate::classify::Class;
use crate::family::{trace, Symmetry, CLOUD_SAMPLE};
use crate::jobs::hits::{row, row_final_states};
use crate::model::{Params, State};
use crate::plan::{Plan, StartMode};

/// Neighbouring points where the two directions end on different attractors of one class.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BranchWindow {
    pub from: f64,
    pub to: f64,
    pub points: u64,
    /// The other axes' values of its chain, empty for a 1-axis sweep.
    pub at: String,
    /// The classes both directions end on (`P4`, `non-synchronous`), distinct in axis order.
    pub classes: Vec<String>,
    /// Whether the backward attractor is an image of the forward one at every point of the
    /// window (one family); else the directions sit on different branches (hysteresis).
    pub family: bool,
    /// The symmetry elements that map one onto the other (`quarter turn`, `half turn`,
    /// `three quarter turns`, `x mirror`), distinct in axis order.
    pub images: Vec<String>,
}

/// The branch windows of the both-way single-start scan in `dir`; `None` for other plans or
/// without `hits.mcap`.
pub fn of(plan: &Plan, dir: &Path) -> anyhow::Result<Option<Vec<BranchWindow>>> {
    if plan.start != StartMode::Both || plan.multi_start() {
        return Ok(None);
    }
    let Some(finals) = row_final_states(plan, dir)? else {
        return Ok(None);
    };
    let codes = crate::sink::csv::read_summary_periods(&dir.join(crate::outputs::SUMMARY))?;
    let axis = &plan.axes[0];
    let mut out: Vec<BranchWindow> = Vec::new();
    let mut last: Option<u64> = None;
    for point in 0..plan.n_points() {
        let (f, b) = (row(plan, point, false), row(plan, point, true));
        let (Some(&(_, cf)), Some(&(_, cb))) = (codes.get(f), codes.get(b)) else {
            continue;
        };
        let class = Class::from_code(cf);
        if cf != cb || class == Class::Diverged {
            continue;
        }
        let params = plan.point_params(point);
        let Some(image) = verdict(plan, &params, class, (&finals[f], &finals[b])) else {
            continue;
        };
        let c = plan.coords(point);
        let at: Vec<String> = plan.axes[1..]
            .iter()
            .zip(&c[1..])
            .map(|(a, &k)| format!("{}={}", a.name, a.value(k)))
            .collect();
        let (at, x, class) = (at.join(" "), axis.value(c[0]), class.label());
        match out.last_mut() {
            Some(w)
                if last == Some(point.wrapping_sub(1))
                    && c[0] > 0
                    && w.at == at
                    && w.family == image.is_some() =>
            {
                w.to = x;
                w.points += 1;
                if !w.classes.contains(&class) {
                    w.classes.push(class);
                }
                if let Some(g) = image.filter(|g| !w.images.contains(g)) {
                    w.images.push(g);
                }
            }
            _ => out.push(BranchWindow {
                from: x,
                to: x,
                points: 1,
                at,
                classes: vec![class],
                family: image.is_some(),
                images: image.into_iter().collect(),
            }),
        }
        last = Some(point);
    }
    Ok(Some(out))
}

/// `None` when the two final states lie on one attractor of class `class`; else
/// `Some(image)`: the symmetry element that maps the forward one onto the backward one, or
/// `Some(None)`. A cycle is its p hits from the final state, a cloud the `--record` hits it
/// traces (the images of its last [`CLOUD_SAMPLE`] matched as a partial sample).
fn verdict(
    plan: &Plan,
    params: &Params,
    class: Class,
    (fwd, bwd): (&State<f64>, &State<f64>),
) -> Option<Option<String>> {
    let tol = plan.numerics.tol;
    let periods = match class {
        Class::Periodic(p) => p,
        _ => plan.numerics.record,
    };
    let cycle = |s: &State<f64>| trace(params, plan.numerics.max_step, *s, periods);
    let (cf, cb) = (cycle(fwd)?, cycle(bwd)?);
    let target = Feature::of(class, &cb);
    if Feature::of(class, &cf).same(&target, tol) {
        return None;
    }
    let sample = match class {
        Class::Periodic(_) => &cf[..],
        _ => &cf[cf.len().saturating_sub(CLOUD_SAMPLE)..],
    };
    // The group's elements: powers of each generator (the quarter turn up to three).
    for g in Symmetry::generators(params) {
        let mut hits = sample.to_vec();
        let powers = if g.shift == 0.0 { 1 } else { 3 };
        for k in 1..=powers {
            let next: Option<Vec<State<f64>>> = hits
                .iter()
                .map(|s| g.image(params, plan.numerics.max_step, s))
                .collect();
            let Some(next) = next else { break };
            hits = next;
            if Feature::of(class, &hits).same(&target, tol) {
                return Some(Some(element_name(&g, k)));
            }
        }
    }
    Some(None)
}

/// `g` applied `k` times, in words.
fn element_name(g: &Symmetry, k: u32) -> String {
    match (g.shift == 0.0, k) {
        (true, _) => g.name.to_string(),
        (false, 1) => "quarter turn".into(),
        (false, 2) => "half turn".into(),
        _ => "three quarter turns".into(),
    }
}
