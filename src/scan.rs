//! Running a plan: tiles through an engine, classification, `summary.csv` and `scan.json`.
//!
//! The output directory is checked before any work starts (an existing non-empty directory
//! needs `--force`). Rows are appended to `summary.csv.partial` tile by tile and the file is
//! renamed to `summary.csv` only when the whole plan is done, together with `scan.json`; so a
//! directory holding `summary.csv` always holds a finished scan. Every tile's hits also go to
//! `hits.mcap` ([`crate::sink::mcap`]), renamed from `hits.mcap.partial` the same way.

use std::collections::BTreeMap;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use serde::Serialize;

use crate::classify::Class;
use crate::engine::{Engine, EngineInfo};
use crate::plan::Plan;
use crate::section::PointRun;
use crate::sink::csv::{summary_header, summary_row};
use crate::sink::mcap::{Compression, McapSink, McapStats};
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
    /// Seconds spent classifying and writing outputs (not integrating).
    pub sink_s: f64,
    pub mcap: Option<McapStats>,
    pub engine: EngineInfo,
    pub out: PathBuf,
}

/// The resolved plan and run facts, as written to `scan.json`.
#[derive(Serialize)]
struct ScanJson<'a> {
    rotorsweep_version: &'static str,
    git_revision: &'static str,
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

/// What besides `summary.csv` a scan writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ScanOptions {
    /// Stream every hit to `hits.mcap`; `None` writes no MCAP file.
    pub mcap: Option<Compression>,
}

impl Default for ScanOptions {
    fn default() -> Self {
        ScanOptions {
            mcap: Some(Compression::Zstd),
        }
    }
}

/// Run a validated plan through an engine into `out` (which [`prepare_out_dir`] prepared).
/// `on_tile(done, total)` is called after every tile.
pub fn run_scan(
    plan: &Plan,
    engine: &mut dyn Engine,
    out: &Path,
    opts: ScanOptions,
    mut on_tile: impl FnMut(u64, u64),
) -> anyhow::Result<ScanReport> {
    let t0 = Instant::now();
    let n = plan.n_points();
    let engine_info = engine.info();
    let partial = out.join("summary.csv.partial");
    let mut csv = ::csv::Writer::from_path(&partial)
        .with_context(|| format!("creating {}", partial.display()))?;
    csv.write_record(summary_header(plan))?;
    let mut mcap = match opts.mcap {
        Some(c) => Some(McapSink::create(out, plan, &engine_info, c)?),
        None => None,
    };
    let mut counts = ClassCounts::default();
    let mut lane_steps = 0u64;
    let mut sink_s = 0.0;
    let tile = tile_points(plan, engine);
    let mut start = 0;
    while start < n {
        let end = (start + tile).min(n);
        let runs = engine
            .run(plan, start..end)
            .with_context(|| format!("engine {} on points {start}..{end}", engine_info.name))?;
        anyhow::ensure!(
            runs.len() as u64 == end - start,
            "engine returned {} runs for {} points",
            runs.len(),
            end - start
        );
        let ts = Instant::now();
        let classes: Vec<Class> = runs.iter().map(|r| r.classify(&plan.numerics)).collect();
        for (k, (run, &class)) in runs.iter().zip(&classes).enumerate() {
            lane_steps += run_lane_steps(plan, start + k as u64, run);
            counts.add(class);
            csv.write_record(summary_row(plan, start + k as u64, class, run))?;
        }
        csv.flush()?;
        if let Some(m) = mcap.as_mut() {
            m.write_batch(start, &runs, &classes)?;
        }
        sink_s += ts.elapsed().as_secs_f64();
        on_tile(end, n);
        start = end;
    }
    let mut file = csv.into_inner().map_err(|e| anyhow::anyhow!("{e}"))?;
    file.flush()?;
    file.sync_all()?;
    drop(file);
    let ts = Instant::now();
    let mcap_stats = match mcap {
        Some(m) => Some(m.finish()?),
        None => None,
    };
    sink_s += ts.elapsed().as_secs_f64();

    let elapsed_s = t0.elapsed().as_secs_f64();
    let json = ScanJson {
        rotorsweep_version: env!("CARGO_PKG_VERSION"),
        git_revision: crate::sink::mcap::git_revision(),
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
        sink_s,
        mcap: mcap_stats,
        engine: engine_info,
        out: out.to_path_buf(),
    })
}
