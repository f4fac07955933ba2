//! `rotorsweep merge DIR... --out DIR`: shards of one plan into one scan directory.
//!
//! Checks that every shard directory is a finished scan of the same plan with the same engine
//! and precision, that the shard indices are exactly `0..N` once each, then writes the merged
//! `summary.csv`, and for multi-start plans `attractors.csv` and `starts.csv` (shards are
//! contiguous ranges of whole points, all starts of a point in one shard, so their rows
//! concatenate in point order), one `hits.mcap` (every shard's messages in shard order, batch times and tile
//! numbers renumbered as one scan's), `scan.json`, a finished `manifest.json` and the figures.

use std::collections::BTreeMap;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;

use crate::classify::ClassCounts;
use crate::jobs::checkpoint::{Manifest, Shard};
use crate::jobs::hits::scan_file;
use crate::jobs::scandir::{prepare_out_dir, ScanRecord};
use crate::outputs::{self, ATTRACTORS, HITS, SCAN_JSON, STARTS, SUMMARY};
use crate::sink::mcap::{HITS_TOPIC, HIT_SCHEMA_F64, POINTS_TOPIC};
use crate::InputError;

/// Byte offsets of the `tile` field in the CDR messages (after the 4-byte header).
const HIT_TILE_OFFSET: usize = 4 + 8 + 4 + 4;
const POINT_TILE_OFFSET: usize = 4 + 8;

/// Check what a finished shard directory holds beyond what [`crate::jobs::scandir`] verifies:
/// the multi-start tables, and, when the shard recorded hits, a `hits.mcap` that is
/// undamaged and holds every point.
fn check_shard(m: &Manifest, d: &Path) -> Result<(), InputError> {
    let bad = |what: String| InputError::new(format!("{}: {what}", d.display()));
    let plan = &m.plan;
    if plan.multi_start() {
        for name in [ATTRACTORS, STARTS] {
            if !d.join(name).is_file() {
                return Err(bad(format!(
                    "{name} is missing (a multi-start scan writes it)"
                )));
            }
        }
    }
    if !d.join(SCAN_JSON).is_file() {
        return Err(bad("scan.json is missing".into()));
    }
    if m.hits.is_some() {
        let (info, _) =
            crate::jobs::info::file_info(&d.join(HITS)).map_err(|e| bad(format!("{e:#}")))?;
        if !info.complete() {
            return Err(bad(format!(
                "hits.mcap is not whole: {} of {} points{}",
                info.points,
                m.n_points(),
                info.scan
                    .error
                    .map(|e| format!(" ({e})"))
                    .unwrap_or_default()
            )));
        }
    }
    Ok(())
}

/// Merge finished shard directories of one plan into `out` (see the module's checks);
/// returns the files written.
pub fn merge(dirs: &[PathBuf], out: &Path, force: bool) -> anyhow::Result<Vec<PathBuf>> {
    let by_index = load_shards(dirs)?;
    let first = by_index
        .values()
        .next()
        .expect("at least one shard")
        .0
        .clone();
    let inputs: Vec<&Path> = dirs.iter().map(PathBuf::as_path).collect();
    // Merging the same shards again replaces that merge's own output (a re-run job).
    let again = merged_from(out).is_some_and(|from| same_dirs(&from, dirs));
    let _lock = prepare_out_dir(out, force || again, "merge", &inputs)?;
    merge_table(&by_index, out, SUMMARY)?;
    crate::sink::parquet::write_beside(&out.join(SUMMARY))?;
    if first.plan.numerics.floquet {
        crate::jobs::refine::write_bifurcations(&first.plan, out)?;
    }
    if first.plan.multi_start() {
        merge_table(&by_index, out, ATTRACTORS)?;
        merge_table(&by_index, out, STARTS)?;
        // Each shard tracked only its own points' lines: track the whole again.
        crate::jobs::tracks::write_tracks(&first.plan, out)?;
    }
    // hits.mcap: when every shard has one.
    let has_hits = by_index
        .values()
        .all(|(m, d)| m.hits.is_some() && d.join(HITS).exists());
    if has_hits {
        merge_hits(&by_index, &first, out)?;
    }
    write_merged_meta(&by_index, &first, has_hits, out)?;
    let mut written = vec![out.join(SUMMARY)];
    if first.plan.multi_start() {
        written.extend([out.join(ATTRACTORS), out.join(STARTS)]);
    }
    if has_hits || first.plan.axes.len() != 1 {
        written.extend(crate::jobs::plot::plot_dir(out, &Default::default())?);
    }
    Ok(written)
}

