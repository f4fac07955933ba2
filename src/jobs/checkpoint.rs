//! Tiles, shards and the manifest that makes a scan resumable.
//!
//! A scan (or one shard of it) is cut into **tiles**: a block of continuation chains times a
//! segment of positions along them (under fresh starts a chain is a point and the segment
//! is the whole chain). Tiles run in order, block by block, segment by segment. A tile is
//! counted only once it is durable: its summary rows are in `tiles/NNNNNN.csv`, its carried
//! states (continuation) in `tiles/NNNNNN.state`, its hits in `hits.mcap.partial`, all
//! fsync'd; then `manifest.json` is rewritten atomically (temp file, fsync, rename) with
//! `complete` advanced. A process killed at any moment therefore leaves a directory whose
//! manifest names only tiles whose files are whole, and `--resume` redoes exactly the rest.
//!
//! Shards are contiguous ranges of chains (chains are never split): shard `i` of `n` holds
//! chains `i*C/n .. (i+1)*C/n` of the `C` in the plan.

use std::fs;
use std::io::Write;
use std::ops::Range;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use serde::{Deserialize, Serialize};

use crate::classify::{hysteresis_windows, ClassCounts, Window};
use crate::model::State;
use crate::outcome::TileOutcome;
use crate::outputs::{self, Compression, ATTRACTORS, MANIFEST, STARTS, TILES};
use crate::plan::{parse_pair, Plan, StartMode, Tile};
use crate::InputError;

pub const FORMAT: u32 = 2;

/// Continuation chains are cut into segments of this many positions (so a long chain
/// checkpoints its carried state) when a shard has at most [`FEW_CHAINS`] chains; with more
/// chains a tile takes whole chains, which keeps hit batches large.
pub const SEGMENT: u32 = 32;
pub const FEW_CHAINS: u64 = 16;

/// Which part of the plan a run covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Shard {
    /// 0-based.
    pub index: u32,
    pub count: u32,
}

impl Shard {
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// The shard's chains among `n_chains`.
    pub fn chains(&self, n_chains: u64) -> Range<u64> {
        let (i, n) = (self.index as u128, self.count as u128);
        let c = n_chains as u128;
        ((i * c / n) as u64)..(((i + 1) * c / n) as u64)
    }

    /// Parse `I/N` (0-based I).
    pub fn parse(text: &str) -> Result<Shard, InputError> {
        let bad = || {
            InputError::new(format!(
                "--shard '{text}': expected I/N with 0 <= I < N, e.g. 0/4"
            ))
        };
        let (i, n) = parse_pair::<u32>(text, '/').ok_or_else(bad)?;
        Shard::new(i, n).map_err(|_| bad())
    }

    pub fn new(index: u32, count: u32) -> Result<Shard, InputError> {
        if count == 0 {
            return Err(InputError::new("shard count 0: allowed at least 1 shard"));
        }
        if index >= count {
            return Err(InputError::new(format!(
                "shard index {index} out of range: allowed 0 ..= {} for {count} shards",
                count.saturating_sub(1)
            )));
        }
        Ok(Shard { index, count })
    }
}

