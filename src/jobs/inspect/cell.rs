//! A cell of a finished scan, found by index (`--point N`) or by value (`--at
//! omega=2.3,k=1.2`, the nearest cell), with everything needed to rerun it alone: its
//! parameters, the scan's numerics and precision, the state its run started from, and the
//! class the scan gave it.
//!
//! A fresh start follows from the plan. A continuation run starts where the run before it
//! left off, so its start state is read from `hits.mcap`'s `/points` messages, which record
//! every run's start and final state ([`crate::jobs::hits::decode_point_states`]).

use std::path::Path;

use crate::jobs::hits::{decode_point_states, scan_file};
use crate::jobs::scandir::{ScanDir, Scope};
use crate::model::{Params, State};
use crate::outputs;
use crate::plan::{Numerics, Plan, Scale, StartMode};
use crate::sink::mcap::POINTS_TOPIC;
use crate::InputError;

/// Which cell.
#[derive(Debug, Clone, PartialEq)]
pub enum Select {
    /// Point index, as in `summary.csv`'s `point` column.
    Point(u64),
    /// The nearest grid cell to these axis values (every axis named once).
    At(Vec<(String, f64)>),
}

/// A scan's cell, ready to rerun.
#[derive(Debug, Clone)]
pub struct Cell {
    pub point: u64,
    /// The run rerun: the forward run of start 0.
    pub run: u64,
    pub params: Params,
    pub start: State<f64>,
    pub numerics: Numerics,
    /// The scan integrated in f32 (`gpu`, `cpu-f32`).
    pub f32: bool,
    /// The period code `summary.csv` gives the cell.
    pub code: i32,
    /// A line saying which cell: `cell 1234 of DIR (omega = 2.3, k = 1.2)`.
    pub origin: String,
}

/// Find `select` in scan directory `dir`: its forward run, or with `backward` its run of the
/// backward sweep of a `--continuation both` scan.
pub fn locate(dir: &Path, select: &Select, backward: bool) -> anyhow::Result<Cell> {
    let scan = ScanDir::open(dir, "inspect", Scope::Whole)?;
    let plan = scan.plan;
    let point = match select {
        Select::Point(p) if *p < plan.n_points() => *p,
        Select::Point(p) => {
            return Err(InputError::new(format!(
                "--point {p}: allowed 0..={} (the scan has {} points)",
                plan.n_points() - 1,
                plan.n_points()
            ))
            .into())
        }
        Select::At(values) => nearest(&plan, values)?,
    };
    if backward && plan.start != StartMode::Both {
        return Err(InputError::new(format!(
            "--direction backward: {} swept one way ({} starts); only a --continuation \
             both scan has a backward run",
            dir.display(),
            match plan.start {
                StartMode::Fresh => "fresh",
                _ => "continuation",
            }
        ))
        .into());
    }
    let run = match backward {
        true => backward_run(&plan, point),
        false => forward_run(&plan, point),
    };
    let start = match plan.start {
        StartMode::Fresh => plan.chain_initial(run / plan.chain_len()),
        _ => start_from_hits(dir, run)?,
    };
    let code = map_code(dir, point, backward)?;
    let f32 = scan.record.engine.precision == "f32";
    let coords: Vec<String> = plan
        .axes
        .iter()
        .zip(plan.coords(point))
        .map(|(a, i)| format!("{} = {}", a.name, crate::sink::figure::tick(a.value(i))))
        .collect();
    let mut origin = format!("cell {point} of {}", dir.display());
    if !coords.is_empty() {
        origin += &format!(" ({})", coords.join(", "));
    }
    if plan.multi_start() {
        origin += &format!(", start 0 of {}", plan.n_starts());
    }
    if plan.start == StartMode::Both {
        origin += if backward {
            ", backward sweep"
        } else {
            ", forward sweep"
        };
    }
    Ok(Cell {
        point,
        run,
        params: plan.point_params(point),
        start,
        numerics: plan.numerics,
        f32,
        code,
        origin,
    })
}

/// The run index of a point's forward run from its first start.
fn forward_run(plan: &Plan, point: u64) -> u64 {
    let s = plan.n_starts();
    match plan.start {
        StartMode::Fresh => plan.run_of(point * s, 0),
        _ => {
            let n0 = plan.axes[0].count as u64;
            plan.run_of((point / n0) * s, (point % n0) as u32)
        }
    }
}

