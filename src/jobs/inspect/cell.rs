//! A cell of a finished scan, found by index (`--point N`) or by value (`--at
//! omega=2.3,k=1.2`, the nearest cell), with everything needed to rerun it alone: its
//! parameters, the scan's numerics and precision, the state its run started from, and the
//! class the scan gave it.
//!
//! A fresh start follows from the plan. A continuation run starts where the run before it
//! left off, so its start state is read from `hits.mcap`'s `/points` messages, which record
//! every run's start and final state ([`crate::jobs::hits::decode_point_states`]).

use std::path::Path;

use anyhow::Context;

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

/// Which of a cell's runs: a direction, and of a multi-start scan's starts one by index or
/// the one an attractor's row names (`attractors.csv`'s `rep_start`); start 0 when neither.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Which {
    pub backward: bool,
    pub start: Option<u32>,
    pub attractor: Option<i64>,
}

/// A scan's cell, ready to rerun.
#[derive(Debug, Clone)]
pub struct Cell {
    pub point: u64,
    /// The run rerun ([`Which`]).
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

/// Find `select` in scan directory `dir`: its forward run, or with `which.backward` its run of
/// the backward sweep of a `--continuation both` scan, from start 0 or the one `which` names.
pub fn locate(dir: &Path, select: &Select, which: Which) -> anyhow::Result<Cell> {
    let backward = which.backward;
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
    let start_index = start_of(dir, &plan, point, which)?;
    let run = match backward {
        true => backward_run(&plan, point, start_index),
        false => forward_run(&plan, point, start_index),
    };
    let start = match plan.start {
        StartMode::Fresh => plan.chain_initial(run / plan.chain_len()),
        _ => start_from_hits(dir, run)?,
    };
    let code = match plan.multi_start() {
        true => start_code(dir, point, (start_index, backward))?,
        false => map_code(dir, point, backward)?,
    };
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
        origin += &format!(", start {start_index} of {}", plan.n_starts());
        if let Some(a) = which.attractor {
            origin += &format!(" (attractor {a}'s first)");
        }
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

/// The start `which` names at `point` (0 by default), checked against the plan and, for an
/// attractor, read from `attractors.csv`.
fn start_of(dir: &Path, plan: &Plan, point: u64, which: Which) -> anyhow::Result<u32> {
    let n = plan.n_starts();
    let single = |flag: &str| {
        InputError::new(format!(
            "{flag}: {} has one start a point (not a multi-start scan)",
            dir.display()
        ))
    };
    match (which.start, which.attractor) {
        (Some(_), Some(_)) => Err(InputError::new("--start and --attractor: give one").into()),
        (Some(_), None) if n == 1 => Err(single("--start").into()),
        (None, Some(_)) if n == 1 => Err(single("--attractor").into()),
        (Some(s), None) if s as u64 >= n => Err(InputError::new(format!(
            "--start {s}: allowed 0..={} (the scan has {n} starts a point)",
            n - 1
        ))
        .into()),
        (Some(s), None) => Ok(s),
        (None, Some(a)) => attractor_start(dir, point, (a, which.backward)),
        (None, None) => Ok(0),
    }
}

/// `rep_start` of attractor `a` of `point` (in direction `backward`) in `attractors.csv`.
fn attractor_start(dir: &Path, point: u64, (a, backward): (i64, bool)) -> anyhow::Result<u32> {
    let t = crate::sink::csv::Columns::read(&dir.join(outputs::ATTRACTORS))?;
    let col = |n: &str| {
        t.get(n)
            .with_context(|| format!("attractors.csv: no '{n}' column"))
    };
    let (points, ids, reps) = (col("point")?, col("attractor")?, col("rep_start")?);
    let dirs = t.get("direction");
    let want = if backward { "backward" } else { "forward" };
    let mut ids_here = Vec::new();
    for k in 0..points.len() {
        let here = points[k] == point.to_string() && dirs.is_none_or(|d| d[k] == want);
        if here {
            ids_here.push(ids[k].clone());
            if ids[k] == a.to_string() {
                return Ok(reps[k].parse()?);
            }
        }
    }
    Err(InputError::new(format!(
        "--attractor {a}: point {point} has attractors {} (attractors.csv)",
        ids_here.join(", ")
    ))
    .into())
}

/// The run index of a point's forward run from start `start`.
fn forward_run(plan: &Plan, point: u64, start: u32) -> u64 {
    let s = plan.n_starts();
    match plan.start {
        StartMode::Fresh => plan.run_of(point * s + start as u64, 0),
        _ => {
            let n0 = plan.axes[0].count as u64;
            plan.run_of((point / n0) * s + start as u64, (point % n0) as u32)
        }
    }
}

/// The run index of a point's run on the backward sweep (positions `n0..2 n0` of its chain
/// run the first axis back down, [`Plan::run_point`]).
fn backward_run(plan: &Plan, point: u64, start: u32) -> u64 {
    let (s, n0) = (plan.n_starts(), plan.axes[0].count as u64);
    let i0 = point % n0;
    plan.run_of((point / n0) * s + start as u64, (2 * n0 - 1 - i0) as u32)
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
/// The period code `starts.csv` gives start `start` of `point` in direction `backward`.
fn start_code(dir: &Path, point: u64, (start, backward): (u32, bool)) -> anyhow::Result<i32> {
    let t = crate::sink::csv::Columns::read(&dir.join(outputs::STARTS))?;
    let col = |n: &str| {
        t.get(n)
            .with_context(|| format!("starts.csv: no '{n}' column"))
    };
    let (points, starts, periods) = (col("point")?, col("start")?, col("period")?);
    let dirs = t.get("direction");
    let want = if backward { "backward" } else { "forward" };
    (0..points.len())
        .find(|&k| {
            points[k] == point.to_string()
                && starts[k] == start.to_string()
                && dirs.is_none_or(|d| d[k] == want)
        })
        .map(|k| periods[k].parse())
        .transpose()?
        .with_context(|| format!("starts.csv has no row of point {point}, start {start}"))
}

fn map_code(dir: &Path, point: u64, backward: bool) -> anyhow::Result<i32> {
    let rows = crate::sink::csv::read_summary_periods(&dir.join(outputs::SUMMARY))?;
    rows.iter()
        .filter(|(p, _)| *p == point)
        .nth(backward as usize)
        .map(|r| r.1)
        .ok_or_else(|| anyhow::anyhow!("summary.csv has no row of point {point}"))
}