impl Shard {
    /// The shard to run: `flag` (`--shard I/N`), else Slurm's array variables, else
    /// Kubernetes' `JOB_COMPLETION_INDEX` with `shard_count` (`--shard-count`); `env` reads
    /// the environment.
    pub fn resolve(
        flag: Option<&str>,
        shard_count: Option<u32>,
        env: impl Fn(&str) -> Option<String>,
    ) -> Result<Shard, InputError> {
        if let Some(s) = flag {
            return Shard::parse(s);
        }
        let num = |name: &str| -> Result<Option<u32>, InputError> {
            match env(name) {
                None => Ok(None),
                Some(v) => v.trim().parse().map(Some).map_err(|_| {
                    InputError::new(format!("{name}='{v}': not a non-negative integer"))
                }),
            }
        };
        if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            let count = num("SLURM_ARRAY_TASK_COUNT")?.ok_or_else(|| {
                InputError::new("SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not")
            })?;
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            // A stepped array (`--array=0-8:2`) numbers its tasks min, min+step, ...
            let step = num("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
            let offset = id.checked_sub(min).ok_or_else(|| {
                InputError::new(format!(
                    "SLURM_ARRAY_TASK_ID {id} < SLURM_ARRAY_TASK_MIN {min}"
                ))
            })?;
            if offset % step != 0 {
                return Err(InputError::new(format!(
                    "SLURM_ARRAY_TASK_ID {id} is not SLURM_ARRAY_TASK_MIN {min} plus a multiple \
                     of SLURM_ARRAY_TASK_STEP {step}"
                )));
            }
            return Shard::new(offset / step, count);
        }
        if let Some(index) = num("JOB_COMPLETION_INDEX")? {
            let count = shard_count.ok_or_else(|| {
                InputError::new("JOB_COMPLETION_INDEX is set: give the number of shards with --shard-count (the Job's completions)")
            })?;
            return Shard::new(index, count);
        }
        match shard_count {
            Some(c) if c != 1 => Err(InputError::new(
                "--shard-count without --shard or a job-array index: which shard is this?",
            )),
            _ => Ok(Shard::WHOLE),
        }
    }
}

/// The resumable state of a scan directory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub format: u32,
    pub rotorsweep_version: String,
    pub plan: Plan,
    /// Engine name and precision: a resume must use the same arithmetic.
    pub engine: String,
    pub precision: String,
    pub shard: Shard,
    pub chains: Range<u64>,
    pub chains_per_tile: u64,
    pub segment: u32,
    pub tiles: u32,
    /// Tiles `0..complete` are durable.
    pub complete: u32,
    /// Chunk compression of hits.mcap; `None` when the scan writes none.
    pub hits: Option<Compression>,
    /// Everything is assembled (summary.csv, hits.mcap, scan.json).
    pub finished: bool,
    /// Checksum of everything above that a resume must not change (plan, engine, shard,
    /// layout, hits compression, version): an edited manifest is refused.
    pub fingerprint: String,
    /// What each complete tile's files hold, checked before a resume trusts them.
    pub tile_files: Vec<TileFiles>,
    /// Length and CRC-32 of each table and record a finished scan holds (`summary.csv`,
    /// `scan.json`, ...; `hits.mcap` by length, its chunks carry their own CRCs), checked
    /// by every reader ([`crate::jobs::scandir`]). Empty in directories written before it was kept.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub files: std::collections::BTreeMap<String, FileRecord>,
}

/// The outputs whose records [`Manifest::files`] keeps, and whether by CRC (else length).
pub const RECORDED: [(&str, bool); 6] = [
    (outputs::SUMMARY, true),
    (outputs::BIFURCATIONS, true),
    (ATTRACTORS, true),
    (STARTS, true),
    (outputs::SCAN_JSON, true),
    (outputs::HITS, false),
];

/// The files of one durable tile: summary rows, and carried states under continuation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TileFiles {
    pub rows: u64,
    pub bytes: u64,
    pub crc32: u32,
    /// Bytes and CRC of the carried states (0 and 0 when the tile carries none).
    pub state_bytes: u64,
    pub state_crc32: u32,
    /// The tile's `attractors.csv` and `starts.csv` rows (multi-start plans).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub attractors: Option<FileRecord>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub starts: Option<FileRecord>,
    /// What the tile's rows were classified as, kept while the scan runs; a finished
    /// manifest drops it (the totals are in `scan.json`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub classes: Option<TileClasses>,
}

/// A durable tile's classes: its rows' class counts and, under `--continuation both`, each
/// row's period code ([`Plan::tile_groups`] order), from which the finished scan's totals and
/// hysteresis windows are made without reading its tables back.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TileClasses {
    pub counts: ClassCounts,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub codes: Vec<i32>,
    /// The tile's RK4 lane-steps, and the seconds from the previous tile's write (or the
    /// run's start) to its own: what a resumed scan adds to its own run's figures.
    #[serde(default)]
    pub lane_steps: u64,
    #[serde(default)]
    pub elapsed_s: f64,
}

