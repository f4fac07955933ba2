//! One owner of a scan directory's life: [`prepare_out_dir`] makes an output directory ready
//! for a command (absent, empty, or one of ours cleared by `--force`, apart from the inputs,
//! locked), and [`ScanDir::open`] verifies what a finished scan holds before any command
//! draws, reduces, exports, views, inspects or merges it, so a damaged, edited, unfinished
//! or partial directory is refused by name, never read as if whole ("never report success
//! on damaged data").
//!
//! Opening checks, in order, each failure an input error naming the file, the line where
//! there is one, and what is wrong:
//! - the manifest (fingerprint, layout, version: [`Manifest::read`]) is there and
//!   finished, or the directory is a complete `reclassify` output;
//! - `scan.json` is a record of ours ([`ScanRecord`]) whose plan is the manifest's;
//! - a shard is refused with a pointer to `merge`, unless [`Scope::Shard`] (merge) or
//!   [`Scope::Partial`] (`--partial`: a view of its points alone) asks for one;
//! - the recorded lengths and CRC-32s of the tables and records match
//!   ([`Manifest::files`]);
//! - `summary.csv` has the plan's header and exactly the plan's rows in point order, each
//!   row's point, direction and parameter cells the plan's, and a valid period and status.

use std::path::{Path, PathBuf};

use std::fs;

use anyhow::Context as _;

use serde::{Deserialize, Serialize};

use crate::classify::ClassCounts;
use crate::engine::EngineInfo;
use crate::jobs::checkpoint::{write_durable, Manifest, Shard, RECORDED};
use crate::lock::{DirLock, LOCK};
use crate::outputs::{self, RECLASSIFY_JSON, SCAN_JSON, SUMMARY};
use crate::plan::{Coverage, Plan};
use crate::sink::csv::{row_identity, summary_header};
use crate::InputError;

/// What a command reads a directory as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    /// A whole scan: a shard is refused (merge it first).
    Whole,
    /// One finished shard (what `merge` reads): its own rows only.
    Shard,
    /// A whole scan or one finished shard (`--partial`): the view says which points it
    /// holds ([`ScanDir::coverage`]).
    Partial,
}

/// A verified scan directory.
#[derive(Debug, Clone)]
pub struct ScanDir {
    pub path: PathBuf,
    pub plan: Plan,
    /// `None` for a `reclassify` output, which has no manifest.
    pub manifest: Option<Manifest>,
    /// `scan.json`.
    pub record: ScanRecord,
    /// The plan's points its rows hold: all, or a shard's.
    pub coverage: Coverage,
}

impl ScanDir {
    /// Open and verify `dir` for `command` (`plot`, `view`, ...).
    pub fn open(dir: &Path, command: &str, scope: Scope) -> Result<ScanDir, InputError> {
        let bad = |what: String| InputError::new(format!("{command} {}: {what}", dir.display()));
        if !dir.is_dir() {
            return Err(bad("not a directory".into()));
        }
        let manifest = Manifest::read(dir)?;
        match &manifest {
            None => check_reclassified(dir, command)?,
            Some(m) if !m.finished => {
                return Err(InputError::new(format!(
                    "{command} {}: the scan is unfinished ({} of {} tiles); finish it with \
                     `rotorsweep scan --resume {}`",
                    dir.display(),
                    m.complete,
                    m.tiles,
                    dir.display()
                )))
            }
            Some(_) => {}
        }
        let record = ScanRecord::read(dir)?;
        let plan = record.plan.clone();
        if let Some(m) = &manifest {
            check_manifest(dir, m, &plan, command, scope)?;
        }
        let rows = match (&manifest, scope) {
            (Some(m), Scope::Shard | Scope::Partial) => shard_points(m),
            _ => 0..plan.n_points(),
        };
        check_summary(&dir.join(SUMMARY), &plan, rows.clone())?;
        Ok(ScanDir {
            path: dir.to_path_buf(),
            coverage: Coverage {
                points: rows,
                total: plan.n_points(),
            },
            plan,
            manifest,
            record,
        })
    }
}

