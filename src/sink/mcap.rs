//! Every recorded Poincaré section hit of a scan, streamed to `DIR/hits.mcap`.
//!
//! **Schema.** ROS 2 message definitions (`ros2msg`) with CDR encoding: a standard decoder
//! reads them with no code generation (Python's `mcap-ros2-support`, Foxglove), and CDR of
//! flat sequences is a thin, exactly specified layout that this crate writes by hand
//! ([`super::cdr`]). Protobuf would need a descriptor set built and embedded for the same
//! result.
//!
//! **Channels.**
//! - `/hits`, schema `rotorsweep/msg/HitBatch32` (f32 engines: `gpu`, `cpu-f32`) or
//!   `rotorsweep/msg/HitBatch64` (f64 engines: `cpu`, `rk45`): one message per (batch of
//!   points x forcing period), not per hit, so headers and index entries cost a few bytes per
//!   batch. A batch is a contiguous range of runs `first_point .. first_point + count` of
//!   one tile: the whole tile when starting fresh, one chain segment under segmented
//!   continuation. A run is a point with one start and one direction, so the index is the
//!   point index; with `--starts`, initial-state axes or `--continuation both` it is the run
//!   index of [`crate::plan`] (`Plan::run_point` maps it to point, start and direction).
//!   Runs that diverged before the period are listed in `missing`; the others' states
//!   follow in run order, 8 numbers each in state order. f32 states are stored as the
//!   engine computed them (bit for bit).
//! - `/points`, schema `rotorsweep/msg/PointBatch`: each batch's period codes per run,
//!   written when the batch is classified, for multi-start scans each run's start index
//!   (`start`), so every hit's start is recorded, and each run's start and final state
//!   (`start_state`, `final_state`, f64: 128 bytes a run), so any run, a continuation
//!   chain's included, can be rerun alone (`inspect DIR --point N`). Files written before
//!   these two fields end after `start`; readers take their absence as "not recorded".
//!
//! **Metadata.** `rotorsweep.plan` (the resolved plan, the same JSON as `scan.json`, so the
//! parameters of point `i` follow from `i`) and `rotorsweep.run` (crate version, git
//! revision, engine, adapter, precision, start and end wall time) records.
//!
//! **Time.** `log_time = publish_time = batch * P + period` nanoseconds, where `batch` counts
//! the batches of the file from 0 in write order, `P = transient + record` periods and
//! `period` counts from the start of integration (`/points` messages use `period = P - 1`).
//! Deterministic for a plan and its tiling (recorded in the scan's manifest), independent of
//! the machine and of interruptions, and monotonic in write order.
//!
//! **Crash tolerance.** The file is written as `hits.mcap.partial`; every batch ends its chunk
//! ([`::mcap::Writer::flush`]), so a killed scan leaves a file whose complete chunks hold every
//! finished batch (`rotorsweep info --recover` salvages them). It is renamed to `hits.mcap`
//! after [`::mcap::Writer::finish`] succeeded (its `Drop` would discard errors).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::Serialize;

use super::cdr;
use crate::classify::Class;
use crate::engine::{EngineInfo, PointRun};
use crate::meta::{git_revision, now_rfc3339};
use crate::model::{State, DIM};
use crate::outputs::{self, Compression};
use crate::plan::Plan;

pub const HITS_TOPIC: &str = "/hits";
pub const POINTS_TOPIC: &str = "/points";
pub const HIT_SCHEMA_F32: &str = "rotorsweep/msg/HitBatch32";
pub const HIT_SCHEMA_F64: &str = "rotorsweep/msg/HitBatch64";
pub const POINT_SCHEMA: &str = "rotorsweep/msg/PointBatch";
pub const PLAN_METADATA: &str = "rotorsweep.plan";
pub const RUN_METADATA: &str = "rotorsweep.run";