impl TileClasses {
    /// The classes of a tile's outcome (codes only where `plan` sweeps both ways), and the
    /// `(lane_steps, elapsed_s)` it took.
    pub fn of(plan: &Plan, outcome: &TileOutcome, (lane_steps, elapsed_s): (u64, f64)) -> Self {
        TileClasses {
            counts: outcome.counts(&plan.numerics),
            codes: match plan.directions() {
                2 => outcome.codes(),
                _ => Vec::new(),
            },
            lane_steps,
            elapsed_s,
        }
    }
}

/// Length and CRC-32 of one file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileRecord {
    pub bytes: u64,
    pub crc32: u32,
}

impl FileRecord {
    pub fn of(b: &[u8]) -> FileRecord {
        FileRecord {
            bytes: b.len() as u64,
            crc32: crc32fast::hash(b),
        }
    }
}

impl TileFiles {
    /// The record of a tile's summary rows `csv` and carried states `state`.
    pub fn of(csv: &[u8], state: Option<&[u8]>) -> TileFiles {
        TileFiles {
            rows: csv.iter().filter(|&&b| b == b'\n').count() as u64,
            bytes: csv.len() as u64,
            crc32: crc32fast::hash(csv),
            state_bytes: state.map_or(0, |s| s.len() as u64),
            state_crc32: state.map_or(0, crc32fast::hash),
            attractors: None,
            starts: None,
            classes: None,
        }
    }

    /// With the records of the tile's attractor and start rows.
    pub fn with_tables(mut self, attractors: &[u8], starts: &[u8]) -> TileFiles {
        self.attractors = Some(FileRecord::of(attractors));
        self.starts = Some(FileRecord::of(starts));
        self
    }

    /// With the classes of its rows.
    pub fn with_classes(mut self, classes: TileClasses) -> TileFiles {
        self.classes = Some(classes);
        self
    }
}

impl Manifest {
    /// Lay out the tiles of `shard` of `plan` for an engine preferring `lanes` chains a tile.
    pub fn new(
        plan: &Plan,
        engine: &str,
        precision: &str,
        shard: Shard,
        lanes: u64,
        hits: Option<Compression>,
    ) -> Manifest {
        // Shards and tiles hold whole blocks of a point's S start chains.
        let s = plan.n_starts();
        let groups = shard.chains(plan.n_grid_chains());
        let chains = groups.start * s..groups.end * s;
        let n = chains.end - chains.start;
        let cpt = (lanes.div_ceil(s).max(1) * s).clamp(s, n.max(s));
        let len = plan.chain_len() as u32;
        let segment = if plan.start != StartMode::Fresh && n <= FEW_CHAINS {
            SEGMENT.min(len)
        } else {
            len
        };
        let blocks = n.div_ceil(cpt);
        let tiles = (blocks * len.div_ceil(segment) as u64) as u32;
        Manifest {
            format: FORMAT,
            rotorsweep_version: crate::meta::VERSION.into(),
            plan: plan.clone(),
            engine: engine.into(),
            precision: precision.into(),
            shard,
            chains,
            chains_per_tile: cpt,
            segment,
            tiles,
            complete: 0,
            hits,
            finished: false,
            fingerprint: String::new(),
            tile_files: Vec::new(),
            files: Default::default(),
        }
        .fingerprinted()
    }

    /// This manifest with its fingerprint computed.
    fn fingerprinted(mut self) -> Self {
        self.fingerprint = self.compute_fingerprint();
        self
    }

    /// CRC-32 (hex) of the fields a resume must find unchanged.
    fn compute_fingerprint(&self) -> String {
        let value = serde_json::to_value(self).expect("a manifest serialises");
        fingerprint_of(&value)
    }

    /// A manifest from its file's text, and the text's JSON (what [`Manifest::check`]
    /// hashes).
    fn parse(text: &str) -> Result<(Manifest, serde_json::Value), serde_json::Error> {
        let raw: serde_json::Value = serde_json::from_str(text)?;
        Ok((serde_json::from_value(raw.clone())?, raw))
    }

