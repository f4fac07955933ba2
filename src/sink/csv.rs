//! `summary.csv` (one row per point, and per direction with `--continuation both`), and for
//! multi-start plans `attractors.csv` (one row per point and attractor) and `starts.csv`
//! (one row per point and start); header first.
//!
//! `summary.csv` columns: `point` (index, first axis fastest), `direction` (`forward` /
//! `backward`, only with `--continuation both`), the parameters `omega, mu, k` and any other
//! swept ones, `period` (p, 0 non-synchronous, -1 diverged), `status`, with `--lyapunov` the
//! exponent `lyapunov` (1/tau) and the refined `class` (periodic, quasiperiodic, chaotic,
//! diverged), with `--floquet` the leading Floquet multiplier `floquet_modulus`,
//! `floquet_re`, `floquet_im` and `stability_margin` (1 - the modulus; empty unless
//! periodic), for multi-start plans `attractors`, `families` (images of one another under the
//! model's symmetries count once, `crate::family`), `diverged_fraction` and
//! `dominant_fraction` (then period, status, exponent and section point are the dominant
//! attractor's), the last recorded section point `xd, yd, xj, yj` (empty when diverged),
//! and the orbit metrics of `crate::engine::metrics` with the `rub` label (empty when
//! diverged; of the dominant attractor's representative run for multi-start plans), and
//! with `--floquet` all 8 multipliers (`multiplier_1_re`, `multiplier_1_im`, ..., largest
//! modulus first). `attractors.csv` has each attractor's `family` after its id, and ends with
//! its representative run's metrics and multipliers too; `starts.csv` has each start's
//! leading multiplier.
//! Numbers are written in Rust's shortest round-trip form, so equal runs give byte-identical
//! files.

use std::path::Path;

use anyhow::Context;

use crate::attractor::{Identified, Member};
use crate::classify::{refined_class, Class};
use crate::engine::metrics::{Metrics, METRIC_NAMES};
use crate::floquet::Floquet;
use crate::model::{state_axis_index, state_index};
use crate::model::{DIM, PARAM_NAMES};
use crate::outcome::TileOutcome;
use crate::plan::{Plan, RunPoint, STATE_NAMES};

/// The identifying columns of a row: `point`, `direction` for `--continuation both`.
fn key_header(plan: &Plan) -> Vec<String> {
    let mut h = vec!["point".to_string()];
    if plan.directions() == 2 {
        h.push("direction".into());
    }
    h
}

fn key_row(plan: &Plan, rp: &RunPoint) -> Vec<String> {
    let mut row = vec![rp.point.to_string()];
    if plan.directions() == 2 {
        row.push(rp.direction().into());
    }
    row
}

fn param_header(plan: &Plan) -> impl Iterator<Item = String> + '_ {
    plan.summary_params()
        .into_iter()
        .map(|i| PARAM_NAMES[i].to_string())
}

fn param_row(plan: &Plan, point: u64) -> impl Iterator<Item = String> + '_ {
    let params = plan.point_params(point);
    plan.summary_params()
        .into_iter()
        .map(move |i| num(params.get(i)))
}

/// The cells that identify a `summary.csv` row of `point` (its backward run under
/// `--continuation both` if `backward`): point, direction, parameters, as the writer
/// prints them, so a reader can check a row is the one the plan puts there.
pub fn row_identity(plan: &Plan, point: u64, backward: bool) -> Vec<String> {
    let rp = RunPoint {
        point,
        start: 0,
        backward,
    };
    key_row(plan, &rp)
        .into_iter()
        .chain(param_row(plan, point))
        .collect()
}

/// A float as a CSV cell: the shortest text that reads back to the same f64, in exponent
/// form from 1e16 up (`1e308`, not a 309-digit integer that pandas and polars misread as an
/// integer column); below that as plain decimals, as before.
pub fn num(x: f64) -> String {
    if x.abs() >= 1e16 && x.is_finite() {
        format!("{x:e}")
    } else {
        x.to_string()
    }
}

fn strs(names: &'static [&'static str]) -> impl Iterator<Item = String> {
    names.iter().map(|s| s.to_string())
}

