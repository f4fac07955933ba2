//! `rotorsweep scan`: settings (flags over a config file) to a plan, the plan through an
//! engine into a directory, then the report and the figures.

use std::fmt::Write;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use anyhow::Context;
use clap::ArgMatches;

use rotorsweep::classify::Window;
use rotorsweep::counted;
use rotorsweep::engine::kind::{make_engine_for, EngineKind};
use rotorsweep::engine::EngineInfo;
use rotorsweep::jobs::branches::BranchWindow;
use rotorsweep::jobs::census::{Census, Spread};
use rotorsweep::jobs::checkpoint::{Manifest, Shard};
use rotorsweep::jobs::plot;
use rotorsweep::jobs::progress::ProgressMode;
use rotorsweep::jobs::scan::{self as scanning, ScanOptions, ScanOutcome, ScanReport};
use rotorsweep::lock::{DirLock, LOCK};
use rotorsweep::outputs::{BIFURCATIONS, HITS, MANIFEST, SCAN_JSON, SUMMARY};
use rotorsweep::plan::Plan;
use rotorsweep::InputError;

use crate::cli::config::{explicit, to_toml, with_flag, ConfigFile};
use crate::cli::settings::ids;
use crate::cli::{RunSettings, ScanArgs};

pub fn run(mut a: ScanArgs, m: Option<&ArgMatches>, text: &mut String) -> anyhow::Result<()> {
    settle(&mut a, m)?;
    let resume = a.resume.is_some();
    // A resumed directory is locked before its manifest is read (only a scan directory:
    // anything else gets its error from the manifest, with no lock file left in it).
    let lock = match &a.resume {
        Some(d) if !a.print_config && (d.join(MANIFEST).exists() || d.join(LOCK).exists()) => {
            Some(DirLock::acquire(d, "scan --resume")?)
        }
        _ => None,
    };
    let (plan, shard, kind) = resolve(&a, m)?;
    if resume && Manifest::load(&a.output.out).is_ok_and(|man| man.finished) {
        // Idempotent, so a job array re-submitted after a partial failure finishes.
        rotorsweep::outputs::clear_tiles(&a.output.out)?;
        rotorsweep::notice(format_args!(
            "{}: the scan is already complete; nothing to resume",
            a.output.out.display()
        ));
        writeln!(text, "complete: {}", a.output.out.display())?;
        return Ok(());
    }
    if a.print_config {
        let run = RunSettings::resolved(&plan, kind, a.run.adapter.clone());
        text.push_str(&to_toml(&run, &a.output));
        return Ok(());
    }
    a.output.validate()?;
    if !resume && shard.count > 1 {
        // Shards of one job array share --out: each writes its own sub-directory.
        a.output.out = a
            .output
            .out
            .join(format!("shard-{:04}-of-{:04}", shard.index, shard.count));
    }
    let dir = a.output.out.clone();
    // `auto` chooses by the plan's parallelism, its chains, the same for every shard (merge
    // needs one engine).
    let mut engine = make_engine_for(kind, a.run.adapter.as_deref(), plan.n_chains())?;
    let _lock = if resume {
        lock
    } else {
        let lanes = a
            .output
            .tile
            .unwrap_or_else(|| scanning::default_tile_chains(&plan, engine.as_ref()));
        scanning::check_tile_memory(&plan, shard, lanes)?;
        Some(rotorsweep::jobs::scandir::prepare_out_dir(
            &dir,
            a.force,
            "scan",
            &[],
        )?)
    };
    announce(&plan, shard, engine.info(), resume);
    let opts = options(&a, shard, resume)?;
    let outcome = scanning::run_scan(&plan, engine.as_mut(), &dir, &opts).map_err(|e| {
        // Input errors name their directory already.
        if e.is::<InputError>() {
            e
        } else {
            e.context(format!("scan into {}", dir.display()))
        }
    })?;
    finish(&a, &plan, outcome, text)
}

/// The config file applied under the command line, and `--resume DIR`'s directory as the
/// output (another `--out` is an error).
fn settle(a: &mut ScanArgs, m: Option<&ArgMatches>) -> anyhow::Result<()> {
    if let Some(path) = &a.config {
        let file = ConfigFile::load(path)?;
        (a.run, a.output) = file.apply(a.run.clone(), a.output.clone(), m)?;
    }
    if let Some(dir) = a.resume.clone() {
        if explicit(m, "out") && a.output.out != dir {
            return Err(InputError::new(format!(
                "--resume {} --out {}: a resumed scan continues in its own directory; omit \
                 --out",
                dir.display(),
                a.output.out.display()
            ))
            .into());
        }
        a.output.out = dir;
    }
    Ok(())
}

