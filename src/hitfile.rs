//! Reading a finished (or damaged) `hits.mcap` back: the `info` report, salvage of its
//! complete chunks, and `reclassify`.
//!
//! Both read the file once, in order, with every CRC checked ([`crate::sink::mcap::scan_file`]),
//! holding one batch of points in memory at a time.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context;

use crate::classify::{run_class, Class, ClassCounts};
use crate::engine::PointRun;
use crate::model::State;
use crate::outputs::{ATTRACTORS, RECLASSIFY_JSON, STARTS, SUMMARY, SUMMARY_INCOMPLETE};
use crate::plan::Plan;
use crate::scandir::prepare_out_dir;
use crate::sink::csv::{
    attractors_header, starts_header, summary_header, summary_row, tile_tables, Tables,
};
use crate::sink::mcap::{
    decode_hits, decode_points, read_batches, recover, scan_file, FileScan, HITS_TOPIC,
    HIT_SCHEMA_F64, POINTS_TOPIC,
};

/// The 8 bytes every MCAP file starts with.
const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// Map a hits file into memory (the kernel pages it in and out as it is read, so a file
/// larger than memory is read in bounded memory); anything but a regular file that starts
/// as MCAP is an input error.
fn read_file(path: &Path) -> anyhow::Result<memmap2::Mmap> {
    let bad = |e: String| crate::InputError::new(format!("{}: {e}", path.display()));
    let file = std::fs::File::open(path).map_err(|e| bad(e.to_string()))?;
    if !file.metadata().map_err(|e| bad(e.to_string()))?.is_file() {
        return Err(bad("not a regular file".into()).into());
    }
    // SAFETY: the map is read-only and only read as bytes; a file truncated by another
    // process meanwhile is outside what rotorsweep guards (as for any reader).
    let bytes = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| bad(e.to_string()))?;
    if !bytes.starts_with(MCAP_MAGIC) {
        return Err(crate::InputError::new(format!(
            "{}: not an MCAP file (a scan's hits.mcap starts with the MCAP magic bytes)",
            path.display()
        ))
        .into());
    }
    Ok(bytes)
}

/// What `rotorsweep info` reports about a hits file; [`std::fmt::Display`] is the report.
#[derive(Debug, Clone)]
pub struct FileInfo {
    pub path: std::path::PathBuf,
    pub size: u64,
    pub scan: FileScan,
    /// Section hits in the complete chunks.
    pub hits: u64,
    /// Points with a class (`/points` messages).
    pub points: u64,
    pub counts: ClassCounts,
}

/// Read a hits file once, every CRC checked. Returns its report and its bytes (for
/// [`recover`]); a damaged file is a report with [`FileScan::error`] set, not an error.
pub fn file_info(path: &Path) -> anyhow::Result<(FileInfo, memmap2::Mmap)> {
    let bytes = read_file(path)?;
    let mut hits = 0u64;
    let mut points = 0u64;
    let mut counts = ClassCounts::default();
    let scan = read_batches(
        &bytes,
        |b| {
            hits += b.states.len() as u64;
            Ok(())
        },
        |_, codes| {
            points += codes.len() as u64;
            codes.iter().for_each(|&c| counts.add(Class::from_code(c)));
            Ok(())
        },
    );
    let info = FileInfo {
        path: path.to_path_buf(),
        size: bytes.len() as u64,
        scan,
        hits,
        points,
        counts,
    };
    Ok((info, bytes))
}

