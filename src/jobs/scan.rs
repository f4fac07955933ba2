//! Running a plan: tiles through an engine, classification, `summary.csv` and `scan.json`,
//! with checkpoints ([`crate::jobs::checkpoint`]) so an interrupted scan resumes where it stopped.
//!
//! The output directory is checked before any work starts (an existing non-empty directory
//! needs `--force`). Each tile's rows are written durably to its own file under `tiles/`;
//! when the whole plan is done they are assembled into `summary.csv.partial`, which is
//! fsync'd and renamed to `summary.csv`, and then `scan.json` is written; so a directory
//! holding `summary.csv` holds a finished scan. Every tile's hits also go to `hits.mcap`
//! ([`crate::sink::mcap`]), renamed from `hits.mcap.partial` the same way.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use serde::Serialize;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use crate::classify::{ClassCounts, Window};
use crate::engine::run::{lane_steps, next_start, Stop, Stopped};
use crate::engine::{Engine, EngineInfo, PointRun};
use crate::jobs::checkpoint::{
    decode_states, encode_states, sync_dir, tile_csv, tile_state, tile_table, write_durable,
    Manifest, Shard, TileClasses, TileFiles,
};
use crate::jobs::progress::{Progress, ProgressMode};
use crate::jobs::scandir::ScanRecord;
use crate::model::State;
use crate::outcome::TileOutcome;
use crate::outputs::{self, Compression, ATTRACTORS, HITS, STARTS, SUMMARY, TILES};
use crate::plan::{Plan, Tile};
use crate::sink::csv::{attractors_header, starts_header, summary_header, tile_tables};
use crate::sink::mcap::{McapSink, McapStats};
use crate::InputError;

/// What a finished scan reports.
#[derive(Debug, Clone, Serialize)]
pub struct ScanReport {
    pub points: u64,
    /// `summary.csv` rows: points times directions.
    pub rows: u64,
    /// Runs integrated: rows times starts.
    pub runs: u64,
    /// `--continuation both`: where the two directions disagree.
    pub hysteresis: Option<Vec<Window>>,
    /// Multi-start plans: attractors and families per point.
    pub census: Option<crate::jobs::census::Census>,
    /// `--continuation both` with hits: where the directions end on different cycles of one
    /// class, and whether one is an image of the other.
    pub branches: Option<Vec<crate::jobs::branches::BranchWindow>>,
    /// RK4 steps times lanes the plan needed (for rk45: the fixed-step equivalent).
    pub lane_steps: u64,
    pub counts: ClassCounts,
    pub elapsed_s: f64,
    /// Seconds spent classifying and writing outputs (not integrating).
    pub sink_s: f64,
    pub mcap: Option<McapStats>,
    pub engine: EngineInfo,
    pub out: PathBuf,
    /// Tiles this invocation computed, of all the scan's tiles.
    pub tiles_run: u32,
    pub tiles: u32,
}

/// Most bytes of section hits one tile may hold in memory: a discrete GPU's default tile of
/// 2^20 points at the default 128 hits (a 1024 x 1024 map in one tile).
pub const MAX_TILE_HIT_BYTES: u64 = 8 << 30;

/// Most bytes of section hits the tiles in flight may hold together by default (a tile's
/// runs are held until all of it is complete).
pub const MAX_HELD_HIT_BYTES: u64 = 16 << 30;

/// Check that a tile of `lanes` chains of `plan`'s shard fits in memory: its points'
/// recorded hits, 64 bytes each, are held until the tile is written.
pub fn check_tile_memory(plan: &Plan, shard: Shard, lanes: u64) -> Result<(), InputError> {
    let m = Manifest::new(plan, "", "", shard, lanes, None);
    let runs = m.tile(0).n_runs();
    let bytes = runs as u128 * plan.numerics.record as u128 * 64;
    if bytes > MAX_TILE_HIT_BYTES as u128 {
        return Err(InputError::new(format!(
            "--record = {}: a tile of {runs} runs would hold {:.1} GiB of section hits; at \
             most {} GiB allowed (lower --record, or --tile)",
            plan.numerics.record,
            bytes as f64 / (1u64 << 30) as f64,
            MAX_TILE_HIT_BYTES >> 30
        )));
    }
    Ok(())
}