    /// Check what a loaded manifest claims: its format, version, plan and layout, its
    /// fingerprint (over `raw`, the fields as its file holds them) and tile records. The
    /// error says what is wrong.
    fn check(&self, raw: &serde_json::Value) -> Result<(), String> {
        if self.format != FORMAT {
            return Err(format!(
                "format {} (this rotorsweep reads format {FORMAT}; resume with version {})",
                self.format, self.rotorsweep_version
            ));
        }
        if self.rotorsweep_version != crate::meta::VERSION {
            return Err(format!(
                "written by rotorsweep {}, this is {} (resume with the version that wrote it)",
                self.rotorsweep_version,
                crate::meta::VERSION
            ));
        }
        self.plan.validate().map_err(|e| format!("its plan: {e}"))?;
        let fresh = Manifest::new(
            &self.plan,
            &self.engine,
            &self.precision,
            self.shard,
            self.chains_per_tile,
            self.hits,
        );
        let layout = |m: &Manifest| (m.chains.clone(), m.chains_per_tile, m.segment, m.tiles);
        if layout(&fresh) != layout(self) {
            return Err("its tile layout does not follow from its plan and shard".into());
        }
        if self.fingerprint != fingerprint_of(raw) {
            return Err("its fingerprint does not match its fields (the file was edited)".into());
        }
        let records_short = !self.finished && self.tile_files.len() != self.complete as usize;
        if self.complete > self.tiles || records_short {
            return Err(format!(
                "{} tiles complete of {} with {} tile records",
                self.complete,
                self.tiles,
                self.tile_files.len()
            ));
        }
        Ok(())
    }

    /// The first complete tile whose files do not match their record (missing, cut,
    /// edited), with what is wrong; `None` when all match.
    pub fn first_bad_tile(&self, dir: &Path) -> Option<(u32, String)> {
        let len = self.plan.chain_len() as u32;
        for (t, rec) in self.tile_files.iter().enumerate() {
            let t = t as u32;
            let tile = self.tile(t);
            let csv = match fs::read(tile_csv(dir, t)) {
                Ok(b) => b,
                Err(e) => return Some((t, format!("{}: {e}", tile_csv(dir, t).display()))),
            };
            let state = if tile.positions.end < len {
                match fs::read(tile_state(dir, t)) {
                    Ok(b) => Some(b),
                    Err(e) => return Some((t, format!("{}: {e}", tile_state(dir, t).display()))),
                }
            } else {
                None
            };
            let mut found = TileFiles::of(&csv, state.as_deref());
            if self.plan.multi_start() {
                let read = |p: PathBuf| fs::read(&p).map_err(|e| format!("{}: {e}", p.display()));
                match (
                    read(tile_table(dir, t, ATTRACTORS)),
                    read(tile_table(dir, t, STARTS)),
                ) {
                    (Ok(a), Ok(s)) => found = found.with_tables(&a, &s),
                    (Err(e), _) | (_, Err(e)) => return Some((t, e)),
                }
            }
            let Some(classes) = rec.classes.clone().filter(|c| c.counts.total() == rec.rows) else {
                return Some((t, "its record holds no classes for its rows".to_string()));
            };
            found.classes = Some(classes);
            if found != *rec || rec.rows != self.plan.tile_rows(&tile) {
                let what = match (found.rows, found.bytes) {
                    (r, b) if (r, b) != (rec.rows, rec.bytes) => format!(
                        "{r} rows in {b} bytes, the manifest records {} rows in {} bytes",
                        rec.rows, rec.bytes
                    ),
                    _ => "a CRC-32 differs from the manifest's record".to_string(),
                };
                return Some((t, format!("its files differ from the record ({what})")));
            }
        }
        None
    }

    /// The lane-steps and seconds of tiles `0..first` (run before this process resumed).
    pub fn work_before(&self, first: u32) -> (u64, f64) {
        let done = self.tile_files[..first as usize].iter();
        let c: Vec<&TileClasses> = done.filter_map(|t| t.classes.as_ref()).collect();
        (
            c.iter().map(|c| c.lane_steps).sum(),
            c.iter().map(|c| c.elapsed_s).sum(),
        )
    }