/// The shard directories an earlier merge into `out` read, from its `scan.json`.
fn merged_from(out: &Path) -> Option<Vec<PathBuf>> {
    let from = ScanRecord::read(out).ok()?.merged_from?;
    Some(from.into_iter().map(PathBuf::from).collect())
}

/// The same directories, in any order, after resolving links and `..`.
fn same_dirs(a: &[PathBuf], b: &[PathBuf]) -> bool {
    let canon = |v: &[PathBuf]| -> Option<std::collections::BTreeSet<PathBuf>> {
        v.iter().map(|d| d.canonicalize().ok()).collect()
    };
    a.len() == b.len() && canon(a).is_some_and(|x| Some(x) == canon(b))
}

/// The shards by index, each checked ([`check_shard`]) and all of one plan and engine, none
/// missing or given twice.
fn load_shards(dirs: &[PathBuf]) -> anyhow::Result<BTreeMap<u32, (Manifest, &PathBuf)>> {
    if dirs.is_empty() {
        return Err(InputError::new("merge: give the shard directories").into());
    }
    let mut shards: Vec<(Manifest, &PathBuf)> = Vec::new();
    for d in dirs {
        let sd =
            crate::jobs::scandir::ScanDir::open(d, "merge", crate::jobs::scandir::Scope::Shard)?;
        let m = sd.manifest.ok_or_else(|| {
            InputError::new(format!("merge {}: not a shard (no manifest)", d.display()))
        })?;
        check_shard(&m, d)?;
        shards.push((m, d));
    }
    let (first, first_dir) = (shards[0].0.clone(), shards[0].1);
    for (m, d) in &shards {
        if let Some(why) = unlike(m, &first, first_dir) {
            return Err(InputError::new(format!("{}: {why}", d.display())).into());
        }
    }
    let n = first.shard.count;
    let mut by_index: BTreeMap<u32, (Manifest, &PathBuf)> = BTreeMap::new();
    for (m, d) in shards {
        if let Some((_, other)) = by_index.get(&m.shard.index) {
            return Err(InputError::new(format!(
                "shard {} given twice: {} and {}",
                m.shard.index,
                other.display(),
                d.display()
            ))
            .into());
        }
        by_index.insert(m.shard.index, (m, d));
    }
    let missing: Vec<u32> = (0..n).filter(|i| !by_index.contains_key(i)).collect();
    if !missing.is_empty() {
        return Err(InputError::new(format!("shards missing: {missing:?} of 0..{n}")).into());
    }
    Ok(by_index)
}

/// Why shard `m` cannot merge with `first` (of directory `first_dir`): a different plan,
/// engine, hits or shard count; `None` when they are alike.
fn unlike(m: &Manifest, first: &Manifest, first_dir: &Path) -> Option<String> {
    let has = |m: &Manifest| m.hits.is_some();
    if m.plan != first.plan {
        return Some(format!("a different plan from {}", first_dir.display()));
    }
    if (&m.engine, &m.precision) != (&first.engine, &first.precision) {
        return Some(format!(
            "engine {} ({}) differs from {} ({})",
            m.engine, m.precision, first.engine, first.precision
        ));
    }
    if has(m) != has(first) {
        return Some(format!(
            "{} hits, {} {}; merge shards scanned alike (all with hits or all --no-hits)",
            if has(m) { "has" } else { "has no" },
            first_dir.display(),
            if has(first) { "has" } else { "has none" },
        ));
    }
    (m.shard.count != first.shard.count)
        .then(|| format!("one of {} shards, not {}", m.shard.count, first.shard.count))
}

/// A table (`summary.csv`, `attractors.csv`, `starts.csv`): the header once, the shards'
/// rows in shard order (shards are contiguous point ranges).
fn merge_table(
    by_index: &BTreeMap<u32, (Manifest, &PathBuf)>,
    out: &Path,
    name: &str,
) -> anyhow::Result<()> {
    let partial = out.join(outputs::partial(name));
    let mut w = std::io::BufWriter::new(crate::outputs::create_fresh(&partial)?);
    for (k, (_, d)) in by_index.values().enumerate() {
        let text =
            fs::read_to_string(d.join(name)).with_context(|| format!("{}/{name}", d.display()))?;
        let body = match text.split_once('\n') {
            Some((h, b)) if k == 0 => {
                writeln!(w, "{h}")?;
                b
            }
            Some((_, b)) => b,
            None => "",
        };
        w.write_all(body.as_bytes())?;
    }
    w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
    fs::rename(&partial, out.join(name))?;
    Ok(crate::outputs::sync_dir(out)?)
}