/// How long a tile should take by default: long enough to keep the engine busy and the
/// per-tile costs (files, fsyncs, a figure of progress) small, short enough that a
/// checkpoint and a progress line come every half minute.
pub const TILE_SECONDS: f64 = 30.0;

/// Chains per tile for `engine` on `plan` by default: [`TILE_SECONDS`] of work at the
/// engine's [`Engine::rate_hint`], at most its [`Engine::preferred_lanes`] (its occupancy
/// bound) and what [`MAX_TILE_HIT_BYTES`] holds, at least the starts of one point.
pub fn default_tile_chains(plan: &Plan, engine: &dyn Engine) -> u64 {
    let gpu = engine.info().name == "gpu";
    let mut rate = engine.rate_hint();
    if plan.numerics.lyapunov {
        rate /= crate::engine::rate_factor_lyapunov(gpu);
    }
    let per_chain = chain_lane_steps(plan);
    let by_time = (TILE_SECONDS * rate / per_chain.max(1.0)) as u64;
    let hit_bytes = plan.numerics.record as u64 * 64 * (plan.n_runs() / plan.n_chains().max(1));
    let by_memory = MAX_TILE_HIT_BYTES / hit_bytes.max(1);
    by_time.min(by_memory).clamp(
        plan.n_starts(),
        engine.preferred_lanes().max(plan.n_starts()),
    )
}

/// Mean RK4 lane-steps of one chain of `plan` (N over the omega axis's values or a point
/// list's, or the fixed omega).
fn chain_lane_steps(plan: &Plan) -> f64 {
    let n_of = |omega: f64| {
        crate::integrate::rk4::steps_per_period(
            std::f64::consts::TAU / omega,
            plan.numerics.max_step,
        ) as f64
    };
    let listed = plan.points.as_ref().and_then(|p| {
        let c = p.names.iter().position(|n| n == "omega")?;
        let step = (p.rows.len() / 64).max(1);
        let picks: Vec<f64> = p.rows.iter().step_by(step).map(|r| n_of(r[c])).collect();
        Some(picks.iter().sum::<f64>() / picks.len() as f64)
    });
    let mean_n = match plan.axes.iter().find(|a| a.name == "omega") {
        _ if listed.is_some() => listed.unwrap_or_default(),
        Some(a) => {
            let k = a.count.min(64);
            let picks = (0..k).map(|i| a.value(i * (a.count - 1) / (k - 1).max(1)));
            picks.map(n_of).sum::<f64>() / k as f64
        }
        None => n_of(plan.params.omega),
    };
    let periods = (plan.numerics.transient + plan.numerics.record) as f64;
    mean_n * periods * plan.chain_len() as f64
}

/// How a scan runs besides its plan.
#[derive(Debug, Clone)]
pub struct ScanOptions {
    /// Stream every hit to `hits.mcap`; `None` writes no MCAP file.
    pub mcap: Option<Compression>,
    /// Chains per tile (default: the engine's preference).
    pub lanes: Option<u64>,
    pub shard: Shard,
    /// Continue the scan in the output directory from its manifest.
    pub resume: bool,
    /// Progress display.
    pub progress: ProgressMode,
    /// Set by a signal handler: stop at the next tile boundary.
    pub stop: Option<Arc<AtomicBool>>,
    /// Stop (as if signalled) once this many tiles are complete: a failpoint for tests.
    pub stop_after: Option<u32>,
    /// Fresh tiles the engine may run at once (default: its choice).
    pub tiles_in_flight: Option<usize>,
}