const HIT_FIELDS: &str = "\
# Poincare section hits of a contiguous batch of scan points at one forcing period.
# Point j of the batch is scan point first_point + j; its parameters follow from the plan in
# the rotorsweep.plan metadata record. Points listed in `missing` (diverged earlier) have no
# state; the others follow in point order, 8 numbers each, in the state order
# xd, yd, xj, yj, vxd, vyd, vxj, vyj (lengths in units of the air gap, time in 1/omega_n).
uint64 first_point
uint32 count
uint32 period          # forcing periods from the start of integration (transient included)
uint32 tile            # the scan tile (checkpoint unit) the batch belongs to
uint32[] missing       # batch offsets j of points without a hit at this period
";

fn hit_schema_text(f64_states: bool) -> String {
    format!(
        "{HIT_FIELDS}{} states\n",
        if f64_states { "float64[]" } else { "float32[]" }
    )
}

const POINT_SCHEMA_TEXT: &str = "\
# Period class of each point of a batch: p >= 1 period-p, 0 non-synchronous, -1 diverged.
uint64 first_point
uint32 tile
int32[] period
float64[] lyapunov     # largest Lyapunov exponent (1/tau) per point with --lyapunov, else empty (NaN: none)
uint32[] start         # multi-start scans: the start index of each run of the batch, else empty
float64[] start_state  # the state each run started from, 8 numbers per run in state order
float64[] final_state  # the state each run ended in (the last good one if it diverged)
";

/// The MCAP library's value for a chunk compression.
fn mcap_compression(c: Compression) -> Option<::mcap::Compression> {
    match c {
        Compression::None => None,
        Compression::Lz4 => Some(::mcap::Compression::Lz4),
        Compression::Zstd => Some(::mcap::Compression::Zstd),
    }
}

/// Figures about what a sink wrote.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct McapStats {
    pub hits: u64,
    pub hit_messages: u64,
    /// Bytes of `/hits` message payloads (uncompressed).
    pub hit_payload_bytes: u64,
    pub file_bytes: u64,
}

/// Writes a scan's hits and classes to `DIR/hits.mcap(.partial)`.
pub struct McapSink {
    writer: ::mcap::Writer<BufWriter<File>>,
    partial: PathBuf,
    path: PathBuf,
    hits_channel: u16,
    points_channel: u16,
    f64_states: bool,
    periods: u64,
    transient: u32,
    sequence: u32,
    /// Batches written so far (the `batch` of the time convention).
    batches: u64,
    run_meta: BTreeMap<String, String>,
    pub stats: McapStats,
}

impl McapSink {
    /// Start `DIR/hits.mcap.partial`. With `carry = Some((bytes, tiles))`, first copy from
    /// `bytes` (an interrupted scan's partial file) every batch of the tiles below `tiles`:
    /// what a resumed scan keeps. Fails if one of those tiles is not complete in `bytes`.
    pub fn create(
        dir: &Path,
        plan: &Plan,
        engine: &EngineInfo,
        compression: Compression,
        carry: Option<(&[u8], u32)>,
    ) -> anyhow::Result<Self> {
        let path = dir.join(outputs::HITS);
        let partial = dir.join(outputs::partial(outputs::HITS));
        // A resumed scan builds its new file beside the old one and swaps it in only once the
        // kept tiles are copied: a kill during the copy leaves the old file intact.
        let writing = if carry.is_some() {
            dir.join(outputs::resuming(outputs::HITS))
        } else {
            partial.clone()
        };
        let file = crate::outputs::create_fresh(&writing)?;
        let opts = ::mcap::WriteOptions::new()
            .compression(mcap_compression(compression))
            .profile("")
            .library(format!("rotorsweep {}", crate::meta::VERSION))
            .chunk_size(Some(8 << 20))
            .calculate_chunk_crcs(true)
            .calculate_data_section_crc(true)
            .calculate_summary_section_crc(true);
        let mut writer = opts.create(BufWriter::with_capacity(1 << 20, file))?;
        let f64_states = engine.precision == "f64";
        let (schema_name, schema) = if f64_states {
            (HIT_SCHEMA_F64, hit_schema_text(true))
        } else {
            (HIT_SCHEMA_F32, hit_schema_text(false))
        };
        let hs = writer.add_schema(schema_name, "ros2msg", schema.as_bytes())?;
        let ps = writer.add_schema(POINT_SCHEMA, "ros2msg", POINT_SCHEMA_TEXT.as_bytes())?;
        let mut chmeta = BTreeMap::new();
        chmeta.insert("precision".to_string(), engine.precision.clone());
        let hits_channel = writer.add_channel(hs, HITS_TOPIC, "cdr", &chmeta)?;
        let points_channel = writer.add_channel(ps, POINTS_TOPIC, "cdr", &BTreeMap::new())?;
        let mut plan_meta = BTreeMap::new();
        plan_meta.insert("plan".to_string(), serde_json::to_string(plan)?);
        writer.write_metadata(&::mcap::records::Metadata {
            name: PLAN_METADATA.into(),
            metadata: plan_meta,
        })?;
        let mut run_meta = BTreeMap::new();
        run_meta.insert("version".into(), crate::meta::VERSION.into());
        run_meta.insert("git_revision".into(), git_revision().into());
        run_meta.insert("engine".into(), engine.name.clone());
        run_meta.insert("precision".into(), engine.precision.clone());
        run_meta.insert(
            "adapter".into(),
            engine.adapter.clone().unwrap_or_else(|| "none".into()),
        );
        run_meta.insert("start_time".into(), now_rfc3339());
        let mut sink = McapSink {
            writer,
            partial,
            path,
            hits_channel,
            points_channel,
            f64_states,
            periods: (plan.numerics.transient + plan.numerics.record) as u64,
            transient: plan.numerics.transient,
            sequence: 0,
            batches: 0,
            run_meta,
            stats: McapStats::default(),
        };
        if let Some((bytes, tiles)) = carry {
            sink.carry_over(bytes, tiles)?;
            // The copy is durable: swap it in (the open handle follows the rename).
            File::open(&writing)?.sync_all()?;
            std::fs::rename(&writing, &sink.partial)?;
        }
        Ok(sink)
    }