/// `scan.json` and a manifest that reads as one finished scan of the whole plan.
fn write_merged_meta(
    by_index: &BTreeMap<u32, (Manifest, &PathBuf)>,
    first: &Manifest,
    has_hits: bool,
    out: &Path,
) -> anyhow::Result<()> {
    // The shards' own records (verified when they were opened) hold their totals.
    let records = by_index
        .values()
        .map(|(_, d)| ScanRecord::read(d))
        .collect::<Result<Vec<_>, _>>()?;
    let mut counts = ClassCounts::default();
    for r in &records {
        counts.merge(&r.counts);
    }
    ScanRecord {
        merged_from: Some(
            by_index
                .values()
                .map(|(_, d)| d.display().to_string())
                .collect(),
        ),
        elapsed_s: Some(records.iter().filter_map(|r| r.elapsed_s).sum()),
        ..ScanRecord::new(&first.plan, records[0].engine.clone(), counts)
    }
    .write(out)?;
    // The merged directory reads as one finished scan of the whole plan.
    let hits = if has_hits { first.hits } else { None };
    let mut man = Manifest::new(
        &first.plan,
        &first.engine,
        &first.precision,
        Shard::WHOLE,
        first.chains_per_tile,
        hits,
    );
    man.complete = man.tiles;
    man.finished = true;
    man.record_files(out)?;
    man.save(out)?;
    Ok(())
}

fn merge_hits(
    by_index: &BTreeMap<u32, (Manifest, &PathBuf)>,
    first: &Manifest,
    out: &Path,
) -> anyhow::Result<()> {
    use crate::engine::EngineInfo;
    let info = EngineInfo {
        name: first.engine.clone(),
        precision: first.precision.clone(),
        adapter: None,
        threads: None,
    };
    let plan = &first.plan;
    let compression = first.hits.unwrap_or_default();
    let mut sink = crate::sink::mcap::McapSink::create(out, plan, &info, compression, None)?;
    sink.set_points(plan.n_points());
    let mut tile_base = 0u32;
    let mut span: Option<(String, String)> = None;
    for (m, d) in by_index.values() {
        let bytes = fs::read(d.join(HITS))?;
        let mut err: Option<anyhow::Error> = None;
        let fs_ = scan_file(&bytes, |topic, schema, data| {
            if topic == HITS_TOPIC {
                anyhow::ensure!(
                    (schema == HIT_SCHEMA_F64) == (first.precision == "f64"),
                    "precision differs"
                );
                let mut v = data.to_vec();
                shift_tile(&mut v, HIT_TILE_OFFSET, tile_base)?;
                let copied = crate::jobs::hits::decode_hits(&v, first.precision == "f64")
                    .and_then(|b| sink.copy_hits(b.period, b.states.len() as u64, &v));
                if let Err(e) = copied {
                    err.get_or_insert(e);
                }
            } else if topic == POINTS_TOPIC {
                let mut v = data.to_vec();
                shift_tile(&mut v, POINT_TILE_OFFSET, tile_base)?;
                let copied =
                    crate::jobs::hits::decode_points(&v).and_then(|_| sink.copy_points(&v));
                if let Err(e) = copied {
                    err.get_or_insert(e);
                }
            }
            Ok(())
        });
        if let Some(e) = err {
            return Err(e);
        }
        if let Some(e) = fs_.error {
            anyhow::bail!("{}/hits.mcap: {e}", d.display());
        }
        if let (Some(a), Some(b)) = (fs_.run.get("start_time"), fs_.run.get("end_time")) {
            span = Some(match span {
                None => (a.clone(), b.clone()),
                Some((s, e)) => (s.min(a.clone()), e.max(b.clone())),
            });
        }
        tile_base += m.tiles;
        sink.sync()?;
    }
    if let Some((start, end)) = span {
        sink.set_run_span(start, end);
    }
    sink.finish()?;
    Ok(())
}

fn shift_tile(v: &mut [u8], off: usize, base: u32) -> anyhow::Result<()> {
    let b = v.get_mut(off..off + 4).context("message too short")?;
    let t = u32::from_le_bytes(b.try_into().unwrap()) + base;
    b.copy_from_slice(&t.to_le_bytes());
    Ok(())
}