impl Default for ScanOptions {
    fn default() -> Self {
        ScanOptions {
            mcap: Some(Compression::Zstd),
            lanes: None,
            shard: Shard::WHOLE,
            resume: false,
            progress: ProgressMode::Quiet,
            stop: None,
            stop_after: None,
            tiles_in_flight: None,
        }
    }
}

/// How a scan ended.
#[derive(Debug)]
pub enum ScanOutcome {
    Finished(Box<ScanReport>),
    /// Stopped by a signal at a tile boundary; the directory is resumable.
    Interrupted {
        complete: u32,
        tiles: u32,
    },
}

/// Write `summary.csv` (and for multi-start plans `attractors.csv` and `starts.csv`) from
/// the tile files, rows in point order.
fn assemble_tables(dir: &Path, m: &Manifest) -> anyhow::Result<()> {
    assemble(dir, m, SUMMARY, summary_header(&m.plan), |t| {
        tile_csv(dir, t)
    })?;
    if m.plan.multi_start() {
        for (name, header) in [
            (ATTRACTORS, attractors_header(&m.plan)),
            (STARTS, starts_header(&m.plan)),
        ] {
            assemble(dir, m, name, header, |t| tile_table(dir, t, name))?;
        }
    }
    Ok(())
}

/// Write `name` from its tile files: the header, then each block's rows by point (stable,
/// so a point's directions and starts keep their order).
fn assemble(
    dir: &Path,
    m: &Manifest,
    name: &str,
    header: Vec<String>,
    tile_file: impl Fn(u32) -> PathBuf,
) -> anyhow::Result<()> {
    let partial = dir.join(outputs::partial(name));
    let mut out = std::io::BufWriter::new(outputs::create_fresh(&partial)?);
    let mut h = ::csv::Writer::from_writer(Vec::new());
    h.write_record(header)?;
    out.write_all(&h.into_inner().map_err(|e| anyhow::anyhow!("{e}"))?)?;
    let segs = m.segments();
    for block in 0..m.tiles / segs {
        // A block's tiles hold its chains' points; segments and backward sweeps interleave
        // them, so sort.
        let mut rows: Vec<(u64, Vec<u8>)> = Vec::new();
        for s in 0..segs {
            let t = block * segs + s;
            let bytes = fs::read(tile_file(t)).with_context(|| format!("reading tile {t}"))?;
            for line in bytes.split_inclusive(|&b| b == b'\n') {
                let idx = line.split(|&b| b == b',').next().unwrap_or_default();
                let idx: u64 = std::str::from_utf8(idx)?
                    .parse()
                    .with_context(|| format!("tile {t}: bad row"))?;
                rows.push((idx, line.to_vec()));
            }
        }
        if segs > 1 || m.plan.directions() > 1 {
            rows.sort_by_key(|r| r.0);
        }
        for (_, line) in rows {
            out.write_all(&line)?;
        }
    }
    let f = out.into_inner().map_err(|e| e.into_error())?;
    f.sync_all()?;
    drop(f);
    fs::rename(&partial, dir.join(name))?;
    Ok(sync_dir(dir)?)
}

/// The state each run of a tile started from, in [`Plan::tile_runs`] order: its chain's
/// start at the segment's first position, else where the run before it left off
/// ([`next_start`]), exactly as the engines start them.
fn run_starts(
    plan: &Plan,
    tile: &Tile,
    starts: &[State<f64>],
    runs: &[crate::engine::PointRun],
) -> Vec<State<f64>> {
    let seg = (tile.positions.end - tile.positions.start) as usize;
    (0..runs.len())
        .map(|k| match k % seg {
            0 => starts[k / seg],
            _ => next_start(plan, tile.chains.start + (k / seg) as u64, &runs[k - 1]),
        })
        .collect()
}