/// A finished scan's figures and report, or the interruption as an error (exit 130).
fn finish(
    a: &ScanArgs,
    plan: &Plan,
    outcome: ScanOutcome,
    text: &mut String,
) -> anyhow::Result<()> {
    let dir = &a.output.out;
    let report = match outcome {
        ScanOutcome::Finished(r) => r,
        ScanOutcome::Interrupted { complete, tiles } => {
            return Err(rotorsweep::Interrupted {
                complete,
                tiles,
                dir: dir.display().to_string(),
            }
            .into());
        }
    };
    // Figures first: they never depend on stdout being writable.
    let figures = figures(a, plan, dir, report.mcap.is_some())?;
    write_report(text, &report, dir, a.resume.is_some())?;
    for f in &figures {
        writeln!(text, "figure:   {}", f.display())?;
    }
    // Said unless the user asked for none.
    if figures.is_empty() && !a.output.no_plots {
        let why = match rotorsweep::jobs::plot::nothing_to_draw(plan) {
            None if plan.axes.len() == 1 => {
                Some("--no-hits: a bifurcation diagram needs the section hits".into())
            }
            why => why,
        };
        if let Some(why) = why {
            writeln!(text, "figure:   none ({why})")?;
        }
    }
    if report.counts.total() != report.rows {
        return Err(InputError::new("internal: class counts do not add up").into());
    }
    Ok(())
}

/// The figures of a finished scan, unless `--no-plots` (or a diagram without hits: whether
/// it has them is the scan's, as a resumed one's flags do not say).
fn figures(
    a: &ScanArgs,
    plan: &Plan,
    dir: &Path,
    has_hits: bool,
) -> anyhow::Result<Vec<std::path::PathBuf>> {
    let can_plot = has_hits || plan.axes.len() != 1;
    if a.output.no_plots || !can_plot {
        return Ok(Vec::new());
    }
    let opts = a.output.draw.options()?;
    plot::plot_dir(dir, &opts)
}

/// How the scan runs besides its plan: hits, tiles, progress, signals.
fn options(a: &ScanArgs, shard: Shard, resume: bool) -> anyhow::Result<ScanOptions> {
    Ok(ScanOptions {
        mcap: (!a.output.no_hits).then_some(a.output.compression),
        lanes: a.output.tile,
        tiles_in_flight: a.output.tiles_in_flight.map(|k| k as usize),
        shard,
        resume,
        progress: if a.quiet {
            ProgressMode::Quiet
        } else {
            ProgressMode::Auto {
                log_every: a.log_every,
            }
        },
        stop: Some(stop_on_signals()?),
        // Test failpoint: stop as if interrupted once this many tiles are done.
        stop_after: std::env::var("ROTORSWEEP_TEST_STOP_AFTER_TILES")
            .ok()
            .and_then(|v| v.parse().ok()),
    })
}

/// The plan, shard and engine to run: from the directory's manifest on `--resume` (the
/// flags must agree with it), else from the settings and the environment.
fn resolve(a: &ScanArgs, m: Option<&ArgMatches>) -> anyhow::Result<(Plan, Shard, EngineKind)> {
    let out = &a.output.out;
    if a.resume.is_none() {
        let plan = a.run.to_plan()?;
        a.run.check_engine()?;
        let shard = Shard::resolve(a.shard.as_deref(), a.shard_count, |k| std::env::var(k).ok())?;
        return Ok((plan, shard, a.run.engine));
    }
    let man = Manifest::load(out)?;
    let kind = EngineKind::from_name(&man.engine).context("manifest names an unknown engine")?;
    check_resume_flags(a, m, &man, kind)?;
    Ok((man.plan.clone(), man.shard, kind))
}