    /// Record how many points the file will hold (the scan's or shard's), so `info` can tell a
    /// complete file from a part.
    pub fn set_points(&mut self, points: u64) {
        self.run_meta.insert("points".into(), points.to_string());
    }

    /// Copy the complete batches of tiles `0..tiles` from an earlier partial file.
    fn carry_over(&mut self, bytes: &[u8], tiles: u32) -> anyhow::Result<()> {
        let mut pending: Vec<Vec<u8>> = Vec::new();
        let mut complete_tiles = std::collections::BTreeSet::new();
        let mut msgs: Vec<(u16, u64, Vec<u8>)> = Vec::new();
        let f64_states = self.f64_states;
        let periods = self.periods;
        let mut batch = 0u64;
        let fs = scan_file(bytes, |topic, schema, data| {
            if topic == HITS_TOPIC {
                anyhow::ensure!(
                    (schema == HIT_SCHEMA_F64) == f64_states,
                    "precision differs from this run"
                );
                let b = decode_hits(data, f64_states)?;
                if b.tile < tiles {
                    pending.push(data.to_vec());
                    msgs.push((0, b.period as u64, Vec::new()));
                }
            } else if topic == POINTS_TOPIC {
                let (_, tile, _) = decode_points(data)?;
                if tile < tiles {
                    // The batch is complete: its hits are final.
                    let hits = std::mem::take(&mut pending);
                    let n = hits.len();
                    let first = msgs.len() - n;
                    for (k, h) in hits.into_iter().enumerate() {
                        msgs[first + k].2 = h;
                        msgs[first + k].1 += batch * periods;
                    }
                    msgs.push((1, batch * periods + periods - 1, data.to_vec()));
                    batch += 1;
                    complete_tiles.insert(tile);
                }
            }
            Ok(())
        });
        if let Some(e) = &fs.error {
            // Truncation after the kept tiles is expected; anything before them is checked below.
            crate::notice(format_args!("earlier hits.mcap.partial ends with: {e}"));
        }
        if let Some(t) = (0..tiles).find(|t| !complete_tiles.contains(t)) {
            anyhow::bail!("the earlier hits.mcap.partial lacks complete tile {t}");
        }
        for (ch, t, data) in msgs.into_iter().filter(|m| !m.2.is_empty()) {
            let channel = if ch == 0 {
                self.hits_channel
            } else {
                self.points_channel
            };
            if ch == 0 {
                let b = decode_hits(&data, f64_states)?;
                self.stats.hits += b.states.len() as u64;
                self.stats.hit_messages += 1;
                self.stats.hit_payload_bytes += data.len() as u64;
            }
            self.write(channel, t, &data)?;
        }
        self.batches = batch;
        self.writer.flush()?;
        Ok(())
    }

