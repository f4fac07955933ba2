//! Running a plan: tiles through an engine, classification, `summary.csv` and `scan.json`.
//!
//! The output directory is checked before any work starts (an existing non-empty directory
//! needs `--force`). Rows are appended to `summary.csv.partial` tile by tile and the file is
//! renamed to `summary.csv` only when the whole plan is done, together with `scan.json`; so a
//! directory holding `summary.csv` always holds a finished scan.

use std::collections::BTreeMap;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use serde::Serialize;

use crate::classify::Class;
use crate::engine::{Engine, EngineInfo};
use crate::model::PARAM_NAMES;
use crate::plan::Plan;
use crate::section::PointRun;
use crate::InputError;

/// Counts of points per class, keyed for display in a stable order.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ClassCounts {
    /// period -> count, for periodic points.
    pub periodic: BTreeMap<u32, u64>,
    pub nonsync: u64,
    pub diverged: u64,
}

impl ClassCounts {
    pub fn add(&mut self, c: Class) {
        match c {
            Class::Periodic(p) => *self.periodic.entry(p).or_default() += 1,
            Class::NonSync => self.nonsync += 1,
            Class::Diverged => self.diverged += 1,
        }
    }

    pub fn total(&self) -> u64 {
        self.periodic.values().sum::<u64>() + self.nonsync + self.diverged
    }
}

impl std::fmt::Display for ClassCounts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut parts: Vec<String> = self
            .periodic
            .iter()
            .map(|(p, n)| format!("P{p}: {n}"))
            .collect();
        parts.push(format!("non-synchronous: {}", self.nonsync));
        parts.push(format!("diverged: {}", self.diverged));
        write!(f, "{}", parts.join(", "))
    }
}

/// What a finished scan reports.
#[derive(Debug, Clone, Serialize)]
pub struct ScanReport {
    pub points: u64,
    /// RK4 steps times lanes the plan needed (for rk45: the fixed-step equivalent).
    pub lane_steps: u64,
    pub counts: ClassCounts,
    pub elapsed_s: f64,
    pub engine: EngineInfo,
    pub out: PathBuf,
}

/// The resolved plan and run facts, as written to `scan.json`.
#[derive(Serialize)]
struct ScanJson<'a> {
    rotorsweep_version: &'static str,
    plan: &'a Plan,
    engine: &'a EngineInfo,
    points: u64,
    elapsed_s: f64,
    lane_steps: u64,
    counts: &'a ClassCounts,
}

/// Make sure `out` can take a new scan: absent or empty, or `force`. Creates it.
pub fn prepare_out_dir(out: &Path, force: bool) -> anyhow::Result<()> {
    if out.exists() {
        if !out.is_dir() {
            return Err(InputError::new(format!(
                "--out {}: exists and is not a directory",
                out.display()
            ))
            .into());
        }
        let non_empty = fs::read_dir(out)
            .with_context(|| format!("reading --out {}", out.display()))?
            .next()
            .is_some();
        if non_empty && !force {
            return Err(InputError::new(format!(
                "--out {}: directory exists and is not empty (pass --force to overwrite)",
                out.display()
            ))
            .into());
        }
    }
    fs::create_dir_all(out).map_err(|e| {
        InputError::new(format!(
            "--out {}: cannot create directory: {e}",
            out.display()
        ))
    })?;
    // Fail now, not after hours of integration, if the directory is not writable.
    let probe = out.join(".rotorsweep-write-test");
    fs::write(&probe, b"")
        .map_err(|e| InputError::new(format!("--out {}: not writable: {e}", out.display())))?;
    fs::remove_file(&probe).ok();
    Ok(())
}

/// Header of `summary.csv` for a plan.
pub fn summary_header(plan: &Plan) -> Vec<String> {
    let mut h = vec!["point".to_string()];
    h.extend(
        plan.summary_params()
            .iter()
            .map(|&i| PARAM_NAMES[i].to_string()),
    );
    h.extend(
        ["period", "status", "xd", "yd", "xj", "yj"]
            .iter()
            .map(|s| s.to_string()),
    );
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
    match (class, run.last_hit()) {
        (Class::Diverged, _) | (_, None) => row.extend(std::iter::repeat_n(String::new(), 4)),
        (_, Some(h)) => row.extend(h[..4].iter().map(|v| v.to_string())),
    }
    row
}

/// Fixed-step RK4 lane-steps of one point's run: completed periods times N.
pub fn run_lane_steps(plan: &Plan, index: u64, run: &PointRun) -> u64 {
    let params = plan.point_params(index);
    let n = crate::integrate::rk4::steps_per_period(params.period(), plan.numerics.max_step);
    let periods = match run.diverged_at {
        Some(p) => p as u64,
        None => (plan.numerics.transient + plan.numerics.record) as u64,
    };
    periods * n as u64
}

/// Tile size in points for an engine, rounded to whole chains.
pub fn tile_points(plan: &Plan, engine: &dyn Engine) -> u64 {
    let chain = plan.chain_len();
    let want = engine.preferred_tile(plan).max(1);
    want.div_ceil(chain) * chain
}

/// Run a validated plan through an engine into `out` (which [`prepare_out_dir`] prepared).
/// `on_tile(done, total)` is called after every tile.
pub fn run_scan(
    plan: &Plan,
    engine: &mut dyn Engine,
    out: &Path,
    mut on_tile: impl FnMut(u64, u64),
) -> anyhow::Result<ScanReport> {
    let t0 = Instant::now();
    let n = plan.n_points();
    let partial = out.join("summary.csv.partial");
    let mut csv = csv::Writer::from_path(&partial)
        .with_context(|| format!("creating {}", partial.display()))?;
    csv.write_record(summary_header(plan))?;
    let mut counts = ClassCounts::default();
    let mut lane_steps = 0u64;
    let tile = tile_points(plan, engine);
    let mut start = 0;
    while start < n {
        let end = (start + tile).min(n);
        let runs = engine
            .run(plan, start..end)
            .with_context(|| format!("engine {} on points {start}..{end}", engine.info().name))?;
        anyhow::ensure!(
            runs.len() as u64 == end - start,
            "engine returned {} runs for {} points",
            runs.len(),
            end - start
        );
        for (k, run) in runs.iter().enumerate() {
            lane_steps += run_lane_steps(plan, start + k as u64, run);
            let class = run.classify(&plan.numerics);
            counts.add(class);
            csv.write_record(summary_row(plan, start + k as u64, class, run))?;
        }
        csv.flush()?;
        on_tile(end, n);
        start = end;
    }
    let mut file = csv.into_inner().map_err(|e| anyhow::anyhow!("{e}"))?;
    file.flush()?;
    file.sync_all()?;
    drop(file);

    let engine_info = engine.info();
    let elapsed_s = t0.elapsed().as_secs_f64();
    let json = ScanJson {
        rotorsweep_version: env!("CARGO_PKG_VERSION"),
        plan,
        engine: &engine_info,
        points: n,
        elapsed_s,
        lane_steps,
        counts: &counts,
    };
    fs::write(
        out.join("scan.json"),
        serde_json::to_string_pretty(&json)? + "\n",
    )?;
    fs::rename(&partial, out.join("summary.csv"))?;
    Ok(ScanReport {
        points: n,
        lane_steps,
        counts,
        elapsed_s,
        engine: engine_info,
        out: out.to_path_buf(),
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
