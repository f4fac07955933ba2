//! `reclassify`: the periods of a `hits.mcap` classified again with another tolerance or
//! largest period, into a new directory, without integrating anything. The file is read
//! once, in order, every CRC checked, one batch of points in memory at a time.

use super::info::read_file;
use crate::attractor::Member;
use crate::classify::{run_class, ClassCounts};
use crate::engine::metrics::Metrics;
use crate::engine::EngineInfo;
use crate::engine::PointRun;
use crate::floquet::Floquet;
use crate::jobs::hits::{decode_hits, decode_point_states, decode_points, scan_file};
use crate::jobs::scandir::{prepare_out_dir, ScanRecord};
use crate::model::State;
use crate::outcome::TileOutcome;
use crate::outputs::{ATTRACTORS, RECLASSIFY_JSON, STARTS, SUMMARY, SUMMARY_INCOMPLETE};
use crate::plan::Plan;
use crate::sink::csv::{
    attractors_header, starts_header, summary_header, summary_row, tile_tables, Tables,
};
use crate::sink::mcap::{HITS_TOPIC, HIT_SCHEMA_F64, POINTS_TOPIC};
use anyhow::Context;
use std::collections::BTreeMap;
use std::path::Path;

/// A run rebuilt from its stored hits (fewer than `record`: it diverged) and its stored
/// metrics (which the hits cannot give back).
fn stored_run(
    plan: &Plan,
    idx: u64,
    hits: Vec<State<f64>>,
    metrics: &mut BTreeMap<u64, Metrics>,
) -> PointRun {
    let diverged = (hits.len() as u32) < plan.numerics.record;
    let chain = idx / plan.chain_len();
    PointRun {
        final_state: hits.last().copied().unwrap_or(plan.chain_initial(chain)),
        diverged_at: diverged.then_some(0),
        hits,
        lyapunov: None,
        settled_at: None,
        metrics: metrics.remove(&idx),
    }
}

/// Classify the hits of one batch and append its rows.
fn flush_batch(
    plan: &Plan,
    batch: &mut BTreeMap<u64, Vec<State<f64>>>,
    metrics: &mut BTreeMap<u64, Metrics>,
    csv: &mut ::csv::Writer<std::fs::File>,
    counts: &mut ClassCounts,
) -> anyhow::Result<()> {
    for (idx, hits) in std::mem::take(batch) {
        let run = stored_run(plan, idx, hits, metrics);
        let class = run_class(&run, &plan.numerics);
        counts.add(class);
        let rp = plan.run_point(idx);
        let floquet = match plan.numerics.floquet {
            true => Floquet::of_run(&plan.point_params(rp.point), &plan.numerics, &run, class),
            false => None,
        };
        let m = Member {
            start: 0,
            run: &run,
            class,
            floquet,
        };
        csv.write_record(summary_row(plan, &rp, &m))?;
    }
    Ok(())
}

/// The tables of a whole multi-start or both-way plan from all its runs' hits (run order),
/// each table's rows by point.
fn gathered_tables(
    plan: &Plan,
    all: BTreeMap<u64, Vec<State<f64>>>,
    mut metrics: BTreeMap<u64, Metrics>,
) -> anyhow::Result<(Tables, ClassCounts)> {
    let runs: Vec<PointRun> = all
        .into_iter()
        .map(|(idx, hits)| stored_run(plan, idx, hits, &mut metrics))
        .collect();
    let tile = plan.whole_chains(0..plan.n_chains());
    let outcome = TileOutcome::of(plan, &tile, &runs);
    let mut t = tile_tables(plan, &outcome)?;
    for table in [&mut t.summary, &mut t.attractors, &mut t.starts] {
        let mut lines: Vec<&[u8]> = table.split_inclusive(|&b| b == b'\n').collect();
        let point = |l: &[u8]| -> u64 {
            let f = l.split(|&b| b == b',').next().unwrap_or_default();
            std::str::from_utf8(f)
                .ok()
                .and_then(|x| x.parse().ok())
                .unwrap_or(0)
        };
        lines.sort_by_key(|l| point(l));
        *table = lines.concat();
    }
    Ok((t, outcome.counts(&plan.numerics)))
}