    fn write(&mut self, channel: u16, log_time: u64, data: &[u8]) -> anyhow::Result<()> {
        self.sequence = self.sequence.wrapping_add(1);
        self.writer.write_to_known_channel(
            &::mcap::records::MessageHeader {
                channel_id: channel,
                sequence: self.sequence,
                log_time,
                publish_time: log_time,
            },
            data,
        )?;
        Ok(())
    }

    /// Write one batch (the contiguous runs from `first`, part of tile `tile`); `starts` holds
    /// each run's start index (empty for single-start plans), `begin` each run's initial
    /// state (what `inspect --point` reruns it from).
    pub fn write_batch(
        &mut self,
        tile: u32,
        first: u64,
        runs: &[PointRun],
        classes: &[Class],
        (starts, begin): (&[u32], &[State<f64>]),
    ) -> anyhow::Result<()> {
        let record = runs.iter().map(|r| r.hits.len()).max().unwrap_or(0);
        for k in 0..record {
            let missing: Vec<u32> = runs
                .iter()
                .enumerate()
                .filter(|(_, r)| r.hits.len() <= k)
                .map(|(j, _)| j as u32)
                .collect();
            let present = runs.len() - missing.len();
            let mut w = cdr::Writer::with_capacity(32 + 4 * missing.len() + present * DIM * 8);
            w.u64(first);
            w.u32(runs.len() as u32);
            let period = self.transient + k as u32;
            w.u32(period);
            w.u32(tile);
            w.seq_u32(&missing);
            let states = runs
                .iter()
                .filter(|r| r.hits.len() > k)
                .flat_map(|r| r.hits[k].iter().copied());
            if self.f64_states {
                w.seq_f64(ExactIter::new(states, present * DIM));
            } else {
                w.seq_f32(ExactIter::new(states.map(|x| x as f32), present * DIM));
            }
            self.stats.hits += present as u64;
            self.stats.hit_messages += 1;
            self.stats.hit_payload_bytes += w.buf.len() as u64;
            self.write(
                self.hits_channel,
                self.batches * self.periods + period as u64,
                &w.buf,
            )?;
        }
        let mut w = cdr::Writer::with_capacity(16 + 4 * classes.len());
        w.u64(first);
        w.u32(tile);
        w.seq_i32(&classes.iter().map(|c| c.code()).collect::<Vec<_>>());
        if runs.iter().any(|r| r.lyapunov.is_some()) {
            w.seq_f64(ExactIter::new(
                runs.iter().map(|r| r.lyapunov.unwrap_or(f64::NAN)),
                runs.len(),
            ));
        } else {
            w.seq_f64(std::iter::empty());
        }
        w.seq_u32(starts);
        w.seq_f64(ExactIter::new(
            begin.iter().flatten().copied(),
            begin.len() * DIM,
        ));
        w.seq_f64(ExactIter::new(
            runs.iter().flat_map(|r| r.final_state),
            runs.len() * DIM,
        ));
        self.write(
            self.points_channel,
            self.batches * self.periods + self.periods - 1,
            &w.buf,
        )?;
        self.batches += 1;
        Ok(())
    }

    /// Append an already encoded `/hits` (`hits = true`) or `/points` message of another
    /// file, giving it this file's batch time (a `/points` message ends a batch).
    pub fn copy_message(&mut self, hits: bool, data: &[u8]) -> anyhow::Result<()> {
        if hits {
            let b = decode_hits(data, self.f64_states)?;
            self.stats.hits += b.states.len() as u64;
            self.stats.hit_messages += 1;
            self.stats.hit_payload_bytes += data.len() as u64;
            self.write(
                self.hits_channel,
                self.batches * self.periods + b.period as u64,
                data,
            )
        } else {
            decode_points(data)?;
            self.write(
                self.points_channel,
                self.batches * self.periods + self.periods - 1,
                data,
            )?;
            self.batches += 1;
            Ok(())
        }
    }