/// Header of `summary.csv` for a plan.
pub fn summary_header(plan: &Plan) -> Vec<String> {
    let mut h = key_header(plan);
    h.extend(param_header(plan));
    h.extend(outcome_header(plan));
    if plan.multi_start() {
        h.extend(strs(&[
            "attractors",
            "families",
            "diverged_fraction",
            "dominant_fraction",
        ]));
    }
    h.extend(strs(&["xd", "yd", "xj", "yj"]));
    h.extend(metric_header());
    h.extend(multiplier_header(plan));
    h
}

/// The outcome columns: `period`, `status`, with `--lyapunov` the exponent and refined
/// class, with `--floquet` the leading multiplier and the stability margin.
fn outcome_header(plan: &Plan) -> Vec<String> {
    let mut h: Vec<String> = strs(&["period", "status"]).collect();
    if plan.numerics.lyapunov {
        h.extend(strs(&["lyapunov", "class"]));
    }
    if plan.numerics.floquet {
        h.extend(strs(&FLOQUET_COLUMNS));
    }
    h
}

/// With `--floquet`: the leading multiplier (largest modulus) and 1 - its modulus.
pub const FLOQUET_COLUMNS: [&str; 4] = [
    "floquet_modulus",
    "floquet_re",
    "floquet_im",
    "stability_margin",
];

/// With `--floquet`, the columns that end a `summary.csv` or `attractors.csv` row: all 8
/// multipliers, largest modulus first, `multiplier_1_re, multiplier_1_im, ...`.
fn multiplier_header(plan: &Plan) -> Vec<String> {
    match plan.numerics.floquet {
        true => (1..=DIM)
            .flat_map(|k| [format!("multiplier_{k}_re"), format!("multiplier_{k}_im")])
            .collect(),
        false => Vec::new(),
    }
}

fn multiplier_cells(plan: &Plan, f: Option<&Floquet>) -> Vec<String> {
    match (plan.numerics.floquet, f) {
        (false, _) => Vec::new(),
        (true, None) => vec![String::new(); 2 * DIM],
        (true, Some(f)) => f
            .multipliers
            .iter()
            .flat_map(|m| [num(m.re), num(m.im)])
            .collect(),
    }
}

/// The orbit-metric columns that end a row ([`crate::engine::metrics`]), then `rub`.
pub fn metric_header() -> impl Iterator<Item = String> {
    METRIC_NAMES.iter().chain(&["rub"]).map(|s| s.to_string())
}

/// A row's metric cells: empty when the run diverged (NaN, an undefined whirl, empty too).
pub fn metric_cells(m: Option<&Metrics>) -> Vec<String> {
    match m {
        None => vec![String::new(); METRIC_NAMES.len() + 1],
        Some(m) => {
            let mut row: Vec<String> = m
                .values()
                .iter()
                .map(|&v| if v.is_nan() { String::new() } else { num(v) })
                .collect();
            row.push(m.rub_label());
            row
        }
    }
}

/// What a row says of its outcome: class, exponent, the leading multiplier
/// ([`outcome_header`]).
fn outcome_cells(
    plan: &Plan,
    class: Class,
    lyapunov: Option<f64>,
    floquet: Option<&Floquet>,
) -> Vec<String> {
    let mut row = vec![class.code().to_string(), class.status().to_string()];
    if plan.numerics.lyapunov {
        row.push(lyapunov.map(num).unwrap_or_default());
        row.push(refined_class(class, lyapunov, plan.numerics.chaos_threshold).to_string());
    }
    if plan.numerics.floquet {
        match floquet {
            None => row.extend(vec![String::new(); FLOQUET_COLUMNS.len()]),
            Some(f) => {
                let l = f.leading();
                row.extend([f.modulus(), l.re, l.im, f.stability_margin()].map(num));
            }
        }
    }
    row
}

fn section_cells(class: Class, section: Option<[f64; 4]>) -> Vec<String> {
    match (class, section) {
        (Class::Diverged, _) | (_, None) => vec![String::new(); 4],
        (_, Some(h)) => h.iter().map(|&v| num(v)).collect(),
    }
}

/// One row of `summary.csv` of a single-start plan.
pub fn summary_row(plan: &Plan, rp: &RunPoint, m: &Member) -> Vec<String> {
    let (class, run) = (m.class, m.run);
    let mut row = key_row(plan, rp);
    row.extend(param_row(plan, rp.point));
    row.extend(outcome_cells(plan, class, run.lyapunov, m.floquet.as_ref()));
    let last = run.last_hit().map(|h| [h[0], h[1], h[2], h[3]]);
    row.extend(section_cells(class, last));
    row.extend(metric_cells(run.metrics.as_ref()));
    row.extend(multiplier_cells(plan, m.floquet.as_ref()));
    row
}