/// A resumed scan runs as its manifest says: a flag (or config file) that would change the
/// plan, the engine, the hits or the tiles is refused, naming it. Flags that only change
/// how it is shown (`--coord`, `--no-plots`, `--quiet`) are free.
fn check_resume_flags(
    a: &ScanArgs,
    m: Option<&ArgMatches>,
    man: &Manifest,
    kind: EngineKind,
) -> anyhow::Result<()> {
    let out = &a.output.out;
    let refuse = |flag: &str, what: String| -> anyhow::Error {
        InputError::new(format!(
            "--resume {}: {flag} {what} (its manifest.json); omit it to resume the scan as it was",
            out.display()
        ))
        .into()
    };
    if a.config.is_some() && a.run.to_plan()? != man.plan {
        return Err(refuse(
            "--config",
            "gives another plan than the scan's".into(),
        ));
    }
    let base = RunSettings::resolved(&man.plan, kind, a.run.adapter.clone());
    for id in ids::<RunSettings>() {
        if explicit(m, &id) && id != "engine" && id != "adapter" {
            let plan = with_flag(&base, &a.run, &id).to_plan()?;
            if plan != man.plan {
                return Err(refuse(&flag_name(&id), "differs from the scan's".into()));
            }
        }
    }
    if explicit(m, "engine") && a.run.engine != kind {
        return Err(refuse(
            "--engine",
            format!("differs: the scan ran on engine {}", man.engine),
        ));
    }
    let hits = (!a.output.no_hits).then_some(a.output.compression);
    let hits_given = explicit(m, "no_hits") || explicit(m, "compression");
    if hits_given && hits != man.hits {
        let had = man
            .hits
            .map_or("not recorded".into(), |c| format!("{c}-compressed"));
        return Err(refuse(
            "--no-hits/--compression",
            format!("differs: the scan's hits are {had}"),
        ));
    }
    if let (true, Some(t)) = (explicit(m, "tile"), a.output.tile) {
        let layout = Manifest::new(&man.plan, "", "", man.shard, t, None);
        if layout.chains_per_tile != man.chains_per_tile {
            return Err(refuse(
                "--tile",
                format!(
                    "differs: the scan's tiles hold {} chains",
                    man.chains_per_tile
                ),
            ));
        }
    }
    if a.shard.is_some() || a.shard_count.is_some() {
        let (i, n) = (man.shard.index, man.shard.count);
        return Err(refuse(
            "--shard",
            format!("is fixed by the scan's shard ({i}/{n})"),
        ));
    }
    Ok(())
}

/// `--max-step` for the id `max_step`.
fn flag_name(id: &str) -> String {
    format!("--{}", id.replace('_', "-"))
}

/// The one line on stderr that says what is about to run.
fn announce(plan: &Plan, shard: Shard, info: EngineInfo, resume: bool) {
    let mut how = Vec::new();
    if plan.n_starts() > 1 {
        how.push(format!("{} starts", plan.n_starts()));
    }
    if plan.directions() == 2 {
        how.push("forward and backward".to_string());
    }
    let runs = match how.is_empty() {
        true => String::new(),
        false => format!(" ({}: {})", counted(plan.n_runs(), "run"), how.join(", ")),
    };
    rotorsweep::say(format_args!(
        "{}{runs}{}, engine {} ({}{}){}",
        counted(plan.n_points(), "point"),
        if shard.count > 1 {
            format!(" (shard {}/{})", shard.index, shard.count)
        } else {
            String::new()
        },
        info.name,
        info.precision,
        info.adapter
            .as_ref()
            .map(|s| format!(", adapter {s}"))
            .unwrap_or_default(),
        if resume { ", resuming" } else { "" }
    ));
}

/// SIGINT/SIGTERM set the returned flag (the engines give up the tile in flight within a
/// period, and the scan stops keeping every finished tile), and the first one says so at
/// once, from the handler itself with one `write(2)` (async-signal-safe, unlike any
/// formatting); a second signal while the first is pending exits at once (the directory
/// stays resumable: only durable tiles are in the manifest).
fn stop_on_signals() -> anyhow::Result<Arc<AtomicBool>> {
    const NOTICE: &[u8] = b"rotorsweep: notice: stopping: the tile in flight is given up, every \
finished tile is kept (a second signal stops at once; the directory stays resumable)\n";
    static SAID: AtomicBool = AtomicBool::new(false);
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register_conditional_shutdown(sig, 130, Arc::clone(&stop))?;
        signal_hook::flag::register(sig, Arc::clone(&stop))?;
        // SAFETY: the action only swaps an atomic and calls write(2), both async-signal-safe.
        unsafe {
            signal_hook::low_level::register(sig, || {
                if !SAID.swap(true, std::sync::atomic::Ordering::SeqCst) {
                    libc::write(2, NOTICE.as_ptr().cast(), NOTICE.len());
                }
            })?;
        }
    }
    Ok(stop)
}

/// Most disagreement windows listed on stdout (all are in summary.csv).
const MAX_WINDOWS: usize = 20;