    /// End the current chunk and make everything written so far durable (fsync): called
    /// once per tile, before the tile is recorded as complete.
    pub fn sync(&mut self) -> anyhow::Result<()> {
        self.writer.flush()?;
        // fsync through a second handle: it flushes the same file's data.
        File::open(&self.partial)?.sync_all()?;
        Ok(())
    }

    /// Close the file as a valid MCAP but keep the `.partial` name: what a scan stopped by a
    /// signal leaves (`rotorsweep info` validates it; `--resume` continues from it).
    pub fn close_partial(mut self) -> anyhow::Result<PathBuf> {
        self.run_meta.insert("end_time".into(), now_rfc3339());
        self.run_meta.insert("interrupted".into(), "true".into());
        self.writer.write_metadata(&::mcap::records::Metadata {
            name: RUN_METADATA.into(),
            metadata: std::mem::take(&mut self.run_meta),
        })?;
        self.writer.finish().context("closing hits.mcap.partial")?;
        self.writer
            .into_inner()
            .into_inner()
            .map_err(|e| e.into_error())?
            .sync_all()?;
        Ok(self.partial)
    }

    /// Finish the file (summary, footer), check every error, and rename it into place.
    pub fn finish(mut self) -> anyhow::Result<McapStats> {
        self.run_meta.insert("end_time".into(), now_rfc3339());
        self.run_meta
            .insert("hits".into(), self.stats.hits.to_string());
        self.writer.write_metadata(&::mcap::records::Metadata {
            name: RUN_METADATA.into(),
            metadata: std::mem::take(&mut self.run_meta),
        })?;
        self.writer.finish().context("finishing hits.mcap")?;
        let file = self
            .writer
            .into_inner()
            .into_inner()
            .map_err(|e| e.into_error())?;
        file.sync_all()?;
        drop(file);
        std::fs::rename(&self.partial, &self.path)?;
        outputs::sync_dir(self.path.parent().unwrap_or(Path::new(".")))?;
        self.stats.file_bytes = std::fs::metadata(&self.path)?.len();
        Ok(self.stats)
    }
}

/// An iterator with a known length (the CDR writer needs the length first).
struct ExactIter<I> {
    inner: I,
    left: usize,
}

impl<I> ExactIter<I> {
    fn new(inner: I, len: usize) -> Self {
        ExactIter { inner, left: len }
    }
}

impl<I: Iterator> Iterator for ExactIter<I> {
    type Item = I::Item;
    fn next(&mut self) -> Option<I::Item> {
        let x = self.inner.next();
        if x.is_some() {
            self.left -= 1;
        }
        x
    }
    fn size_hint(&self) -> (usize, Option<usize>) {
        (self.left, Some(self.left))
    }
}

impl<I: Iterator> ExactSizeIterator for ExactIter<I> {}

// ---------------------------------------------------------------------------------------
// Reading

/// One decoded `/hits` message.
#[derive(Debug, Clone, PartialEq)]
pub struct HitBatch {
    pub first_point: u64,
    pub count: u32,
    pub period: u32,
    pub tile: u32,
    pub missing: Vec<u32>,
    /// States of the present points, in point order (f32 values widened exactly).
    pub states: Vec<State<f64>>,
}

impl HitBatch {
    /// `(point index, state)` of every hit in the message.
    pub fn hits(&self) -> impl Iterator<Item = (u64, &State<f64>)> + '_ {
        let mut missing = self.missing.iter().peekable();
        let present = (0..self.count).filter(move |j| {
            if missing.peek() == Some(&j) {
                missing.next();
                false
            } else {
                true
            }
        });
        present
            .zip(&self.states)
            .map(|(j, s)| (self.first_point + j as u64, s))
    }
}