    /// The scan's class counts and, under `--continuation both`, its hysteresis windows, from
    /// the tiles' classes, which this drops: a finished manifest does not keep them.
    pub fn take_classes(&mut self) -> anyhow::Result<(ClassCounts, Option<Vec<Window>>)> {
        let mut counts = ClassCounts::default();
        let mut rows: Vec<(u64, bool, i32)> = Vec::new();
        for t in 0..self.complete {
            let c = self.tile_files[t as usize].classes.take();
            let c = c.with_context(|| format!("tile {t}: its record holds no classes"))?;
            counts.merge(&c.counts);
            if self.plan.directions() == 2 {
                let groups = self.plan.tile_groups(&self.tile(t));
                anyhow::ensure!(groups.len() == c.codes.len(), "tile {t}: codes missing");
                rows.extend(
                    groups
                        .iter()
                        .zip(&c.codes)
                        .map(|((rp, _), &code)| (rp.point, rp.backward, code)),
                );
            }
        }
        if self.plan.directions() != 2 {
            return Ok((counts, None));
        }
        rows.sort_unstable_by_key(|&(p, b, _)| (p, b));
        anyhow::ensure!(rows.len() as u64 == self.plan.n_rows(), "rows missing");
        let rows: Vec<(u64, i32)> = rows.into_iter().map(|(p, _, c)| (p, c)).collect();
        Ok((counts, Some(hysteresis_windows(&self.plan, &rows))))
    }

    pub fn segments(&self) -> u32 {
        (self.plan.chain_len() as u32).div_ceil(self.segment)
    }

    /// Tile `t`: block `t / segments`, segment `t % segments`.
    pub fn tile(&self, t: u32) -> Tile {
        let (b, s) = ((t / self.segments()) as u64, t % self.segments());
        let c0 = self.chains.start + b * self.chains_per_tile;
        let len = self.plan.chain_len() as u32;
        Tile {
            chains: c0..(c0 + self.chains_per_tile).min(self.chains.end),
            positions: s * self.segment..((s + 1) * self.segment).min(len),
        }
    }

    /// Runs of this manifest's shard.
    pub fn n_runs(&self) -> u64 {
        (self.chains.end - self.chains.start) * self.plan.chain_len()
    }

    /// `summary.csv` rows of this manifest's shard (points times directions).
    pub fn n_rows(&self) -> u64 {
        self.n_runs() / self.plan.n_starts()
    }

    /// Points of this manifest's shard.
    pub fn n_points(&self) -> u64 {
        self.n_rows() / self.plan.directions() as u64
    }

    /// Record the finished outputs of `dir` in [`Manifest::files`] (before the last save).
    pub fn record_files(&mut self, dir: &Path) -> anyhow::Result<()> {
        for (name, by_crc) in RECORDED {
            let p = dir.join(name);
            let Ok(meta) = fs::symlink_metadata(&p) else {
                continue;
            };
            let rec = if by_crc {
                FileRecord::of(&fs::read(&p).with_context(|| format!("reading {}", p.display()))?)
            } else {
                FileRecord {
                    bytes: meta.len(),
                    crc32: 0,
                }
            };
            self.files.insert(name.to_string(), rec);
        }
        Ok(())
    }

    /// Write atomically: temp file, fsync, rename, fsync the directory.
    pub fn save(&self, dir: &Path) -> anyhow::Result<()> {
        let tmp = dir.join(outputs::tmp(MANIFEST));
        let mut f = outputs::create_fresh(&tmp)?;
        f.write_all((serde_json::to_string_pretty(self)? + "\n").as_bytes())?;
        f.sync_all()?;
        drop(f);
        fs::rename(&tmp, dir.join(MANIFEST))?;
        fs::File::open(dir)?.sync_all()?;
        Ok(())
    }

    /// Read and check `DIR/manifest.json` for a reader: `Ok(None)` when there is none; a
    /// damaged or edited one is an input error naming the file and what is wrong.
    pub fn read(dir: &Path) -> Result<Option<Manifest>, InputError> {
        let p = dir.join(MANIFEST);
        if fs::symlink_metadata(&p).is_err() {
            return Ok(None);
        }
        let text = outputs::read_bounded_text(&p, outputs::RECORD_LIMIT, "manifest")?;
        let (m, raw) = Manifest::parse(&text).map_err(|e| {
            InputError::new(format!(
                "{}: not a manifest of rotorsweep's ({e})",
                p.display()
            ))
        })?;
        m.check(&raw)
            .map_err(|e| InputError::new(format!("{}: {e}", p.display())))?;
        Ok(Some(m))
    }