/// Where the forward and backward sweeps disagree.
fn write_hysteresis(text: &mut String, all: &[Window]) -> std::fmt::Result {
    let (slow, windows): (Vec<&Window>, Vec<&Window>) =
        all.iter().partition(|w| w.is_slow_convergence());
    let at = |w: &Window| match w.at.is_empty() {
        true => String::new(),
        false => format!(" at {}", w.at),
    };
    let points: u64 = windows.iter().map(|w| w.points).sum();
    if windows.is_empty() {
        writeln!(
            text,
            "hysteresis: none (the directions never disagree over two neighbouring points)"
        )?;
    } else {
        writeln!(
            text,
            "hysteresis: forward and backward sweeps disagree at {} in {}:",
            counted(points, "point"),
            counted(windows.len() as u64, "window")
        )?;
        for w in windows.iter().take(MAX_WINDOWS) {
            writeln!(
                text,
                "  {} .. {} ({}){}: forward {}, backward {}",
                w.from,
                w.to,
                counted(w.points, "point"),
                at(w),
                Window::classes(&w.forward),
                Window::classes(&w.backward)
            )?;
        }
        if windows.len() > MAX_WINDOWS {
            writeln!(
                text,
                "  ... {} more (compare the directions in summary.csv)",
                windows.len() - MAX_WINDOWS
            )?;
        }
    }
    if !slow.is_empty() {
        let list: Vec<String> = slow
            .iter()
            .take(MAX_WINDOWS)
            .map(|w| {
                let (f, b) = (Window::classes(&w.forward), Window::classes(&w.backward));
                format!("{}{} ({f} / {b})", w.from, at(w))
            })
            .collect();
        let more = match slow.len() > MAX_WINDOWS {
            true => format!(", ... {} more", slow.len() - MAX_WINDOWS),
            false => String::new(),
        };
        writeln!(
            text,
            "slow convergence (one point apart, forward / backward, not hysteresis): {}{more}",
            list.join(", ")
        )?;
    }
    Ok(())
}

/// Where a both-way scan's directions end on different cycles of one class: images of one
/// another (one family, not hysteresis) or different branches.
fn write_branches(text: &mut String, all: &[BranchWindow]) -> std::fmt::Result {
    // As for classes: one point apart is not hysteresis.
    let (lone, windows): (Vec<&BranchWindow>, Vec<&BranchWindow>) =
        all.iter().partition(|w| !w.family && w.points < 2);
    for w in windows.iter().take(MAX_WINDOWS) {
        let at = match w.at.is_empty() {
            true => String::new(),
            false => format!(" at {}", w.at),
        };
        let what = match w.family {
            true => format!(
                "the backward attractor is the forward one's image ({}): one family, not \
                 hysteresis",
                w.images.join(", ")
            ),
            false => "different branches (hysteresis)".to_string(),
        };
        writeln!(
            text,
            "branches: {} .. {} ({}){at}: both {}; {what}",
            w.from,
            w.to,
            counted(w.points, "point"),
            w.classes.join("/"),
        )?;
    }
    if windows.len() > MAX_WINDOWS {
        writeln!(
            text,
            "branches: ... {} more windows",
            windows.len() - MAX_WINDOWS
        )?;
    }
    if !lone.is_empty() {
        let list: Vec<String> = lone
            .iter()
            .take(MAX_WINDOWS)
            .map(|w| format!("{} ({})", w.from, w.classes.join("/")))
            .collect();
        let more = match lone.len() > MAX_WINDOWS {
            true => format!(", ... {} more", lone.len() - MAX_WINDOWS),
            false => String::new(),
        };
        writeln!(
            text,
            "branches one point apart (slow convergence, not hysteresis): {}{more}",
            list.join(", ")
        )?;
    }
    Ok(())
}