/// One row of `summary.csv` of a multi-start plan: the dominant attractor's outcome.
pub fn summary_row_multi(plan: &Plan, rp: &RunPoint, id: &Identified) -> Vec<String> {
    let mut row = key_row(plan, rp);
    row.extend(param_row(plan, rp.point));
    let dom = id.dominant();
    let class = id.class();
    let floquet = dom.and_then(|a| a.floquet.as_ref());
    row.extend(outcome_cells(
        plan,
        class,
        dom.and_then(|a| a.lyapunov),
        floquet,
    ));
    row.push(id.count().to_string());
    row.push(id.families().to_string());
    row.push(id.diverged_fraction().to_string());
    row.push(dom.map_or(0.0, |a| a.fraction).to_string());
    row.extend(section_cells(class, dom.and_then(|a| a.section)));
    row.extend(metric_cells(dom.and_then(|a| a.metrics.as_ref())));
    row.extend(multiplier_cells(plan, floquet));
    row
}

/// Header of `attractors.csv`.
pub fn attractors_header(plan: &Plan) -> Vec<String> {
    let mut h = key_header(plan);
    h.extend(param_header(plan));
    h.extend(strs(&["attractor", "family"]));
    h.extend(outcome_header(plan));
    h.extend(strs(&["starts", "fraction", "fraction_stderr"]));
    h.extend(strs(&["xd", "yd", "xj", "yj", "rep_start"]));
    h.extend(STATE_NAMES.iter().map(|n| format!("final_{n}")));
    h.extend(metric_header());
    h.extend(multiplier_header(plan));
    h
}

/// The rows of `attractors.csv` of one point (and direction).
pub fn attractor_rows(plan: &Plan, rp: &RunPoint, id: &Identified) -> Vec<Vec<String>> {
    let mut rows = Vec::with_capacity(id.attractors.len());
    for (k, a) in id.attractors.iter().enumerate() {
        let mut row = key_row(plan, rp);
        row.extend(param_row(plan, rp.point));
        let aid = if a.class == Class::Diverged {
            -1
        } else {
            k as i64
        };
        row.push(aid.to_string());
        row.push(a.family.map_or(String::new(), |f| f.to_string()));
        row.extend(outcome_cells(plan, a.class, a.lyapunov, a.floquet.as_ref()));
        row.push(a.starts.to_string());
        row.push(a.fraction.to_string());
        row.push(a.fraction_stderr.to_string());
        row.extend(section_cells(a.class, a.section));
        row.push(a.rep_start.to_string());
        row.extend(a.final_state.iter().map(|&v| num(v)));
        row.extend(metric_cells(a.metrics.as_ref()));
        row.extend(multiplier_cells(plan, a.floquet.as_ref()));
        rows.push(row);
    }
    rows
}

/// The start-state components a plan varies (state axes, then `--start-range`s), as
/// `(index, column name)`: `xj0` for xj.
pub fn varied_components(plan: &Plan) -> Vec<(usize, String)> {
    let mut out: Vec<(usize, String)> = plan
        .state_axes
        .iter()
        .map(|a| {
            (
                state_axis_index(&a.name).expect("validated"),
                a.name.clone(),
            )
        })
        .collect();
    for r in plan.starts.iter().flat_map(|s| &s.ranges) {
        out.push((
            state_index(&r.name).expect("validated"),
            format!("{}0", r.name),
        ));
    }
    out
}

/// Header of `starts.csv`.
pub fn starts_header(plan: &Plan) -> Vec<String> {
    let mut h = key_header(plan);
    h.push("start".into());
    h.extend(param_header(plan));
    h.extend(varied_components(plan).into_iter().map(|(_, n)| n));
    h.extend(outcome_header(plan));
    h.push("attractor".into());
    h
}

/// One row of `starts.csv`: start `m.start` of a point, and the attractor it reached.
pub fn start_row(plan: &Plan, rp: &RunPoint, m: &Member, attractor: i32) -> Vec<String> {
    let mut row = key_row(plan, rp);
    row.push(m.start.to_string());
    row.extend(param_row(plan, rp.point));
    let s = plan.start_state(m.start);
    row.extend(varied_components(plan).into_iter().map(|(i, _)| num(s[i])));
    row.extend(outcome_cells(
        plan,
        m.class,
        m.run.lyapunov,
        m.floquet.as_ref(),
    ));
    row.push(attractor.to_string());
    row
}