pub fn decode_hits(data: &[u8], f64_states: bool) -> anyhow::Result<HitBatch> {
    let mut r = cdr::Reader::new(data)?;
    let first_point = r.u64()?;
    let count = r.u32()?;
    let period = r.u32()?;
    let tile = r.u32()?;
    let missing = r.seq_u32()?;
    let flat: Vec<f64> = if f64_states {
        r.seq_f64()?
    } else {
        r.seq_f32()?.into_iter().map(f64::from).collect()
    };
    anyhow::ensure!(
        flat.len().is_multiple_of(DIM),
        "states length {} is not a multiple of 8",
        flat.len()
    );
    anyhow::ensure!(
        flat.len() / DIM + missing.len() == count as usize,
        "hit batch: {} states + {} missing != count {count}",
        flat.len() / DIM,
        missing.len()
    );
    let states = flat
        .chunks_exact(DIM)
        .map(|c| std::array::from_fn(|i| c[i]))
        .collect();
    Ok(HitBatch {
        first_point,
        count,
        period,
        tile,
        missing,
        states,
    })
}

/// The start index of each run of a `/points` message: (first run, starts); empty for
/// single-start scans and files written before starts were recorded.
pub fn decode_point_starts(data: &[u8]) -> anyhow::Result<(u64, Vec<u32>)> {
    let mut r = cdr::Reader::new(data)?;
    let first = r.u64()?;
    r.u32()?;
    r.seq_i32()?;
    r.seq_f64()?;
    let starts = if r.remaining() >= 4 {
        r.seq_u32()?
    } else {
        Vec::new()
    };
    Ok((first, starts))
}

/// The start and final state of each run of a `/points` message, from its first run;
/// `None` for files written before states were recorded.
pub struct PointStates {
    pub first: u64,
    pub start: Vec<State<f64>>,
    pub last: Vec<State<f64>>,
}

/// Decode the states of a `/points` message (see [`PointStates`]).
pub fn decode_point_states(data: &[u8]) -> anyhow::Result<Option<PointStates>> {
    let mut r = cdr::Reader::new(data)?;
    let first = r.u64()?;
    r.u32()?;
    r.seq_i32()?;
    r.seq_f64()?;
    if r.remaining() < 4 {
        return Ok(None);
    }
    r.seq_u32()?;
    if r.remaining() < 4 {
        return Ok(None);
    }
    let chunk = |v: Vec<f64>| -> anyhow::Result<Vec<State<f64>>> {
        anyhow::ensure!(
            v.len().is_multiple_of(DIM),
            "/points: {} state numbers",
            v.len()
        );
        Ok(v.chunks(DIM)
            .map(|c| std::array::from_fn(|k| c[k]))
            .collect())
    };
    let start = chunk(r.seq_f64()?)?;
    let last = chunk(r.seq_f64()?)?;
    anyhow::ensure!(
        start.len() == last.len(),
        "/points: {} start states, {} final states",
        start.len(),
        last.len()
    );
    Ok(Some(PointStates { first, start, last }))
}

/// Decode a `/points` message: (first point, tile, period codes).
pub fn decode_points(data: &[u8]) -> anyhow::Result<(u64, u32, Vec<i32>)> {
    let mut r = cdr::Reader::new(data)?;
    Ok((r.u64()?, r.u32()?, r.seq_i32()?))
}

/// What a pass over a file found.
#[derive(Debug, Clone, Default)]
pub struct FileScan {
    pub plan: Option<Plan>,
    pub plan_json: Option<String>,
    pub run: BTreeMap<String, String>,
    /// topic -> (schema name, message encoding, message count)
    pub channels: BTreeMap<String, (String, String, u64)>,
    pub f64_states: bool,
    pub hits: u64,
    pub hit_messages: u64,
    pub chunks: u64,
    pub compressed_bytes: u64,
    pub uncompressed_bytes: u64,
    pub compression: String,
    /// The data section ended cleanly and the footer was read.
    pub complete: bool,
    /// The first error met (corruption or truncation), if any.
    pub error: Option<String>,
}

impl FileScan {
    /// Points the file should hold: its run's (`points`, a scan's or shard's), else its
    /// plan's.
    pub fn expected_points(&self) -> Option<u64> {
        let run = self.run.get("points").and_then(|p| p.parse().ok());
        run.or_else(|| self.plan.as_ref().map(|p| p.n_points()))
    }
}