/// Make `out` ready for a new run of `command` and take its lock: absent or empty, or
/// `force` on a directory rotorsweep wrote ([`outputs::is_our_dir`]; then what an earlier
/// run wrote is removed, nothing else). `out` may not be, contain or lie inside one of
/// `inputs`. Checked before anything is created; the lock is taken before anything is
/// deleted.
pub fn prepare_out_dir(
    out: &Path,
    force: bool,
    command: &str,
    inputs: &[&Path],
) -> anyhow::Result<DirLock> {
    outputs::check_apart(out, inputs)?;
    let non_empty = match fs::symlink_metadata(out) {
        Ok(m) if m.file_type().is_symlink() && !out.is_dir() => {
            return Err(InputError::new(format!(
                "--out {}: is a link to no directory",
                out.display()
            ))
            .into())
        }
        Ok(_) if !out.is_dir() => {
            return Err(InputError::new(format!(
                "--out {}: exists and is not a directory",
                out.display()
            ))
            .into())
        }
        Ok(_) => has_files(out)?,
        Err(_) => false,
    };
    if non_empty && !force {
        return Err(InputError::new(format!(
            "--out {}: directory exists and is not empty (pass --force to overwrite, or \
             --resume {} to continue an interrupted scan)",
            out.display(),
            out.display()
        ))
        .into());
    }
    if non_empty && !outputs::is_our_dir(out) {
        return Err(InputError::new(format!(
            "--out {}: holds files rotorsweep did not write (no {} or scan record); --force \
             replaces only rotorsweep's own outputs, so choose an empty or new directory",
            out.display(),
            LOCK
        ))
        .into());
    }
    fs::create_dir_all(out).map_err(|e| {
        InputError::new(format!(
            "--out {}: cannot create directory: {e}",
            out.display()
        ))
    })?;
    let lock = DirLock::acquire(out, command)?;
    // Again under the lock: another run may have filled the directory since the check.
    if !force && has_files(out)? {
        return Err(InputError::new(format!(
            "--out {}: another run wrote into the directory meanwhile (pass --force to \
             overwrite)",
            out.display()
        ))
        .into());
    }
    if force {
        outputs::clear_ours(out)?;
    }
    // Fail now, not after hours of integration, if the directory is not writable.
    let probe = out.join(".rotorsweep-write-test");
    outputs::create_fresh(&probe)
        .map_err(|e| InputError::new(format!("--out {}: not writable: {e}", out.display())))?;
    fs::remove_file(&probe).ok();
    Ok(lock)
}

/// Does `dir` hold anything besides its lock file?
fn has_files(dir: &Path) -> anyhow::Result<bool> {
    for e in fs::read_dir(dir).with_context(|| format!("reading --out {}", dir.display()))? {
        if e?.file_name() != LOCK {
            return Ok(true);
        }
    }
    Ok(false)
}

/// `scan.json`: what a finished directory holds and what made it, written by `scan`,
/// `merge` and `reclassify` and read only through [`ScanRecord::read`] (bounded, checked).
/// Optional fields are absent, not null, where a writer has nothing to say.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScanRecord {
    pub rotorsweep_version: String,
    pub git_revision: String,
    pub plan: Plan,
    pub engine: EngineInfo,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
    /// `merge`: the shard directories it read.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub merged_from: Option<Vec<String>>,
    /// `reclassify`: the hits file it read, where the hits stay (`hits_file`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reclassified_from: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hits_file: Option<String>,
    pub points: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elapsed_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lane_steps: Option<u64>,
    pub counts: ClassCounts,
}