/// The CSV bytes of a set of runs: `summary.csv` rows, and for multi-start plans
/// `attractors.csv` and `starts.csv` rows (no headers).
#[derive(Debug, Default)]
pub struct Tables {
    pub summary: Vec<u8>,
    pub attractors: Vec<u8>,
    pub starts: Vec<u8>,
}

fn writer() -> ::csv::Writer<Vec<u8>> {
    ::csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new())
}

fn bytes(w: ::csv::Writer<Vec<u8>>) -> anyhow::Result<Vec<u8>> {
    w.into_inner().map_err(|e| anyhow::anyhow!("{e}"))
}

/// The rows of a tile's outcome, serialised: `summary.csv` rows, and for multi-start plans
/// `attractors.csv` and `starts.csv` rows.
pub fn tile_tables(plan: &Plan, outcome: &TileOutcome) -> anyhow::Result<Tables> {
    let (mut sw, mut aw, mut tw) = (writer(), writer(), writer());
    for row in &outcome.rows {
        let rp = &row.rp;
        let Some(id) = &row.attractors else {
            let m = &row.members[0];
            sw.write_record(summary_row(plan, rp, m))?;
            continue;
        };
        sw.write_record(summary_row_multi(plan, rp, id))?;
        for r in attractor_rows(plan, rp, id) {
            aw.write_record(r)?;
        }
        for (m, a) in row.members.iter().zip(&id.of_member) {
            tw.write_record(start_row(plan, rp, m, *a))?;
        }
    }
    Ok(Tables {
        summary: bytes(sw)?,
        attractors: bytes(aw)?,
        starts: bytes(tw)?,
    })
}

/// Read back a `summary.csv`: `(point, period code)` per row.
pub fn read_summary_periods(path: &Path) -> anyhow::Result<Vec<(u64, i32)>> {
    let mut r =
        csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    let headers = r.headers()?.clone();
    let col = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("{}: no '{name}' column", path.display()))
    };
    let (ip, iper) = (col("point")?, col("period")?);
    let mut out = Vec::new();
    for rec in r.records() {
        let rec = rec?;
        out.push((rec[ip].parse()?, rec[iper].parse()?));
    }
    Ok(out)
}

/// One numeric column of a `summary.csv` by name, per row in file order (`None` for an empty
/// cell); `Ok(None)` when the file has no such column.
pub fn read_summary_column(path: &Path, name: &str) -> anyhow::Result<Option<Vec<Option<f64>>>> {
    let mut r =
        csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    let Some(col) = r.headers()?.iter().position(|h| h == name) else {
        return Ok(None);
    };
    let mut out = Vec::new();
    for rec in r.records() {
        let rec = rec?;
        out.push(rec[col].parse::<f64>().ok());
    }
    Ok(Some(out))
}

/// A CSV table (a `summary.csv`), column by column, as text: what `summary.parquet` and
/// `export` are made from.
pub struct Columns {
    pub names: Vec<String>,
    pub cols: Vec<Vec<String>>,
}

impl Columns {
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let mut r =
            csv::Reader::from_path(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let names: Vec<String> = r.headers()?.iter().map(String::from).collect();
        let mut cols = vec![Vec::new(); names.len()];
        for rec in r.records() {
            for (c, v) in cols.iter_mut().zip(rec?.iter()) {
                c.push(v.to_string());
            }
        }
        Ok(Columns { names, cols })
    }

    pub fn get(&self, name: &str) -> Option<&[String]> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.cols[i].as_slice())
    }

    pub fn numbers(&self, name: &str) -> Option<Vec<f64>> {
        self.get(name)
            .map(|c| c.iter().map(|v| v.parse().unwrap_or(f64::NAN)).collect())
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn large_floats_are_written_short_and_read_back_exactly() {
        for x in [
            1e308,
            -2.5e19,
            1e16,
            f64::MAX,
            123456789.125,
            0.1,
            -3e-7,
            0.0,
        ] {
            let t = super::num(x);
            assert!(t.len() <= 24, "{t}");
            assert_eq!(t.parse::<f64>().unwrap(), x, "{t}");
        }
        assert_eq!(super::num(1e308), "1e308");
        assert_eq!(super::num(0.25), "0.25");
    }
}