/// Read every record of an MCAP file in order, checking chunk CRCs (before a chunk's
/// messages are handed out), the data section CRC and the summary CRC. Calls `on_message`
/// for each message of a valid chunk with (topic, schema name, data). Stops at the first
/// error and records it in [`FileScan::error`]; a file that just ends early (no end magic,
/// a killed scan's partial file) is read up to its last complete record and reported as
/// truncated there.
/// The longest record (compressed or not) a file of `len` bytes is read with: a damaged
/// length field must not make the reader allocate terabytes. The largest real record is
/// one hit message of a whole tile (2^24 runs x 64 bytes at most, 1 GiB) or a chunk of
/// 8 MiB; zstd packs these states at most a few times, so 16 times the file (at least
/// 256 MiB) bounds it, under 2 GiB in any case.
fn record_limit(len: usize) -> usize {
    len.saturating_mul(16).clamp(256 << 20, 2 << 30)
}

pub fn scan_file(
    bytes: &[u8],
    mut on_message: impl FnMut(&str, &str, &[u8]) -> anyhow::Result<()>,
) -> FileScan {
    use ::mcap::records::Record;
    use ::mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

    let mut fs = FileScan::default();
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_record_length_limit(record_limit(bytes.len()))
            .with_prevalidate_chunk_crcs(true)
            .with_validate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true),
    );
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    let mut channels: BTreeMap<u16, (String, String)> = BTreeMap::new();
    let mut pos = 0usize;
    let mut seen_footer = false;
    while let Some(ev) = reader.next_event() {
        match ev {
            Ok(LinearReadEvent::ReadRequest(n)) => {
                let n = n.min(bytes.len() - pos);
                reader.insert(n).copy_from_slice(&bytes[pos..pos + n]);
                reader.notify_read(n);
                pos += n;
            }
            Ok(LinearReadEvent::Record { data, opcode }) => {
                let rec = match ::mcap::parse_record(opcode, data) {
                    Ok(r) => r,
                    Err(e) => {
                        fs.error = Some(format!("bad record (opcode {opcode:#x}): {e}"));
                        break;
                    }
                };
                match rec {
                    Record::Schema { header, .. } => {
                        schemas.insert(header.id, header.name.clone());
                    }
                    Record::Channel(c) => {
                        let sname = schemas.get(&c.schema_id).cloned().unwrap_or_default();
                        fs.channels.entry(c.topic.clone()).or_insert((
                            sname.clone(),
                            c.message_encoding.clone(),
                            0,
                        ));
                        channels.insert(c.id, (c.topic.clone(), sname));
                    }
                    Record::Message { header, data } => {
                        let Some((topic, sname)) = channels.get(&header.channel_id) else {
                            fs.error =
                                Some(format!("message on unknown channel {}", header.channel_id));
                            break;
                        };
                        if let Some(e) = fs.channels.get_mut(topic) {
                            e.2 += 1;
                        }
                        if topic == HITS_TOPIC {
                            fs.hit_messages += 1;
                            fs.f64_states = sname == HIT_SCHEMA_F64;
                        }
                        if let Err(e) = on_message(topic, sname, &data) {
                            fs.error = Some(format!("message {}: {e:#}", header.sequence));
                            break;
                        }
                    }
                    Record::Metadata(m) => {
                        if m.name == PLAN_METADATA {
                            if let Some(j) = m.metadata.get("plan") {
                                fs.plan = serde_json::from_str(j).ok();
                                fs.plan_json = Some(j.clone());
                            }
                        } else if m.name == RUN_METADATA {
                            fs.run = m.metadata.clone();
                        }
                    }
                    Record::ChunkIndex(ci) => {
                        fs.chunks += 1;
                        fs.compressed_bytes += ci.compressed_size;
                        fs.uncompressed_bytes += ci.uncompressed_size;
                        fs.compression = if ci.compression.is_empty() {
                            "none".into()
                        } else {
                            ci.compression.clone()
                        };
                    }
                    Record::Footer(_) => seen_footer = true,
                    _ => {}
                }
            }
            Err(e) => {
                fs.error = Some(match e {
                    ::mcap::McapError::UnexpectedEof => {
                        "file is truncated (unexpected end of file)".to_string()
                    }
                    e => e.to_string(),
                });
                break;
            }
        }
    }
    fs.complete = seen_footer && fs.error.is_none();
    if !seen_footer && fs.error.is_none() {
        fs.error = Some("file is truncated (no footer)".into());
    }
    fs
}

