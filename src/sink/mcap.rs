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
//! finished batch (`rotorsweep info --recover` salvages them; reading is
//! [`crate::jobs::hits`]: a sink only writes). It is renamed to `hits.mcap`
//! after [`::mcap::Writer::finish`] succeeded (its `Drop` would discard errors).

use crate::engine::metrics::METRIC_NAMES;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::Serialize;

use super::cdr;
use crate::classify::Class;
use crate::engine::{EngineInfo, PointRun};
use crate::floquet::Floquet;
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

pub fn hit_schema_text(f64_states: bool) -> String {
    format!(
        "{HIT_FIELDS}{} states\n",
        if f64_states { "float64[]" } else { "float32[]" }
    )
}

pub const POINT_SCHEMA_TEXT: &str = "\
# Period class of each point of a batch: p >= 1 period-p, 0 non-synchronous, -1 diverged.
uint64 first_point
uint32 tile
int32[] period
float64[] lyapunov     # largest Lyapunov exponent (1/tau) per point with --lyapunov, else empty (NaN: none)
uint32[] start         # multi-start scans: the start index of each run of the batch, else empty
float64[] start_state  # the state each run started from, 8 numbers per run in state order
float64[] final_state  # the state each run ended in (the last good one if it diverged)
float64[] metrics      # the orbit metrics of each run, 8 per run as summary.csv orders them (NaN: diverged)
float64[] floquet      # with --floquet: each run's 8 Floquet multipliers, largest modulus first, as re, im pairs (16 per run; NaN: not periodic), else empty
";

/// The MCAP library's value for a chunk compression.
fn mcap_compression(c: Compression) -> Option<::mcap::Compression> {
    match c {
        Compression::None => None,
        Compression::Lz4 => Some(::mcap::Compression::Lz4),
        Compression::Zstd => Some(::mcap::Compression::Zstd),
    }
}

/// The complete batches of an earlier partial file, as its messages, for a resumed scan's
/// new file to start with.
#[derive(Debug, Default)]
pub struct Carried {
    pub messages: Vec<CarriedMessage>,
    /// Batches they make up (the new file's batch count starts there).
    pub batches: u64,
    pub hits: u64,
    pub hit_messages: u64,
    pub hit_payload_bytes: u64,
}

/// One message carried over: its channel, its time in the new file and its payload.
#[derive(Debug)]
pub struct CarriedMessage {
    pub hits: bool,
    pub log_time: u64,
    pub data: Vec<u8>,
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
    /// The run's end time when it is not this process's (a merge's is its shards').
    end_time: Option<String>,
    pub stats: McapStats,
}

impl McapSink {
    /// Start `DIR/hits.mcap.partial`. With `carry`, first write the complete batches an
    /// interrupted scan's partial file held (read back by `jobs::hits::carried`): what a
    /// resumed scan keeps.
    pub fn create(
        dir: &Path,
        plan: &Plan,
        engine: &EngineInfo,
        compression: Compression,
        carry: Option<Carried>,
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
            end_time: None,
            stats: McapStats::default(),
        };
        if let Some(carried) = carry {
            sink.carry_over(carried)?;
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

    /// The run's time span when it is not this process's: a merged file's is its shards'
    /// (the earliest start, the latest end), so merging the same shards twice gives the
    /// same bytes.
    pub fn set_run_span(&mut self, start: String, end: String) {
        self.run_meta.insert("start_time".into(), start);
        self.end_time = Some(end);
    }

    /// Write the messages an earlier partial file's complete batches hold ([`Carried`]),
    /// under their times in this file.
    fn carry_over(&mut self, carried: Carried) -> anyhow::Result<()> {
        for m in carried.messages {
            let channel = match m.hits {
                true => self.hits_channel,
                false => self.points_channel,
            };
            self.write(channel, m.log_time, &m.data)?;
        }
        self.stats.hits += carried.hits;
        self.stats.hit_messages += carried.hit_messages;
        self.stats.hit_payload_bytes += carried.hit_payload_bytes;
        self.batches = carried.batches;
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
    /// state (what `inspect --point` reruns it from); `floquet` each run's multipliers
    /// (empty without `--floquet`).
    pub fn write_batch(
        &mut self,
        tile: u32,
        first: u64,
        runs: &[PointRun],
        (classes, floquet): (&[Class], &[Option<Floquet>]),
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
        let metrics = runs.iter().flat_map(|r| match r.metrics {
            Some(m) => m.values(),
            None => [f64::NAN; METRIC_NAMES.len()],
        });
        w.seq_f64(ExactIter::new(metrics, runs.len() * METRIC_NAMES.len()));
        let multipliers = floquet.iter().flat_map(|f| match f {
            Some(f) => f.multipliers.map(|m| [m.re, m.im]),
            None => [[f64::NAN; 2]; DIM],
        });
        w.seq_f64(ExactIter::new(
            multipliers.flatten(),
            floquet.len() * 2 * DIM,
        ));
        self.write(
            self.points_channel,
            self.batches * self.periods + self.periods - 1,
            &w.buf,
        )?;
        self.batches += 1;
        Ok(())
    }

    /// Append an already encoded `/hits` message of another file (read back: it holds
    /// `hits` states of forcing period `period`), at this file's batch time.
    pub fn copy_hits(&mut self, period: u32, hits: u64, data: &[u8]) -> anyhow::Result<()> {
        self.stats.hits += hits;
        self.stats.hit_messages += 1;
        self.stats.hit_payload_bytes += data.len() as u64;
        self.write(
            self.hits_channel,
            self.batches * self.periods + period as u64,
            data,
        )
    }

    /// Append an already encoded `/points` message of another file: it ends a batch.
    pub fn copy_points(&mut self, data: &[u8]) -> anyhow::Result<()> {
        self.write(
            self.points_channel,
            self.batches * self.periods + self.periods - 1,
            data,
        )?;
        self.batches += 1;
        Ok(())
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
        let end = self.end_time.take().unwrap_or_else(now_rfc3339);
        self.run_meta.insert("end_time".into(), end);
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
