//! `hits.mcap` read back (the format: [`crate::sink::mcap`]): [`scan_file`] walks a file
//! once, in order, every chunk's CRC checked and every record's length bounded by the file,
//! [`read_batches`] decodes its `/hits` and `/points` messages batch by batch, and
//! [`recover`] salvages the complete chunks of a damaged or truncated file. Readers of a
//! scan directory (plot, view, inspect, info, reclassify, merge, export) read hits here.

use crate::engine::metrics::{Metrics, METRIC_NAMES};
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;

use anyhow::Context;

use crate::model::{State, DIM};
use crate::plan::Plan;
use crate::sink::cdr;
use crate::sink::mcap::{
    hit_schema_text, Carried, CarriedMessage, HITS_TOPIC, HIT_SCHEMA_F32, HIT_SCHEMA_F64,
    PLAN_METADATA, POINTS_TOPIC, POINT_SCHEMA, POINT_SCHEMA_TEXT, RUN_METADATA,
};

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
    /// Each run's orbit metrics (none where it diverged); empty for files written before
    /// metrics were recorded.
    pub metrics: Vec<Option<Metrics>>,
    /// Each run's 8 Floquet multipliers as (re, im), none where it was not periodic; empty
    /// without `--floquet` (and for files written before multipliers were recorded).
    pub floquet: Vec<Option<[(f64, f64); DIM]>>,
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
    let mut metrics = Vec::new();
    if r.remaining() >= 4 {
        let v = r.seq_f64()?;
        let per = METRIC_NAMES.len();
        anyhow::ensure!(
            v.len() == start.len() * per,
            "/points: {} metric numbers for {} runs",
            v.len(),
            start.len()
        );
        metrics = v
            .chunks(per)
            .map(|c| {
                let m = Metrics::from_values(std::array::from_fn(|k| c[k]));
                (!m.journal_radius_max.is_nan()).then_some(m)
            })
            .collect();
    }
    let mut floquet = Vec::new();
    if r.remaining() >= 4 {
        let v = r.seq_f64()?;
        anyhow::ensure!(
            v.is_empty() || v.len() == start.len() * 2 * DIM,
            "/points: {} multiplier numbers for {} runs",
            v.len(),
            start.len()
        );
        floquet = v
            .chunks(2 * DIM)
            .map(|c| (!c[0].is_nan()).then(|| std::array::from_fn(|k| (c[2 * k], c[2 * k + 1]))))
            .collect();
    }
    Ok(Some(PointStates {
        first,
        start,
        last,
        metrics,
        floquet,
    }))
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

/// The longest record (compressed or not) a file of `len` bytes is read with: a damaged
/// length field must not make the reader allocate terabytes. The largest real record is
/// one hit message of a whole tile (2^24 runs x 64 bytes at most, 1 GiB) or a chunk of
/// 8 MiB; zstd packs these states at most a few times, so 16 times the file (at least
/// 256 MiB) bounds it, under 2 GiB in any case.
fn record_limit(len: usize) -> usize {
    len.saturating_mul(16).clamp(256 << 20, 2 << 30)
}

/// Read every record of an MCAP file in order, checking chunk CRCs (before a chunk's
/// messages are handed out), the data section CRC and the summary CRC. Calls `on_message`
/// for each message of a valid chunk with (topic, schema name, data). Stops at the first
/// error and records it in [`FileScan::error`]; a file that just ends early (no end magic,
/// a killed scan's partial file) is read up to its last complete record and reported as
/// truncated there.
pub fn scan_file(
    bytes: &[u8],
    mut on_message: impl FnMut(&str, &str, &[u8]) -> anyhow::Result<()>,
) -> FileScan {
    use ::mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_record_length_limit(record_limit(bytes.len()))
            .with_prevalidate_chunk_crcs(true)
            .with_validate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true),
    );
    let mut records = Records::default();
    let mut pos = 0usize;
    while let Some(ev) = reader.next_event() {
        let step = match ev {
            Ok(LinearReadEvent::ReadRequest(n)) => {
                let n = n.min(bytes.len() - pos);
                reader.insert(n).copy_from_slice(&bytes[pos..pos + n]);
                reader.notify_read(n);
                pos += n;
                Ok(())
            }
            Ok(LinearReadEvent::Record { data, opcode }) => {
                match ::mcap::parse_record(opcode, data) {
                    Ok(rec) => records.take(rec, &mut on_message),
                    Err(e) => Err(format!("bad record (opcode {opcode:#x}): {e}")),
                }
            }
            Err(::mcap::McapError::UnexpectedEof) => {
                Err("file is truncated (unexpected end of file)".to_string())
            }
            Err(e) => Err(e.to_string()),
        };
        if let Err(e) = step {
            records.scan.error = Some(e);
            break;
        }
    }
    let mut fs = records.scan;
    fs.complete = records.footer && fs.error.is_none();
    if !records.footer && fs.error.is_none() {
        fs.error = Some("file is truncated (no footer)".into());
    }
    fs
}