    /// Read `DIR/manifest.json`; a damaged one is an input error naming the file.
    pub fn load(dir: &Path) -> Result<Manifest, InputError> {
        let p = dir.join(MANIFEST);
        fs::metadata(&p).map_err(|e| {
            // Our lock file or manifest draft, but no manifest: a run that died at its start.
            let started =
                dir.join(outputs::tmp(MANIFEST)).exists() || dir.join(crate::lock::LOCK).exists();
            InputError::new(if started {
                format!(
                    "--resume {}: the scan was stopped before it saved anything; run it again \
                     (with --force)",
                    dir.display()
                )
            } else {
                format!(
                    "--resume {}: no readable {MANIFEST} ({e}): not a scan directory",
                    dir.display()
                )
            })
        })?;
        let text = outputs::read_bounded_text(&p, outputs::RECORD_LIMIT, "manifest")?;
        let corrupt = |e: String| {
            InputError::new(format!(
                "{}: corrupt manifest ({e}); start the scan again with --force",
                p.display()
            ))
        };
        let (m, raw) = Manifest::parse(&text).map_err(|e| corrupt(e.to_string()))?;
        m.check(&raw).map_err(corrupt)?;
        Ok(m)
    }
}

/// CRC-32 (hex) of a manifest's fields that a resume must find unchanged, as `manifest`
/// (the JSON of one) holds them: a reader hashes its file's own fields, so fields that a
/// later version added to the plan (with defaults) do not make an older scan's manifest
/// read as edited.
fn fingerprint_of(manifest: &serde_json::Value) -> String {
    let fields = [
        "format",
        "rotorsweep_version",
        "plan",
        "engine",
        "precision",
        "shard",
        "chains",
        "chains_per_tile",
        "segment",
        "tiles",
        "hits",
    ];
    let fixed: Vec<serde_json::Value> = fields
        .iter()
        .map(|k| manifest.get(k).cloned().unwrap_or(serde_json::Value::Null))
        .collect();
    let text = serde_json::Value::Array(fixed).to_string();
    format!("{:08x}", crc32fast::hash(text.as_bytes()))
}

/// Paths of a tile's files.
pub fn tile_csv(dir: &Path, t: u32) -> PathBuf {
    dir.join(TILES).join(format!("{t:06}.csv"))
}

/// Tile `t`'s rows of the table `name` (`attractors.csv`, `starts.csv`).
pub fn tile_table(dir: &Path, t: u32, name: &str) -> PathBuf {
    dir.join(TILES).join(format!("{t:06}.{name}"))
}

pub fn tile_state(dir: &Path, t: u32) -> PathBuf {
    dir.join(TILES).join(format!("{t:06}.state"))
}

pub use crate::outputs::{sync_dir, write_durable};

pub fn encode_states(states: &[State<f64>]) -> Vec<u8> {
    states
        .iter()
        .flat_map(|s| s.iter().flat_map(|x| x.to_le_bytes()))
        .collect()
}