/// Contiguous runs of a tile, as (offset into the tile's runs, first run, count): the
/// batches of `hits.mcap`.
fn batches(plan: &Plan, tile: &Tile) -> Vec<(usize, u64, usize)> {
    let seg = (tile.positions.end - tile.positions.start) as usize;
    if seg as u64 == plan.chain_len() {
        vec![(0, plan.run_of(tile.chains.start, 0), tile.n_runs() as usize)]
    } else {
        tile.chains
            .clone()
            .enumerate()
            .map(|(k, c)| (k * seg, plan.run_of(c, tile.positions.start), seg))
            .collect()
    }
}

/// Run (or resume) a validated plan through an engine into `out`, which
/// [`crate::jobs::scandir::prepare_out_dir`] prepared (or which holds the scan to resume).
pub fn run_scan(
    plan: &Plan,
    engine: &mut dyn Engine,
    out: &Path,
    opts: &ScanOptions,
) -> anyhow::Result<ScanOutcome> {
    let t0 = Instant::now();
    let engine_info = engine.info();
    let mut manifest = open_manifest(plan, engine, out, opts)?;
    let plan = &manifest.plan.clone();
    let mut mcap = open_hits(out, plan, &engine_info, &manifest)?;
    // The engines count finished points on it (progress inside a tile) and answer its flag.
    let stop = Stop::new(opts.stop.clone().unwrap_or_default());
    let counts = (manifest.n_runs(), completed_runs(&manifest));
    let mut progress = Progress::new(opts.progress, counts, stop.points_done());
    let mut run = TileRun {
        out,
        plan,
        engine_info: &engine_info,
        lane_steps: 0,
        sink_s: 0.0,
        carried: None,
        last_tile: t0,
    };
    engine.set_stop(stop);
    let first_tile = manifest.complete;
    let in_flight = tiles_in_flight(plan, engine, &manifest, opts);
    while manifest.complete < manifest.tiles {
        let t = manifest.complete;
        let signalled = opts.stop.as_ref().is_some_and(|s| s.load(Ordering::SeqCst));
        // Stopped inside a tile: nothing of it was written; the finished tiles stand.
        let stopped = signalled
            || opts.stop_after.is_some_and(|n| t >= n)
            || !run.tiles(
                engine,
                &mut manifest,
                in_flight,
                mcap.as_mut(),
                &mut progress,
            )?;
        if stopped {
            progress.finish();
            if let Some(m) = mcap {
                m.close_partial()?;
            }
            return Ok(ScanOutcome::Interrupted {
                complete: manifest.complete,
                tiles: manifest.tiles,
            });
        }
    }
    progress.finish();
    let ts = Instant::now();
    assemble_tables(out, &manifest)?;
    crate::jobs::tracks::write_tracks(plan, out)?;
    crate::sink::parquet::write_beside(&out.join(SUMMARY))?;
    let mcap_stats = mcap.map(|m| m.finish()).transpose()?;
    // After hits.mcap is complete: `--refine` starts from the states it records.
    if plan.numerics.floquet {
        crate::jobs::refine::write_bifurcations(plan, out)?;
    }
    let sink_s = run.sink_s + ts.elapsed().as_secs_f64();
    // A resumed scan's figures count the earlier runs' tiles too.
    let (prior_steps, prior_s) = manifest.work_before(first_tile);
    let (counts, hysteresis) = manifest.take_classes()?;
    let census = match plan.multi_start() {
        true => {
            let axes: Vec<String> = plan.axes.iter().map(|a| a.name.clone()).collect();
            crate::jobs::census::of(out, &axes)?
        }
        false => None,
    };
    let branches = match mcap_stats.is_some() {
        true => crate::jobs::branches::of(plan, out)?,
        false => None,
    };
    let report = ScanReport {
        census,
        branches,
        points: manifest.n_points(),
        rows: manifest.n_rows(),
        runs: manifest.n_runs(),
        hysteresis,
        lane_steps: prior_steps + run.lane_steps,
        counts,
        elapsed_s: prior_s + t0.elapsed().as_secs_f64(),
        sink_s,
        mcap: mcap_stats,
        engine: engine_info,
        out: out.to_path_buf(),
        tiles_run: manifest.tiles - first_tile,
        tiles: manifest.tiles,
    };
    finish(out, plan, &mut manifest, &report)?;
    Ok(ScanOutcome::Finished(Box::new(report)))
}