/// A multi-start scan's attractors and families: per point (min, median, max) and the
/// points with the most, or a one-point scan's attractors one by one.
fn write_census(text: &mut String, c: &Census) -> std::fmt::Result {
    if let [only] = &c.listed[..] {
        // The point's one outcome, or every start diverged.
        return writeln!(text, "attractors: {} ({} starts)", only.class, only.starts);
    }
    if !c.listed.is_empty() {
        let n = c.listed.iter().filter(|a| a.attractor >= 0).count() as u64;
        let fams = c.families.max as u64;
        let starts: u64 = c.listed.iter().map(|a| a.starts).sum();
        writeln!(
            text,
            "attractors: {} in {} ({starts} starts; basin share ± its standard error)",
            counted(n, "attractor"),
            counted(fams, "family"),
        )?;
        for a in &c.listed {
            let (id, family) = match (a.attractor, a.family) {
                (-1, _) => ("diverged".to_string(), String::new()),
                (k, Some(f)) => (k.to_string(), format!("family {f}")),
                (k, None) => (k.to_string(), String::new()),
            };
            writeln!(
                text,
                "  {id:>8}  {:<15} {family:<9} {:>5.1} % ± {:.1} %  ({})",
                a.class,
                100.0 * a.fraction,
                100.0 * a.fraction_stderr,
                counted(a.starts, "start"),
            )?;
        }
        return Ok(());
    }
    let spread = |s: &Spread| format!("{} .. {} (median {})", s.min, s.max, s.median);
    writeln!(
        text,
        "attractors: {} a point; families {}",
        spread(&c.attractors),
        spread(&c.families)
    )?;
    for m in &c.most {
        let dir = m
            .direction
            .as_deref()
            .map_or(String::new(), |d| format!(" {d}"));
        writeln!(
            text,
            "  most: point {}{dir} ({}): {} in {}",
            m.point,
            m.params.join(" "),
            counted(m.attractors as u64, "attractor"),
            counted(m.families as u64, "family"),
        )?;
    }
    Ok(())
}

/// The summary that goes to stdout.
fn write_report(
    text: &mut String,
    report: &ScanReport,
    dir: &Path,
    resume: bool,
) -> std::fmt::Result {
    if resume {
        writeln!(
            text,
            "resumed:  computed {} of {} tiles",
            report.tiles_run, report.tiles
        )?;
    }
    let e = &report.engine;
    let adapter = e
        .adapter
        .as_ref()
        .map(|s| format!(", {s}"))
        .unwrap_or_default();
    match (report.runs == report.points, report.rows == report.points) {
        (true, _) => writeln!(text, "points:   {}", report.points)?,
        (false, true) => {
            let runs = counted(report.runs, "run");
            writeln!(text, "points:   {} ({runs})", report.points)?
        }
        (false, false) => writeln!(
            text,
            "points:   {} ({} forward and backward, {})",
            report.points,
            counted(report.rows, "row"),
            counted(report.runs, "run")
        )?,
    }
    writeln!(text, "engine:   {} ({}{adapter})", e.name, e.precision)?;
    writeln!(text, "time:     {:.2} s", report.elapsed_s)?;
    writeln!(
        text,
        "speed:    {:.3e} lane-steps/s ({} RK4 lane-steps)",
        report.lane_steps as f64 / report.elapsed_s.max(1e-9),
        report.lane_steps
    )?;
    writeln!(text, "classes:  {}", report.counts)?;
    if let Some(c) = &report.census {
        write_census(text, c)?;
    }
    if let Some(w) = &report.hysteresis {
        write_hysteresis(text, w)?;
    }
    if let Some(b) = &report.branches {
        write_branches(text, b)?;
    }
    writeln!(text, "summary:  {}", dir.join(SUMMARY).display())?;
    if let Some(m) = &report.mcap {
        writeln!(
            text,
            "hits:     {} ({} hits, {:.1} B/hit uncompressed, {:.1} B/hit on disk; outputs took {:.2} s)",
            dir.join(HITS).display(),
            m.hits,
            m.hit_payload_bytes as f64 / m.hits.max(1) as f64,
            m.file_bytes as f64 / m.hits.max(1) as f64,
            report.sink_s
        )?;
    }
    write_bifurcations(text, dir)?;
    writeln!(text, "plan:     {}", dir.join(SCAN_JSON).display())
}

/// With `--floquet`: where `bifurcations.csv` is, with how many of each type (forward and
/// backward sweeps together).
fn write_bifurcations(text: &mut String, dir: &Path) -> std::fmt::Result {
    let path = dir.join(BIFURCATIONS);
    let found = match rotorsweep::sink::bifurcations::read(dir) {
        Ok(None) => return Ok(()),
        Ok(Some(f)) => f,
        Err(e) => return writeln!(text, "bifurcations: {} (unreadable: {e:#})", path.display()),
    };
    let counts: Vec<String> = rotorsweep::bifurcation::Kind::ALL
        .iter()
        .filter_map(|k| {
            let n = found.iter().filter(|b| b.kind == *k).count();
            (n > 0).then(|| format!("{} {n}", k.name()))
        })
        .collect();
    let what = match counts.is_empty() {
        true => "none".to_string(),
        false => counts.join(", "),
    };
    writeln!(text, "bifurcations: {} ({what})", path.display())
}
