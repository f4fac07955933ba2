//! `bifurcations.csv` of a `--floquet` grid scan: one row per located bifurcation
//! ([`crate::bifurcation`]), from the finished `summary.csv`.
//!
//! Columns: `axis` (the parameter), `direction` (with `--continuation both`), `from_point`
//! and `to_point` (neighbours along the axis), `at` (the located value), `type`
//! (`period-doubling`, `fold`, `neimark-sacker`, `grazing`, `other`), `located` (how:
//! `multiplier`, `radius`, `midpoint`, `refined`), `from_period` and `to_period` (p, 0
//! non-synchronous, -1 diverged), then the other axes' values at the pair. Written to
//! `.partial`, fsync'd and renamed.

use std::path::Path;

use anyhow::Context;
use nalgebra::Complex;

use super::csv::{num, Columns};
use crate::bifurcation::{Bifurcation, Cell, Grid, Kind};
use crate::model::{DIM, PARAM_NAMES};
use crate::outputs::{write_durable, BIFURCATIONS, SUMMARY};
use crate::plan::Plan;

/// The cells of a `summary.csv` (every row, in file order).
pub fn cells(t: &Columns) -> anyhow::Result<Vec<Cell>> {
    let period = t.numbers("period").context("summary.csv has no period")?;
    let status = t.get("status").context("summary.csv has no status")?;
    let parts: Vec<(Vec<f64>, Vec<f64>)> = (1..=DIM)
        .map(|k| {
            let col = |s: &str| t.numbers(&format!("multiplier_{k}_{s}"));
            Ok((
                col("re").context("summary.csv has no multipliers (a --floquet scan has)")?,
                col("im").context("summary.csv has no multipliers")?,
            ))
        })
        .collect::<anyhow::Result<_>>()?;
    let radius = t.numbers("journal_radius_max");
    Ok((0..period.len())
        .map(|r| {
            let m: [Complex<f64>; DIM] =
                std::array::from_fn(|k| Complex::new(parts[k].0[r], parts[k].1[r]));
            Cell {
                code: match status[r].as_str() {
                    "diverged" => -1,
                    _ => period[r] as i32,
                },
                multipliers: m[0].re.is_finite().then_some(m),
                radius_max: radius.as_ref().map(|x| x[r]).filter(|x| x.is_finite()),
            }
        })
        .collect())
}

/// The header of `bifurcations.csv`.
pub fn header(plan: &Plan) -> Vec<String> {
    let mut h: Vec<String> = vec!["axis".into()];
    if plan.directions() == 2 {
        h.push("direction".into());
    }
    for c in [
        "from_point",
        "to_point",
        "at",
        "type",
        "located",
        "from_period",
        "to_period",
    ] {
        h.push(c.into());
    }
    h.extend(plan.axes.iter().map(|a| a.name.clone()));
    h
}

fn row(plan: &Plan, b: &Bifurcation) -> Vec<String> {
    let mut r = vec![plan.axes[b.axis].name.clone()];
    if plan.directions() == 2 {
        r.push(if b.backward { "backward" } else { "forward" }.into());
    }
    r.extend([
        b.from.to_string(),
        b.to.to_string(),
        num(b.at),
        b.kind.name().into(),
        b.located.name().into(),
        b.from_period.to_string(),
        b.to_period.to_string(),
    ]);
    // The other axes' values; the located axis's own column holds `at` too.
    let p = plan.point_params(b.from);
    for (k, a) in plan.axes.iter().enumerate() {
        let i = PARAM_NAMES
            .iter()
            .position(|n| *n == a.name)
            .expect("an axis");
        r.push(num(if k == b.axis { b.at } else { p.get(i) }));
    }
    r
}

/// The bifurcations of the scan in `dir`, from its finished `summary.csv`.
pub fn find(plan: &Plan, dir: &Path) -> anyhow::Result<Vec<Bifurcation>> {
    let t = Columns::read(&dir.join(SUMMARY))?;
    let cells = cells(&t)?;
    let clearance = |p: u64| plan.point_params(p).clearance;
    Ok(Grid {
        plan,
        cells: &cells,
        clearance: &clearance,
    }
    .find())
}

/// Write `found` as `dir`'s `bifurcations.csv`.
pub fn write(plan: &Plan, dir: &Path, found: &[Bifurcation]) -> anyhow::Result<()> {
    let mut w = ::csv::Writer::from_writer(Vec::new());
    w.write_record(header(plan))?;
    for b in found {
        w.write_record(row(plan, b))?;
    }
    let bytes = w.into_inner().map_err(|e| anyhow::anyhow!("{e}"))?;
    write_durable(&dir.join(BIFURCATIONS), &bytes)
}

/// A row of `bifurcations.csv` as the figures draw it: the axis, the located value, the
/// type and the pair's lower point.
#[derive(Debug, Clone, PartialEq)]
pub struct Drawn {
    pub axis: String,
    pub backward: bool,
    pub at: f64,
    pub kind: Kind,
    pub from: u64,
}

/// `bifurcations.csv` of `dir`, if the scan wrote one.
pub fn read(dir: &Path) -> anyhow::Result<Option<Vec<Drawn>>> {
    let path = dir.join(BIFURCATIONS);
    if !path.is_file() {
        return Ok(None);
    }
    let t = Columns::read(&path)?;
    let col = |n: &str| {
        t.get(n)
            .with_context(|| format!("{}: no {n}", path.display()))
    };
    let (axis, at, kind, from) = (col("axis")?, col("at")?, col("type")?, col("from_point")?);
    let dir_col = t.get("direction");
    (0..axis.len())
        .map(|r| {
            Ok(Drawn {
                axis: axis[r].clone(),
                backward: dir_col.is_some_and(|d| d[r] == "backward"),
                at: at[r]
                    .parse()
                    .with_context(|| format!("{}: at {}", path.display(), at[r]))?,
                kind: Kind::parse(&kind[r])
                    .with_context(|| format!("{}: type {}", path.display(), kind[r]))?,
                from: from[r].parse()?,
            })
        })
        .collect::<anyhow::Result<Vec<_>>>()
        .map(Some)
}