/// What [`scan_file`] has learnt from the records read so far: the report, and the schemas
/// and channels that later messages name.
#[derive(Default)]
struct Records {
    scan: FileScan,
    schemas: BTreeMap<u16, String>,
    /// Channel id: (topic, schema name).
    channels: BTreeMap<u16, (String, String)>,
    footer: bool,
}

impl Records {
    /// Take in one record; a message goes to `on_message`. An error ends the read.
    fn take(
        &mut self,
        rec: ::mcap::records::Record,
        on_message: &mut impl FnMut(&str, &str, &[u8]) -> anyhow::Result<()>,
    ) -> Result<(), String> {
        use ::mcap::records::Record;
        let fs = &mut self.scan;
        match rec {
            Record::Schema { header, .. } => {
                self.schemas.insert(header.id, header.name.clone());
            }
            Record::Channel(c) => {
                let sname = self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                let entry = (sname.clone(), c.message_encoding.clone(), 0);
                fs.channels.entry(c.topic.clone()).or_insert(entry);
                self.channels.insert(c.id, (c.topic.clone(), sname));
            }
            Record::Message { header, data } => {
                let Some((topic, sname)) = self.channels.get(&header.channel_id) else {
                    return Err(format!("message on unknown channel {}", header.channel_id));
                };
                if let Some(e) = fs.channels.get_mut(topic) {
                    e.2 += 1;
                }
                if topic == HITS_TOPIC {
                    fs.hit_messages += 1;
                    fs.f64_states = sname == HIT_SCHEMA_F64;
                }
                on_message(topic, sname, &data)
                    .map_err(|e| format!("message {}: {e:#}", header.sequence))?;
            }
            Record::Metadata(m) if m.name == PLAN_METADATA => {
                if let Some(j) = m.metadata.get("plan") {
                    fs.plan = serde_json::from_str(j).ok();
                    fs.plan_json = Some(j.clone());
                }
            }
            Record::Metadata(m) if m.name == RUN_METADATA => fs.run = m.metadata.clone(),
            Record::ChunkIndex(ci) => {
                fs.chunks += 1;
                fs.compressed_bytes += ci.compressed_size;
                fs.uncompressed_bytes += ci.uncompressed_size;
                fs.compression = match ci.compression.is_empty() {
                    true => "none".into(),
                    false => ci.compression.clone(),
                };
            }
            Record::Footer(_) => self.footer = true,
            _ => {}
        }
        Ok(())
    }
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

/// The salvage file's head, as a scan writes its own: the two schemas and channels (hits of
/// `f64_states` or f32) and the plan's metadata. Returns the writer and the hits' and
/// points' channel ids.
fn salvage_writer(
    out: &Path,
    plan_json: String,
    f64_states: bool,
) -> anyhow::Result<(::mcap::Writer<BufWriter<std::fs::File>>, u16, u16)> {
    let file = crate::outputs::create_fresh(out)?;
    let mut w = ::mcap::WriteOptions::new().create(BufWriter::new(file))?;
    let hit_schema = match f64_states {
        true => HIT_SCHEMA_F64,
        false => HIT_SCHEMA_F32,
    };
    let text = hit_schema_text(f64_states);
    let hs = w.add_schema(hit_schema, "ros2msg", text.as_bytes())?;
    let ps = w.add_schema(POINT_SCHEMA, "ros2msg", POINT_SCHEMA_TEXT.as_bytes())?;
    let hc = w.add_channel(hs, HITS_TOPIC, "cdr", &BTreeMap::new())?;
    let pc = w.add_channel(ps, POINTS_TOPIC, "cdr", &BTreeMap::new())?;
    w.write_metadata(&::mcap::records::Metadata {
        name: PLAN_METADATA.into(),
        metadata: BTreeMap::from([("plan".to_string(), plan_json)]),
    })?;
    Ok((w, hc, pc))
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
    let f64_states = first.f64_states;
    let (mut w, hc, pc) = salvage_writer(out, plan_json, f64_states)?;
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

/// The complete batches of tiles `0..tiles` in `bytes` (an interrupted scan's partial file),
/// as the messages a resumed scan's new file starts with, their times renumbered for it
/// (`periods` a batch): what `--resume` keeps. Fails if one of those tiles is not complete,
/// or the file's precision is not `f64_states`'s.
pub fn carried(
    bytes: &[u8],
    tiles: u32,
    f64_states: bool,
    periods: u64,
) -> anyhow::Result<Carried> {
    let mut pending: Vec<Vec<u8>> = Vec::new();
    let mut complete_tiles = std::collections::BTreeSet::new();
    let mut msgs: Vec<CarriedMessage> = Vec::new();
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
                msgs.push(CarriedMessage {
                    hits: true,
                    log_time: b.period as u64,
                    data: Vec::new(),
                });
            }
        } else if topic == POINTS_TOPIC {
            let (_, tile, _) = decode_points(data)?;
            if tile < tiles {
                // The batch is complete: its hits are final.
                let hits = std::mem::take(&mut pending);
                let first = msgs.len() - hits.len();
                for (k, h) in hits.into_iter().enumerate() {
                    msgs[first + k].data = h;
                    msgs[first + k].log_time += batch * periods;
                }
                msgs.push(CarriedMessage {
                    hits: false,
                    log_time: batch * periods + periods - 1,
                    data: data.to_vec(),
                });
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
    let mut out = Carried {
        batches: batch,
        ..Carried::default()
    };
    for m in msgs.into_iter().filter(|m| !m.data.is_empty()) {
        if m.hits {
            out.hits += decode_hits(&m.data, f64_states)?.states.len() as u64;
            out.hit_messages += 1;
            out.hit_payload_bytes += m.data.len() as u64;
        }
        out.messages.push(m);
    }
    Ok(out)
}

/// Every row's final state of a single-start plan (point-major, forward before backward, as
/// `summary.csv`: one run a row), from `dir`'s `hits.mcap` (none without one).
pub fn row_final_states(plan: &Plan, dir: &Path) -> anyhow::Result<Option<Vec<State<f64>>>> {
    let path = dir.join(crate::outputs::HITS);
    let Ok(bytes) = std::fs::read(&path) else {
        return Ok(None);
    };
    let mut finals = vec![plan.initial; plan.n_runs() as usize];
    let scan = scan_file(&bytes, |topic, _, data| {
        if topic != POINTS_TOPIC {
            return Ok(());
        }
        if let Some(s) = decode_point_states(data)? {
            for (k, last) in s.last.into_iter().enumerate() {
                let r = s.first + k as u64;
                anyhow::ensure!(r < plan.n_runs(), "/points: run {r} past the plan's runs");
                let rp = plan.run_point(r);
                finals[row(plan, rp.point, rp.backward)] = last;
            }
        }
        Ok(())
    });
    if let Some(e) = scan.error {
        anyhow::bail!("{}: {e}", path.display());
    }
    Ok(Some(finals))
}

/// The row of `point`'s run in direction `backward` (single-start plans).
pub fn row(plan: &Plan, point: u64, backward: bool) -> usize {
    (point * plan.directions() as u64 + backward as u64) as usize
}