/// Read a finished or partial file: the [`FileScan`] plus every hit batch and point batch,
/// through callbacks (memory stays bounded by one message).
pub fn read_batches(
    bytes: &[u8],
    mut on_hits: impl FnMut(HitBatch) -> anyhow::Result<()>,
    mut on_points: impl FnMut(u64, Vec<i32>) -> anyhow::Result<()>,
) -> FileScan {
    scan_file(bytes, |topic, schema, data| {
        if topic == HITS_TOPIC {
            on_hits(decode_hits(data, schema == HIT_SCHEMA_F64)?)
        } else if topic == POINTS_TOPIC {
            let (first, _, periods) = decode_points(data)?;
            on_points(first, periods)
        } else {
            Ok(())
        }
    })
}

/// Salvage a damaged or truncated file: copy its plan, and the messages of its complete,
/// CRC-valid chunks, into a new file at `out`. Returns the scan of the damaged file and the
/// number of hit messages kept.
pub fn recover(bytes: &[u8], out: &Path) -> anyhow::Result<(FileScan, u64)> {
    // First pass: find the plan and which schemas were used.
    let first = scan_file(bytes, |_, _, _| Ok(()));
    let plan_json = first
        .plan_json
        .clone()
        .context("no rotorsweep.plan metadata survived: nothing to recover against")?;
    let file = crate::outputs::create_fresh(out)?;
    let mut w = ::mcap::WriteOptions::new().create(BufWriter::new(file))?;
    let f64_states = first.f64_states;
    let hs = w.add_schema(
        if f64_states {
            HIT_SCHEMA_F64
        } else {
            HIT_SCHEMA_F32
        },
        "ros2msg",
        hit_schema_text(f64_states).as_bytes(),
    )?;
    let ps = w.add_schema(POINT_SCHEMA, "ros2msg", POINT_SCHEMA_TEXT.as_bytes())?;
    let hc = w.add_channel(hs, HITS_TOPIC, "cdr", &BTreeMap::new())?;
    let pc = w.add_channel(ps, POINTS_TOPIC, "cdr", &BTreeMap::new())?;
    let mut pm = BTreeMap::new();
    pm.insert("plan".to_string(), plan_json);
    w.write_metadata(&::mcap::records::Metadata {
        name: PLAN_METADATA.into(),
        metadata: pm,
    })?;
    let mut kept = 0u64;
    let mut seq = 0u32;
    let mut write_err: Option<anyhow::Error> = None;
    let periods = first
        .plan
        .as_ref()
        .map(|p| (p.numerics.transient + p.numerics.record) as u64)
        .unwrap_or(1);
    let mut batch = 0u64;
    let scan = scan_file(bytes, |topic, _, data| {
        let (ch, t) = if topic == HITS_TOPIC {
            let b = decode_hits(data, f64_states)?;
            kept += 1;
            (hc, batch * periods + b.period as u64)
        } else if topic == POINTS_TOPIC {
            decode_points(data)?;
            batch += 1;
            (pc, (batch - 1) * periods + periods - 1)
        } else {
            return Ok(());
        };
        seq += 1;
        if let Err(e) = w.write_to_known_channel(
            &::mcap::records::MessageHeader {
                channel_id: ch,
                sequence: seq,
                log_time: t,
                publish_time: t,
            },
            data,
        ) {
            write_err.get_or_insert(e.into());
        }
        Ok(())
    });
    if let Some(e) = write_err {
        return Err(e);
    }
    let mut rm = first.run.clone();
    rm.insert(
        "recovered_from_error".into(),
        scan.error.clone().unwrap_or_else(|| "none".into()),
    );
    w.write_metadata(&::mcap::records::Metadata {
        name: RUN_METADATA.into(),
        metadata: rm,
    })?;
    w.finish()?;
    w.into_inner()
        .into_inner()
        .map_err(|e| e.into_error())?
        .sync_all()?;
    Ok((scan, kept))
}