impl ScanRecord {
    /// A record of this build with nothing optional said.
    pub fn new(plan: &Plan, engine: EngineInfo, counts: ClassCounts) -> ScanRecord {
        ScanRecord {
            rotorsweep_version: crate::meta::VERSION.into(),
            git_revision: crate::meta::git_revision().into(),
            plan: plan.clone(),
            engine,
            shard: None,
            merged_from: None,
            reclassified_from: None,
            hits_file: None,
            points: plan.n_points(),
            elapsed_s: None,
            lane_steps: None,
            counts,
        }
    }

    /// `dir`'s record, bounded and parsed; it must be one of ours with a valid plan.
    pub fn read(dir: &Path) -> Result<ScanRecord, InputError> {
        let p = dir.join(SCAN_JSON);
        let text = outputs::read_bounded_text(&p, outputs::RECORD_LIMIT, "scan record")?;
        let bad = |what: String| InputError::new(format!("{}: {what}", p.display()));
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| bad(format!("not valid JSON ({e})")))?;
        if !v["rotorsweep_version"].is_string() {
            return Err(bad(
                "not a scan record of rotorsweep's (no rotorsweep_version)".into(),
            ));
        }
        let plan: Plan = serde_json::from_value(v["plan"].clone())
            .map_err(|e| bad(format!("no valid plan ({e})")))?;
        plan.validate().map_err(|e| bad(format!("its plan: {e}")))?;
        serde_json::from_value(v).map_err(|e| bad(format!("not a valid scan record ({e})")))
    }

    /// Write it into `dir`, durably.
    pub fn write(&self, dir: &Path) -> anyhow::Result<()> {
        let text = serde_json::to_string_pretty(self)? + "\n";
        write_durable(&dir.join(SCAN_JSON), text.as_bytes())
    }
}

fn check_manifest(
    dir: &Path,
    m: &Manifest,
    plan: &Plan,
    command: &str,
    scope: Scope,
) -> Result<(), InputError> {
    let mp = dir.join(outputs::MANIFEST);
    if m.plan != *plan {
        return Err(InputError::new(format!(
            "{}: its plan differs from {}'s (one of them was edited)",
            dir.join(SCAN_JSON).display(),
            mp.display()
        )));
    }
    if m.shard.count > 1 && scope == Scope::Whole {
        return Err(InputError::new(format!(
            "{command} {}: shard {} of {} holds {} of the plan's {} points; merge the shards \
             first (`rotorsweep merge SHARD... --out DIR`), or see this one alone with \
             `plot`, `view` or `reduce` and --partial",
            dir.display(),
            m.shard.index + 1,
            m.shard.count,
            m.n_points(),
            plan.n_points()
        )));
    }
    for (name, by_crc) in RECORDED {
        let Some(rec) = m.files.get(name) else {
            continue;
        };
        let p = dir.join(name);
        let found = match by_crc {
            true => std::fs::read(&p).map(|b| crate::jobs::checkpoint::FileRecord::of(&b)),
            false => std::fs::metadata(&p).map(|x| crate::jobs::checkpoint::FileRecord {
                bytes: x.len(),
                crc32: 0,
            }),
        };
        match found {
            Ok(f) if f == *rec => {}
            Ok(f) => {
                let how = match f.bytes == rec.bytes {
                    true => "its CRC-32 differs from the manifest's record".to_string(),
                    false => format!("{} bytes, the manifest records {}", f.bytes, rec.bytes),
                };
                return Err(InputError::new(format!(
                    "{}: changed after the scan ({how})",
                    p.display()
                )));
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                // The largest studies under results/ keep only summary.parquet in git.
                let why = match name == SUMMARY && dir.join("summary.parquet").is_file() {
                    true => "; this copy keeps only summary.parquet: rerun the scan to read it",
                    false => "",
                };
                return Err(InputError::new(format!(
                    "{}: missing, though the scan wrote it ({} bytes){why}",
                    p.display(),
                    rec.bytes
                )));
            }
            Err(e) => return Err(InputError::new(format!("{}: {e}", p.display()))),
        }
    }
    Ok(())
}