/// The plan stored in a hits file with the new `tol` and `max_period`, validated, and the
/// points the file should hold (its run's, else its plan's).
fn reclassified_plan(
    bytes: &[u8],
    path: &Path,
    tol: Option<f64>,
    max_period: Option<u32>,
) -> anyhow::Result<(Plan, u64)> {
    let probe = scan_file(bytes, |_, _, _| Ok(()));
    let mut plan = probe
        .plan
        .clone()
        .with_context(|| format!("{}: no rotorsweep.plan metadata", path.display()))?;
    if let Some(t) = tol {
        plan.numerics.tol = t;
    }
    if let Some(m) = max_period {
        plan.numerics.max_period = m;
    }
    plan.numerics.validate()?;
    let expected = probe.expected_points().unwrap_or_else(|| plan.n_points());
    Ok((plan, expected))
}

/// `rotorsweep reclassify FILE [--tol] [--max-period] --out DIR`: a new `summary.csv` from the
/// stored hits, without integrating again.
pub fn reclassify(
    path: &Path,
    tol: Option<f64>,
    max_period: Option<u32>,
    out: &Path,
    force: bool,
) -> anyhow::Result<ClassCounts> {
    let bytes = read_file(path)?;
    let (plan, expected) = reclassified_plan(&bytes, path, tol, max_period)?;
    // The whole input is checked before `--force` may clear anything.
    if let Some(e) = scan_file(&bytes, |_, _, _| Ok(())).error {
        return Err(crate::InputError::new(format!(
            "{}: {e}; nothing was written. Salvage the file with `rotorsweep info --recover` \
             and reclassify the recovered file",
            path.display()
        ))
        .into());
    }
    let _lock = prepare_out_dir(out, force, "reclassify", &[path])?;
    let partial = out.join(crate::outputs::partial(SUMMARY));
    let mut csv = ::csv::Writer::from_writer(crate::outputs::create_fresh(&partial)?);
    csv.write_record(summary_header(&plan))?;
    let mut reader = BatchReader {
        plan: &plan,
        // Multi-start and both-way plans group runs across batches: gather them all.
        gather: plan.multi_start() || plan.directions() > 1,
        metrics: BTreeMap::new(),
        batch: BTreeMap::new(),
        batch_first: None,
        all: BTreeMap::new(),
        complete_points: 0,
        csv,
        counts: ClassCounts::default(),
        err: None,
    };
    let fs = scan_file(&bytes, |topic, schema, data| {
        reader.message(topic, schema, data)
    });
    if let Some(e) = reader.err.take() {
        return Err(e);
    }
    reader.csv.flush()?;
    let complete_points = reader.complete_points;
    if let Some(e) = &fs.error {
        anyhow::bail!(
            "{}: {e}; {complete_points} points were complete (rows left in {}). Salvage the file \
             with `rotorsweep info --recover` and reclassify the recovered file",
            path.display(),
            partial.display()
        );
    }
    let complete = complete_points == expected;
    if reader.gather && !complete {
        return Err(crate::InputError::new(format!(
            "{}: {complete_points} of {expected} runs; a multi-start or both-way scan is \
             reclassified only from a complete file (its points group runs across the file)",
            path.display()
        ))
        .into());
    }
    let counts = reader.finish(&partial, out, complete)?;
    let record = serde_json::json!({
        "source": path.display().to_string(),
        "plan": plan,
        "points": complete_points,
        "complete": complete,
        "counts": counts,
    });
    crate::jobs::checkpoint::write_durable(
        &out.join(RECLASSIFY_JSON),
        (serde_json::to_string_pretty(&record)? + "\n").as_bytes(),
    )?;
    if complete {
        write_scan_json(path, &fs.run, &plan, &counts, out)?;
    }
    Ok(counts)
}

/// A hit file's batches as [`reclassify`] reads them: each batch's hits by point, classified
/// into `csv` (or, where the plan groups runs across batches, gathered) once the batch's
/// `/points` message says it is complete.
struct BatchReader<'p> {
    plan: &'p Plan,
    gather: bool,
    batch: BTreeMap<u64, Vec<State<f64>>>,
    /// The stored metrics of the runs not written yet, by run.
    metrics: BTreeMap<u64, Metrics>,
    batch_first: Option<u64>,
    all: BTreeMap<u64, Vec<State<f64>>>,
    complete_points: u64,
    csv: ::csv::Writer<std::fs::File>,
    counts: ClassCounts,
    /// The first error writing a batch's rows (reading goes on, to report how far it got).
    err: Option<anyhow::Error>,
}