/// Salvage the complete chunks of `input`'s `bytes` into a new file `out`; returns the hit
/// messages kept. Refuses to write onto the input, and onto an existing file unless
/// `force`; the file appears only once complete (`.partial`, then renamed).
pub fn recover_into(input: &Path, bytes: &[u8], out: &Path, force: bool) -> anyhow::Result<u64> {
    let same = match (input.canonicalize(), out.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if same {
        return Err(crate::InputError::new(format!(
            "--recover {}: is the input file; write the salvage to a new file",
            out.display()
        ))
        .into());
    }
    if std::fs::symlink_metadata(out).is_ok() {
        if !force {
            return Err(crate::InputError::new(format!(
                "--recover {}: exists (pass --force to replace it)",
                out.display()
            ))
            .into());
        }
        // --force replaces an MCAP file only, never another kind of output.
        if !crate::outputs::starts_with_magic(out, MCAP_MAGIC) {
            return Err(crate::InputError::new(format!(
                "--recover {}: exists and is not an MCAP file; --force replaces only a hits \
                 file",
                out.display()
            ))
            .into());
        }
    }
    let name = out
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("recovered.mcap");
    let partial = out.with_file_name(crate::outputs::partial(name));
    let kept = recover(bytes, &partial)?.1;
    std::fs::rename(&partial, out)?;
    Ok(kept)
}

impl FileInfo {
    /// Points the file should hold: its run's (a scan's or shard's), else its plan's.
    pub fn expected_points(&self) -> Option<u64> {
        self.scan.expected_points()
    }

    /// Undamaged and holding every point it should.
    pub fn complete(&self) -> bool {
        self.scan.error.is_none() && self.expected_points() == Some(self.points)
    }
}

impl std::fmt::Display for FileInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let fs = &self.scan;
        writeln!(
            f,
            "file:        {} ({} bytes)",
            self.path.display(),
            self.size
        )?;
        match &fs.plan {
            Some(p) => {
                let axes: Vec<String> = p
                    .axes
                    .iter()
                    .chain(&p.state_axes)
                    .map(|a| a.to_string())
                    .collect();
                let runs = match p.n_runs() == p.n_points() {
                    true => String::new(),
                    false => format!(" ({} runs, {} starts a point)", p.n_runs(), p.n_starts()),
                };
                writeln!(
                    f,
                    "plan:        {} points{runs}, axes {}, {:?} start, transient {}, record {}",
                    p.n_points(),
                    axes.join(" "),
                    p.start,
                    p.numerics.transient,
                    p.numerics.record
                )?;
            }
            None => writeln!(f, "plan:        (missing)")?,
        }
        for (k, v) in &fs.run {
            writeln!(f, "run.{k:<8} {v}")?;
        }
        for (topic, (schema, enc, n)) in &fs.channels {
            writeln!(f, "channel:     {topic}  {schema} ({enc}), {n} messages")?;
        }
        writeln!(
            f,
            "hits:        {} in {} messages, {} bytes of state each",
            self.hits,
            fs.hit_messages,
            if fs.f64_states { 64 } else { 32 }
        )?;
        writeln!(f, "classified:  {} points ({})", self.points, self.counts)?;
        if fs.compressed_bytes > 0 {
            writeln!(
                f,
                "chunks:      {} ({}), {} -> {} bytes, ratio {:.2}",
                fs.chunks,
                fs.compression,
                fs.uncompressed_bytes,
                fs.compressed_bytes,
                fs.uncompressed_bytes as f64 / fs.compressed_bytes as f64
            )?;
        }
        let expected = self.expected_points();
        let of = expected.map_or("?".to_string(), |n| n.to_string());
        match &fs.error {
            None if expected == Some(self.points) => writeln!(
                f,
                "integrity:   complete: all {} points; chunk, data and summary CRCs valid",
                self.points
            ),
            None => writeln!(
                f,
                "integrity:   INCOMPLETE: {} of {of} points; the CRCs of what is there are valid",
                self.points
            ),
            Some(e) => writeln!(
                f,
                "integrity:   DAMAGED: {} of {of} points readable; {e}",
                self.points
            ),
        }
    }
}

/// A run rebuilt from its stored hits (fewer than `record`: it diverged).
fn stored_run(plan: &Plan, idx: u64, hits: Vec<State<f64>>) -> PointRun {
    let diverged = (hits.len() as u32) < plan.numerics.record;
    let chain = idx / plan.chain_len();
    PointRun {
        final_state: hits.last().copied().unwrap_or(plan.chain_initial(chain)),
        diverged_at: diverged.then_some(0),
        hits,
        lyapunov: None,
        settled_at: None,
    }
}

/// Classify the hits of one batch and append its rows.
fn flush_batch(
    plan: &Plan,
    batch: &mut BTreeMap<u64, Vec<State<f64>>>,
    csv: &mut ::csv::Writer<std::fs::File>,
    counts: &mut ClassCounts,
) -> anyhow::Result<()> {
    for (idx, hits) in std::mem::take(batch) {
        let run = stored_run(plan, idx, hits);
        let class = run_class(&run, &plan.numerics);
        counts.add(class);
        csv.write_record(summary_row(plan, &plan.run_point(idx), class, &run))?;
    }
    Ok(())
}

/// The tables of a whole multi-start or both-way plan from all its runs' hits (run order),
/// each table's rows by point.
fn gathered_tables(plan: &Plan, all: BTreeMap<u64, Vec<State<f64>>>) -> anyhow::Result<Tables> {
    let runs: Vec<PointRun> = all
        .into_iter()
        .map(|(idx, hits)| stored_run(plan, idx, hits))
        .collect();
    let classes: Vec<Class> = runs.iter().map(|r| run_class(r, &plan.numerics)).collect();
    let tile = plan.whole_chains(0..plan.n_chains());
    let mut t = tile_tables(plan, &tile, &runs, &classes)?;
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
    Ok(t)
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
    crate::checkpoint::write_durable(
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
            if self.batch_first == Some(first) {
                self.complete_points += codes.len() as u64;
                if self.gather {
                    self.all.append(&mut self.batch);
                } else if let Err(e) =
                    flush_batch(self.plan, &mut self.batch, &mut self.csv, &mut self.counts)
                {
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
        let plan = self.plan;
        let mut f = self.csv.into_inner().map_err(|e| e.into_error())?;
        if self.gather {
            let t = gathered_tables(plan, self.all)?;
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
                    crate::checkpoint::write_durable(&out.join(name), &bytes)?;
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
            crate::sink::parquet::write_beside(&out.join(SUMMARY))?;
        }
        if self.gather {
            return crate::scan::count_classes(&out.join(SUMMARY));
        }
        Ok(self.counts)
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
    let json = serde_json::json!({
        "rotorsweep_version": crate::meta::VERSION,
        "git_revision": crate::meta::git_revision(),
        "plan": plan,
        "engine": {
            "name": run.get("engine").cloned().unwrap_or_default(),
            "precision": run.get("precision").cloned().unwrap_or_default(),
        },
        "reclassified_from": source.display().to_string(),
        "hits_file": source.display().to_string(),
        "points": plan.n_points(),
        "counts": counts,
    });
    crate::checkpoint::write_durable(
        &out.join(crate::outputs::SCAN_JSON),
        (serde_json::to_string_pretty(&json)? + "\n").as_bytes(),
    )
}