/// The manifest to run under: the directory's own on resume (refused when already
/// complete), else a new one laid out for the engine and saved.
fn open_manifest(
    plan: &Plan,
    engine: &dyn Engine,
    out: &Path,
    opts: &ScanOptions,
) -> anyhow::Result<Manifest> {
    let m = if opts.resume {
        let mut m = Manifest::load(out)?;
        if m.finished {
            // A kill after the finished manifest, before its last step: finish that step.
            outputs::clear_tiles(out).ok();
            return Err(InputError::new(format!(
                "--resume {}: this scan is already complete",
                out.display()
            ))
            .into());
        }
        if let Some((t, why)) = m.first_bad_tile(out) {
            crate::notice(format_args!(
                "tile {t} of {}: {why}; redoing tiles {t}..{}",
                out.display(),
                m.tiles
            ));
            m.complete = t;
            m.tile_files.truncate(t as usize);
            m.save(out)?;
        }
        m
    } else {
        let info = engine.info();
        let lanes = opts
            .lanes
            .unwrap_or_else(|| default_tile_chains(plan, engine));
        let m = Manifest::new(
            plan,
            &info.name,
            &info.precision,
            opts.shard,
            lanes,
            opts.mcap,
        );
        outputs::real_dir(&out.join(TILES))?;
        m.save(out)?;
        m
    };
    outputs::real_dir(&out.join(TILES))?;
    Ok(m)
}

/// The hits sink, when the scan writes one: a new file, or on resume a new file that
/// carries the complete tiles' batches of the interrupted one.
fn open_hits(
    out: &Path,
    plan: &Plan,
    engine_info: &EngineInfo,
    manifest: &Manifest,
) -> anyhow::Result<Option<McapSink>> {
    let Some(c) = manifest.hits else {
        return Ok(None);
    };
    let first_tile = manifest.complete;
    if first_tile == 0 {
        let mut sink = McapSink::create(out, plan, engine_info, c, None)?;
        sink.set_points(manifest.n_runs());
        return Ok(Some(sink));
    }
    let partial = out.join(outputs::partial(HITS));
    let finished = out.join(HITS);
    // Every tile done but the scan not finished: the hits may already be final-named.
    let from = if !partial.exists() && first_tile == manifest.tiles && finished.exists() {
        finished
    } else {
        partial
    };
    let bytes = fs::read(&from).map_err(|e| {
        InputError::new(format!(
            "{}: {e}; the hits of the finished tiles are gone (start again with --force)",
            from.display()
        ))
    })?;
    let f64_states = engine_info.precision == "f64";
    let periods = (plan.numerics.transient + plan.numerics.record) as u64;
    let carried = crate::jobs::hits::carried(&bytes, first_tile, f64_states, periods)?;
    let mut sink = McapSink::create(out, plan, engine_info, c, Some(carried))?;
    sink.set_points(manifest.n_runs());
    Ok(Some(sink))
}

/// What runs the tiles of one invocation carry from tile to tile.
struct TileRun<'a> {
    out: &'a Path,
    plan: &'a Plan,
    engine_info: &'a EngineInfo,
    lane_steps: u64,
    /// Seconds spent classifying and writing outputs.
    sink_s: f64,
    /// The last tile's carried continuation states, to spare a read of its state file.
    carried: Option<(u32, Vec<State<f64>>)>,
    /// When the last tile was written (or the run started): a tile's time is from then.
    last_tile: Instant,
}