/// A directory without a manifest reads only as a complete `reclassify` output.
fn check_reclassified(dir: &Path, command: &str) -> Result<(), InputError> {
    let p = dir.join(RECLASSIFY_JSON);
    let complete = outputs::read_bounded_text(&p, outputs::RECORD_LIMIT, "reclassify record")
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .is_some_and(|v| v["complete"] == serde_json::Value::Bool(true));
    if complete {
        return Ok(());
    }
    Err(InputError::new(format!(
        "{command} {}: no {} (not a finished scan directory: a scan that was killed at \
         its start, or not rotorsweep's)",
        dir.display(),
        outputs::MANIFEST
    )))
}

/// The points a shard's rows cover.
pub fn shard_points(m: &Manifest) -> std::ops::Range<u64> {
    let plan = &m.plan;
    let grid_chain = m.chains.start / plan.n_starts();
    let first = match plan.start {
        crate::plan::StartMode::Fresh => grid_chain,
        _ => grid_chain * plan.axes[0].count as u64,
    };
    first..first + m.n_points()
}

/// `summary.csv` holds the plan's header and the rows of `points` in order, each row's
/// identity (point, direction, parameters) the plan's and its period and status valid.
fn check_summary(path: &Path, plan: &Plan, points: std::ops::Range<u64>) -> Result<(), InputError> {
    let at = |line: u64, what: String| {
        InputError::new(format!("{}: line {line}: {what}", path.display()))
    };
    let mut r = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_path(path)
        .map_err(|e| InputError::new(format!("{}: {e}", path.display())))?;
    let header: Vec<String> = r
        .headers()
        .map_err(|e| at(1, e.to_string()))?
        .iter()
        .map(String::from)
        .collect();
    if header != summary_header(plan) {
        return Err(at(
            1,
            "the header is not this plan's (columns edited, or another scan's file)".into(),
        ));
    }
    let ip = header.iter().position(|h| h == "period").unwrap_or(0);
    let dirs = plan.directions() as u64;
    let expected = points.end.saturating_sub(points.start) * dirs;
    let mut rows = 0u64;
    let mut rec = csv::StringRecord::new();
    while r
        .read_record(&mut rec)
        .map_err(|e| at(rows + 2, e.to_string()))?
    {
        let line = rows + 2;
        if rows >= expected {
            return Err(at(line, format!("a row past the plan's {expected} rows")));
        }
        let (point, backward) = (points.start + rows / dirs, rows % dirs == 1);
        let id = row_identity(plan, point, backward);
        if rec.iter().take(id.len()).ne(id.iter().map(String::as_str)) {
            return Err(at(
                line,
                format!(
                    "expected the row of point {point} ({}), found another",
                    id.join(",")
                ),
            ));
        }
        check_outcome(&rec[ip], &rec[ip + 1], plan.numerics.max_period).map_err(|e| at(line, e))?;
        rows += 1;
    }
    if rows != expected {
        return Err(InputError::new(format!(
            "{}: {rows} rows, the plan has {expected} (rows are missing)",
            path.display()
        )));
    }
    Ok(())
}

/// A row's period and status agree: periodic 1..=max_period, nonsync 0, diverged -1.
fn check_outcome(period: &str, status: &str, max_period: u32) -> Result<(), String> {
    let p: i64 = period
        .parse()
        .map_err(|_| format!("period '{}' is not an integer", outputs::echo(period)))?;
    let ok = match status {
        "periodic" => (1..=max_period as i64).contains(&p),
        "nonsync" => p == 0,
        "diverged" => p == -1,
        _ => {
            return Err(format!(
                "status '{}': allowed periodic, nonsync or diverged",
                outputs::echo(status)
            ))
        }
    };
    match ok {
        true => Ok(()),
        false => Err(format!(
            "period {p} with status {status}: periodic has 1 ..= {max_period}, nonsync 0, \
             diverged -1"
        )),
    }
}