/// The run index of a point's run on the backward sweep (positions `n0..2 n0` of its chain
/// run the first axis back down, [`Plan::run_point`]).
fn backward_run(plan: &Plan, point: u64) -> u64 {
    let (s, n0) = (plan.n_starts(), plan.axes[0].count as u64);
    let i0 = point % n0;
    plan.run_of((point / n0) * s, (2 * n0 - 1 - i0) as u32)
}

/// The grid point nearest to `values` (in each axis's own scale: log axes by ratio).
fn nearest(plan: &Plan, values: &[(String, f64)]) -> Result<u64, InputError> {
    if plan.points.is_some() || plan.axes.is_empty() {
        return Err(InputError::new(
            "--at: this scan is a point list or sample, not a grid; use --point N",
        ));
    }
    let names: Vec<&str> = plan.axes.iter().map(|a| a.name.as_str()).collect();
    for (k, (n, _)) in values.iter().enumerate() {
        if values[..k].iter().any(|(m, _)| m == n) {
            return Err(InputError::new(format!(
                "--at {n}: given twice; each axis takes one value"
            )));
        }
        if !names.contains(&n.as_str()) {
            return Err(InputError::new(format!(
                "--at {n}: not an axis of this scan (its axes: {})",
                names.join(", ")
            )));
        }
    }
    let (mut point, mut stride) = (0u64, 1u64);
    for a in &plan.axes {
        let Some((_, v)) = values.iter().find(|(n, _)| *n == a.name) else {
            return Err(InputError::new(format!(
                "--at: no value for axis {} (give every axis: {})",
                a.name,
                names.join(", ")
            )));
        };
        let (lo, hi) = (
            a.value(0).min(a.value(a.count - 1)),
            a.value(0).max(a.value(a.count - 1)),
        );
        if !(lo..=hi).contains(v) {
            return Err(InputError::new(format!(
                "--at {}={v}: outside the scan's grid ({} runs {lo} ..= {hi})",
                a.name, a.name
            )));
        }
        let at = |x: f64| match a.scale {
            Scale::Log => x.ln(),
            Scale::Linear => x,
        };
        let i = (0..a.count)
            .min_by(|&i, &j| {
                let d = |k: u32| (at(a.value(k)) - at(*v)).abs();
                d(i).total_cmp(&d(j))
            })
            .unwrap_or(0);
        point += i as u64 * stride;
        stride *= a.count as u64;
    }
    Ok(point)
}

/// A continuation run's start state, from `hits.mcap`'s `/points` messages.
fn start_from_hits(dir: &Path, run: u64) -> anyhow::Result<State<f64>> {
    let path = crate::jobs::plot::hits_path(dir);
    let bytes = std::fs::read(&path).map_err(|e| {
        InputError::new(format!(
            "{}: {e}; a continuation cell's start state is recorded there (scan without \
             --no-hits)",
            path.display()
        ))
    })?;
    let (mut found, mut old) = (None, false);
    let scan = scan_file(&bytes, |topic, _, data| {
        if topic != POINTS_TOPIC || found.is_some() {
            return Ok(());
        }
        match decode_point_states(data)? {
            Some(s) if (s.first..s.first + s.start.len() as u64).contains(&run) => {
                found = Some(s.start[(run - s.first) as usize]);
            }
            Some(_) => {}
            None => old = true,
        }
        Ok(())
    });
    if let Some(e) = scan.error {
        anyhow::bail!("{}: {e}", path.display());
    }
    match (found, old) {
        (Some(s), _) => Ok(s),
        (None, true) => Err(InputError::new(format!(
            "{}: written before start states were recorded; rescan to inspect a \
             continuation cell",
            path.display()
        ))
        .into()),
        (None, false) => anyhow::bail!("{}: no /points message holds run {run}", path.display()),
    }
}

/// The period code of a point's forward row in `summary.csv` (its first), or of its
/// backward row (its second, under `--continuation both`).
fn map_code(dir: &Path, point: u64, backward: bool) -> anyhow::Result<i32> {
    let rows = crate::sink::csv::read_summary_periods(&dir.join(outputs::SUMMARY))?;
    rows.iter()
        .filter(|(p, _)| *p == point)
        .nth(backward as usize)
        .map(|r| r.1)
        .ok_or_else(|| anyhow::anyhow!("summary.csv has no row of point {point}"))
}