impl TileRun<'_> {
    /// Integrate the next tiles of `manifest` (one, or up to `in_flight` fresh ones that
    /// the engine runs together, never past `--stop-after`'s failpoint) and make each
    /// durable, recorded in the manifest as it completes. False when a stop ended it: the
    /// tiles completed before stand.
    fn tiles(
        &mut self,
        engine: &mut dyn Engine,
        manifest: &mut Manifest,
        (in_flight, stop_after): (usize, Option<u32>),
        mut mcap: Option<&mut McapSink>,
        progress: &mut Progress,
    ) -> anyhow::Result<bool> {
        let t = manifest.complete;
        let fresh = |i: u32| manifest.tile(i).positions.start == 0;
        let end = stop_after.unwrap_or(u32::MAX).min(manifest.tiles);
        let mut k = 1;
        while k < in_flight as u32 && t + k < end && fresh(t) && fresh(t + k) {
            k += 1;
        }
        let tiles = (t..t + k)
            .map(|i| {
                let tile = manifest.tile(i);
                Ok((tile.clone(), self.starts(i, &tile)?))
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        let name = self.engine_info.name.clone();
        let mut kept = None;
        let floquet = self.plan.numerics.floquet;
        let r = engine.run_tiles(self.plan, &tiles, &mut |i, runs| match floquet {
            // The device's monodromies need the engine, which is busy until it returns:
            // with `--floquet` one tile at a time (`tiles_in_flight`), kept until then.
            true => {
                kept = Some(runs);
                Ok(())
            }
            false => {
                let held = (&mut *manifest, mcap.as_deref_mut(), &mut *progress);
                self.finish_tile(None, (t + i as u32, &tiles[i]), &runs, held)
            }
        });
        if let Some(runs) = kept {
            let held = (manifest, mcap, &mut *progress);
            self.finish_tile(Some(engine), (t, &tiles[0]), &runs, held)?;
        }
        match r {
            Err(e) if e.downcast_ref::<Stopped>().is_some() => Ok(false),
            r => r
                .with_context(|| {
                    let c = &tiles[0].0.chains;
                    format!(
                        "engine {name} on tiles {t}..{} (chains {}..{})",
                        t + k,
                        c.start,
                        c.end
                    )
                })
                .map(|_| true),
        }
    }

    /// Tile `t`'s runs made durable ([`TileRun::write`], `--floquet`'s monodromies on
    /// `engine`'s device where given) and recorded in the manifest.
    fn finish_tile(
        &mut self,
        engine: Option<&mut dyn Engine>,
        (t, (tile, starts)): (u32, &(Tile, Vec<State<f64>>)),
        runs: &[PointRun],
        (manifest, mcap, progress): (&mut Manifest, Option<&mut McapSink>, &mut Progress),
    ) -> anyhow::Result<()> {
        let files = self.write(engine, (t, tile, starts), runs, mcap)?;
        manifest.tile_files.push(files);
        manifest.complete = t + 1;
        manifest.save(self.out)?;
        progress.advance(tile.n_runs(), self.lane_steps);
        Ok(())
    }

    /// Make tile `t`'s runs durable: its rows, its carried states and its hits. Returns the
    /// record of its files for the manifest.
    fn write(
        &mut self,
        engine: Option<&mut dyn Engine>,
        (t, tile, starts): (u32, &Tile, &[State<f64>]),
        runs: &[PointRun],
        mcap: Option<&mut McapSink>,
    ) -> anyhow::Result<TileFiles> {
        let (plan, out) = (self.plan, self.out);
        anyhow::ensure!(
            runs.len() as u64 == tile.n_runs(),
            "engine returned {} runs for {} in tile {t}",
            runs.len(),
            tile.n_runs()
        );
        let ts = Instant::now();
        let outcome = TileOutcome::on(engine, plan, tile, runs)?;
        let tile_steps: u64 = plan
            .tile_runs(tile)
            .zip(runs)
            .map(|(idx, run)| lane_steps(plan, idx, run))
            .sum();
        self.lane_steps += tile_steps;
        let tables = tile_tables(plan, &outcome)?;
        write_durable(&tile_csv(out, t), &tables.summary)?;
        if plan.multi_start() {
            write_durable(&tile_table(out, t, ATTRACTORS), &tables.attractors)?;
            write_durable(&tile_table(out, t, STARTS), &tables.starts)?;
        }
        let mut state = None;
        if tile.positions.end < plan.chain_len() as u32 {
            let seg = (tile.positions.end - tile.positions.start) as usize;
            let n_chains = (tile.chains.end - tile.chains.start) as usize;
            let next: Vec<State<f64>> = (0..n_chains)
                .map(|c| next_start(plan, tile.chains.start + c as u64, &runs[c * seg + seg - 1]))
                .collect();
            let bytes = encode_states(&next);
            write_durable(&tile_state(out, t), &bytes)?;
            state = Some(bytes);
            self.carried = Some((t, next));
        }
        if let Some(m) = mcap {
            self.write_hits(m, t, tile, (starts, runs), &outcome)?;
        }
        self.sink_s += ts.elapsed().as_secs_f64();
        let work = (tile_steps, self.last_tile.elapsed().as_secs_f64());
        self.last_tile = Instant::now();
        let files = TileFiles::of(&tables.summary, state.as_deref())
            .with_classes(TileClasses::of(plan, &outcome, work));
        Ok(match plan.multi_start() {
            true => files.with_tables(&tables.attractors, &tables.starts),
            false => files,
        })
    }

    /// Tile `t`'s batches of `hits.mcap`, synced.
    fn write_hits(
        &self,
        m: &mut McapSink,
        t: u32,
        tile: &Tile,
        (starts, runs): (&[State<f64>], &[PointRun]),
        outcome: &TileOutcome,
    ) -> anyhow::Result<()> {
        let plan = self.plan;
        let begin = run_starts(plan, tile, starts, runs);
        for (off, first, count) in batches(plan, tile) {
            let r = off..off + count;
            let starts: Vec<u32> = match plan.multi_start() {
                true => (first..first + count as u64)
                    .map(|i| plan.run_point(i).start)
                    .collect(),
                false => Vec::new(),
            };
            let states = (&starts[..], &begin[r.clone()]);
            let floquet = match outcome.floquet.is_empty() {
                true => &[][..],
                false => &outcome.floquet[r.clone()],
            };
            let classes = (&outcome.classes[r.clone()], floquet);
            m.write_batch(t, first, &runs[r], classes, states)?;
        }
        m.sync()
    }

    /// Where each chain of tile `t` starts: the plan's initial state at a chain's first
    /// position, else the state the previous segment carried.
    fn starts(&mut self, t: u32, tile: &Tile) -> anyhow::Result<Vec<State<f64>>> {
        if tile.positions.start == 0 {
            return Ok(tile
                .chains
                .clone()
                .map(|c| self.plan.chain_initial(c))
                .collect());
        }
        match self.carried.take() {
            Some((prev, s)) if prev + 1 == t => Ok(s),
            _ => decode_states(
                &fs::read(tile_state(self.out, t - 1))
                    .with_context(|| format!("carried states of tile {}", t - 1))?,
            ),
        }
    }
}

/// Fresh tiles run at once: `--tiles-in-flight`, else the engine's choice for this tile
/// size, within what [`MAX_HELD_HIT_BYTES`] holds (a tile's runs wait in memory until all
/// of it is complete), and with the `--stop-after` failpoint. One with `--floquet`: the
/// device's monodromies of a tile run after the engine hands it over.
fn tiles_in_flight(
    plan: &Plan,
    engine: &dyn Engine,
    manifest: &Manifest,
    opts: &ScanOptions,
) -> (usize, Option<u32>) {
    let runs = manifest
        .tile(manifest.complete.min(manifest.tiles.saturating_sub(1)))
        .n_runs();
    let bytes = (runs * plan.numerics.record as u64 * 64).max(1);
    let k = opts.tiles_in_flight.unwrap_or_else(|| {
        engine
            .tiles_in_flight(runs)
            .min((MAX_HELD_HIT_BYTES / bytes) as usize)
    });
    let k = if plan.numerics.floquet { 1 } else { k };
    (k.max(1), opts.stop_after)
}

/// The last steps of a finished scan: `scan.json`, the finished manifest, no tile files.
fn finish(
    out: &Path,
    plan: &Plan,
    manifest: &mut Manifest,
    report: &ScanReport,
) -> anyhow::Result<()> {
    let record = ScanRecord {
        shard: Some(manifest.shard),
        elapsed_s: Some(report.elapsed_s),
        lane_steps: Some(report.lane_steps),
        points: manifest.n_points(),
        ..ScanRecord::new(plan, report.engine.clone(), report.counts.clone())
    };
    record.write(out)?;
    manifest.finished = true;
    manifest.record_files(out)?;
    manifest.save(out)?;
    outputs::clear_tiles(out).ok();
    Ok(())
}

fn completed_runs(m: &Manifest) -> u64 {
    (0..m.complete).map(|t| m.tile(t).n_runs()).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::State;

    /// An engine that only states its rate and lane preference.
    struct Rated(f64, &'static str);

    impl Engine for Rated {
        fn info(&self) -> EngineInfo {
            EngineInfo::cpu(self.1, "f32")
        }
        fn preferred_lanes(&self) -> u64 {
            1 << 16
        }
        fn rate_hint(&self) -> f64 {
            self.0
        }
        fn run_tile(&mut self, _: &Plan, _: &Tile, _: &[State<f64>]) -> crate::engine::Runs {
            unreachable!("not run")
        }
    }

    #[test]
    fn tiles_are_sized_to_thirty_seconds_of_the_engines_rate() {
        let mut plan = Plan::new(vec![
            "omega=0.1:5:256".parse().unwrap(),
            "k=0:5:256".parse().unwrap(),
        ]);
        // Mean N over the omega axis times 1128 periods a chain.
        let per_chain = chain_lane_steps(&plan);
        assert!((2.0e5..5.0e5).contains(&per_chain), "{per_chain}");
        let lavapipe = default_tile_chains(&plan, &Rated(1.0e8, "gpu"));
        let want = (30.0 * 1.0e8 / per_chain) as u64;
        assert_eq!(lavapipe, want);
        // A fast engine is bounded by its lane preference, a slow one by one point's starts.
        assert_eq!(default_tile_chains(&plan, &Rated(1.0e13, "gpu")), 1 << 16);
        // ... and by the hits a tile holds: 2^16 points of 128 hits are 512 MiB, of 2048
        // hits 8 GiB, of 4096 hits twice what is allowed. The default is never refused.
        plan.numerics.record = 4096;
        let big = default_tile_chains(&plan, &Rated(1.0e13, "gpu"));
        assert_eq!(big, 1 << 15);
        assert!(check_tile_memory(&plan, Shard::WHOLE, big).is_ok());
        assert!(check_tile_memory(&plan, Shard::WHOLE, big + 1).is_err());
        plan.numerics.record = 128;
        plan.numerics.lyapunov = true;
        assert_eq!(
            default_tile_chains(&plan, &Rated(1.0e8, "gpu")),
            (want as f64 / 1.5) as u64
        );
        plan.starts = Some(crate::plan::Starts {
            count: 64,
            ranges: vec!["xj=-0.4:0.4".parse().unwrap()],
            seed: 0,
        });
        assert_eq!(default_tile_chains(&plan, &Rated(1.0, "cpu")), 64);
    }
}