pub fn decode_states(bytes: &[u8]) -> anyhow::Result<Vec<State<f64>>> {
    anyhow::ensure!(
        bytes.len().is_multiple_of(64),
        "state file of {} bytes",
        bytes.len()
    );
    Ok(bytes
        .chunks_exact(64)
        .map(|c| {
            std::array::from_fn(|i| f64::from_le_bytes(c[8 * i..8 * i + 8].try_into().unwrap()))
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_chains() {
        for n in 1..7 {
            let mut next = 0;
            for i in 0..n {
                let r = Shard::new(i, n).unwrap().chains(101);
                assert_eq!(r.start, next);
                next = r.end;
            }
            assert_eq!(next, 101);
        }
        assert!(Shard::parse("4/4").is_err());
        assert!(Shard::parse("1/0").is_err());
        assert!(Shard::parse("x").is_err());
        assert_eq!(Shard::parse("2/5").unwrap(), Shard { index: 2, count: 5 });
    }

    #[test]
    fn shard_from_the_environment() {
        let env = |vars: &'static [(&'static str, &'static str)]| {
            move |k: &str| {
                vars.iter()
                    .find(|(n, _)| *n == k)
                    .map(|(_, v)| v.to_string())
            }
        };
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "5"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "3"),
        ]);
        assert_eq!(
            Shard::resolve(None, None, slurm).unwrap(),
            Shard::new(2, 4).unwrap()
        );
        assert_eq!(
            Shard::resolve(Some("1/2"), None, slurm).unwrap(),
            Shard::new(1, 2).unwrap()
        );
        let stepped = env(&[
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
        ]);
        assert_eq!(
            Shard::resolve(None, None, stepped).unwrap(),
            Shard::new(2, 3).unwrap()
        );
        let k8s = env(&[("JOB_COMPLETION_INDEX", "3")]);
        assert!(Shard::resolve(None, None, k8s).is_err());
        assert_eq!(
            Shard::resolve(None, Some(8), k8s).unwrap(),
            Shard::new(3, 8).unwrap()
        );
        let none = env(&[]);
        assert_eq!(Shard::resolve(None, None, none).unwrap(), Shard::WHOLE);
        assert!(Shard::resolve(None, Some(3), none).is_err());
        assert!(Shard::resolve(None, None, env(&[("SLURM_ARRAY_TASK_ID", "x")])).is_err());
    }

    #[test]
    fn tiles_cover_the_shard_once() {
        let mut plan = Plan::new(vec![
            "k=0:5:70".parse().unwrap(),
            "mu=0:0.4:3".parse().unwrap(),
        ]);
        plan.start = StartMode::Continuation;
        let m = Manifest::new(&plan, "cpu", "f64", Shard::WHOLE, 2, None);
        assert_eq!(m.segment, 32);
        let mut seen = vec![0u32; plan.n_points() as usize];
        for t in 0..m.tiles {
            for p in plan.tile_runs(&m.tile(t)) {
                seen[p as usize] += 1;
            }
        }
        assert!(seen.iter().all(|&c| c == 1));
        plan.start = StartMode::Fresh;
        let m = Manifest::new(&plan, "cpu", "f64", Shard::new(1, 2).unwrap(), 50, None);
        assert_eq!(m.chains, 105..210);
        assert_eq!(m.tiles, 3);
        assert_eq!(m.tile(2).chains, 205..210);
    }

    #[test]
    fn an_older_manifest_without_a_later_field_reads_and_an_edited_one_does_not() {
        let plan = Plan::new(vec!["k=0:5:7".parse().unwrap()]);
        let m = Manifest::new(&plan, "cpu", "f64", Shard::WHOLE, 2, None);
        let mut raw = serde_json::to_value(&m).unwrap();
        assert_eq!(
            m.fingerprint,
            fingerprint_of(&raw),
            "the writer's and a reader's agree"
        );
        // As a version before `chaos_threshold` wrote it (the field defaults when read).
        let numerics = raw["plan"]["numerics"].as_object_mut().unwrap();
        assert!(numerics.remove("chaos_threshold").is_some());
        raw["fingerprint"] = fingerprint_of(&raw).into();
        let (old, file) = Manifest::parse(&raw.to_string()).unwrap();
        old.check(&file).expect("an older scan's manifest reads");
        assert_eq!(old.plan, plan, "the missing field takes its default");
        // Edited after it was written: refused.
        raw["plan"]["params"]["k"] = 3.0.into();
        let (edited, file) = Manifest::parse(&raw.to_string()).unwrap();
        let err = edited.check(&file).unwrap_err();
        assert!(err.contains("fingerprint does not match"), "{err}");
    }

    #[test]
    fn states_round_trip() {
        let s = vec![[1.5, -2.0, 0.25, 1e-300, f64::MAX, 0.0, -0.0, 3.0]; 3];
        assert_eq!(decode_states(&encode_states(&s)).unwrap(), s);
    }
}
