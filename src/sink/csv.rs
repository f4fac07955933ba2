//! `summary.csv`: one row per point, header first.
//!
//! Columns: `point` (index, first axis fastest), the parameters `omega, mu, k` and any other
//! swept ones, `period` (p, 0 non-synchronous, -1 diverged), `status`, with `--lyapunov` the
//! exponent `lyapunov` (1/tau) and the refined `class` (periodic, quasiperiodic, chaotic,
//! diverged), and the last recorded
//! section point `xd, yd, xj, yj` (empty when diverged). Numbers are written in Rust's
//! shortest round-trip form, so equal runs give byte-identical files.

use std::path::Path;

use anyhow::Context;

use crate::classify::{refined_class, Class};
use crate::engine::PointRun;
use crate::model::PARAM_NAMES;
use crate::plan::Plan;

/// Header of `summary.csv` for a plan.
pub fn summary_header(plan: &Plan) -> Vec<String> {
    let mut h = vec!["point".to_string()];
    h.extend(
        plan.summary_params()
            .iter()
            .map(|&i| PARAM_NAMES[i].to_string()),
    );
    h.extend(["period", "status"].iter().map(|s| s.to_string()));
    if plan.numerics.lyapunov {
        h.extend(["lyapunov", "class"].iter().map(|s| s.to_string()));
    }
    h.extend(["xd", "yd", "xj", "yj"].iter().map(|s| s.to_string()));
    h
}

/// One row of `summary.csv`.
pub fn summary_row(plan: &Plan, index: u64, class: Class, run: &PointRun) -> Vec<String> {
    let params = plan.point_params(index);
    let mut row = vec![index.to_string()];
    row.extend(
        plan.summary_params()
            .iter()
            .map(|&i| params.get(i).to_string()),
    );
    row.push(class.code().to_string());
    row.push(class.status().to_string());
    if plan.numerics.lyapunov {
        row.push(run.lyapunov.map(|l| l.to_string()).unwrap_or_default());
        row.push(refined_class(class, run.lyapunov, plan.numerics.chaos_threshold).to_string());
    }
    match (class, run.last_hit()) {
        (Class::Diverged, _) | (_, None) => row.extend(std::iter::repeat_n(String::new(), 4)),
        (_, Some(h)) => row.extend(h[..4].iter().map(|v| v.to_string())),
    }
    row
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