impl BatchReader<'_> {
    fn message(&mut self, topic: &str, schema: &str, data: &[u8]) -> anyhow::Result<()> {
        if topic == HITS_TOPIC {
            let b = decode_hits(data, schema == HIT_SCHEMA_F64)?;
            if self.batch_first != Some(b.first_point) {
                self.batch.clear();
                self.batch_first = Some(b.first_point);
                for j in 0..b.count as u64 {
                    self.batch.insert(b.first_point + j, Vec::new());
                }
            }
            for (idx, s) in b.hits() {
                self.batch
                    .get_mut(&idx)
                    .context("hit outside its batch")?
                    .push(*s);
            }
        } else if topic == POINTS_TOPIC {
            // A batch's /points message comes after all its hits: the batch is complete.
            let (first, _, codes) = decode_points(data)?;
            if let Some(states) = decode_point_states(data)? {
                for (j, m) in states.metrics.into_iter().enumerate() {
                    if let Some(m) = m {
                        self.metrics.insert(first + j as u64, m);
                    }
                }
            }
            if self.batch_first == Some(first) {
                self.complete_points += codes.len() as u64;
                if self.gather {
                    self.all.append(&mut self.batch);
                } else if let Err(e) = flush_batch(
                    self.plan,
                    &mut self.batch,
                    &mut self.metrics,
                    &mut self.csv,
                    &mut self.counts,
                ) {
                    self.err.get_or_insert(e);
                }
            }
        }
        Ok(())
    }

    /// Write what was gathered (a grouping plan's summary rows, attractors and starts), make
    /// the summary durable under its final name (`SUMMARY_INCOMPLETE` for a file cut short)
    /// and return the class counts.
    fn finish(self, partial: &Path, out: &Path, complete: bool) -> anyhow::Result<ClassCounts> {
        let (plan, mut counts) = (self.plan, self.counts);
        let mut f = self.csv.into_inner().map_err(|e| e.into_error())?;
        if self.gather {
            let t;
            (t, counts) = gathered_tables(plan, self.all, self.metrics)?;
            std::io::Write::write_all(&mut f, &t.summary)?;
            if plan.multi_start() {
                for (name, header, rows) in [
                    (ATTRACTORS, attractors_header(plan), &t.attractors),
                    (STARTS, starts_header(plan), &t.starts),
                ] {
                    let mut w = ::csv::Writer::from_writer(Vec::new());
                    w.write_record(header)?;
                    let mut bytes = w.into_inner().map_err(|e| anyhow::anyhow!("{e}"))?;
                    bytes.extend_from_slice(rows);
                    crate::jobs::checkpoint::write_durable(&out.join(name), &bytes)?;
                }
            }
        }
        f.sync_all()?;
        drop(f);
        let name = if complete {
            SUMMARY
        } else {
            SUMMARY_INCOMPLETE
        };
        std::fs::rename(partial, out.join(name))?;
        if complete {
            if self.gather {
                crate::jobs::tracks::write_tracks(plan, out)?;
            }
            crate::sink::parquet::write_beside(&out.join(SUMMARY))?;
            if plan.numerics.floquet {
                crate::jobs::refine::write_bifurcations(plan, out)?;
            }
        }
        Ok(counts)
    }
}

/// `scan.json` of a reclassified directory, so `plot`, `view`, `inspect` and `export` read
/// it as a finished scan: the new plan, the engine that made the hits, and where the hits
/// are (`hits_file`: they stay in the source file).
fn write_scan_json(
    source: &Path,
    run: &BTreeMap<String, String>,
    plan: &Plan,
    counts: &ClassCounts,
    out: &Path,
) -> anyhow::Result<()> {
    let source = std::fs::canonicalize(source).unwrap_or_else(|_| source.to_path_buf());
    let field = |k: &str| run.get(k).cloned().unwrap_or_default();
    let engine = EngineInfo {
        name: field("engine"),
        precision: field("precision"),
        adapter: None,
        threads: None,
    };
    ScanRecord {
        reclassified_from: Some(source.display().to_string()),
        hits_file: Some(source.display().to_string()),
        ..ScanRecord::new(plan, engine, counts.clone())
    }
    .write(out)
}
