//! Command-line arguments and what each command does with them.
//!
//! Arguments become a validated [`Plan`] here; every rejection is an input error (exit 2)
//! that names the flag and the allowed values, raised before any output is written.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};

use crate::engine::{self, EngineKind};
use crate::plan::{parse_initial, parse_set, Axis, Numerics, Plan, StartMode};
use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use clap::parser::ValueSource;
use clap::ArgMatches;

use crate::checkpoint::{Manifest, Shard};
use crate::config::ScanConfig;
use crate::progress::ProgressMode;
use crate::scan::ScanOutcome;
use crate::sink::mcap::Compression;
use crate::sink::png;
use crate::{hitfile, scan, validate, InputError};

#[derive(Debug, Parser)]
#[command(
    name = "rotorsweep",
    version,
    about = "Parameter sweeps of a magnetically supported flexible rotor with an auxiliary bearing, on the GPU and the CPU"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Scan a parameter grid and classify every point (summary.csv, scan.json).
    Scan(ScanArgs),
    /// Compare the GPU engine (or another) with the rk45 reference on a sample of points.
    Validate(ValidateArgs),
    /// List the wgpu adapters this machine offers.
    Adapters,
    /// Time every engine on the same fixed workload (fresh Omega x K scan).
    Bench {
        /// Points (rounded to a square grid).
        #[arg(long, default_value_t = 16384)]
        points: u64,
        /// Forcing periods per point (half transient, half recorded).
        #[arg(long, default_value_t = 64)]
        periods: u32,
        /// Leave out the rk45 row.
        #[arg(long)]
        no_rk45: bool,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Summarise a hits.mcap file and check its integrity (CRCs); exit 1 if damaged.
    Info {
        file: PathBuf,
        /// Salvage the complete chunks of a damaged or truncated file into this new file.
        #[arg(long, value_name = "OUT.mcap")]
        recover: Option<PathBuf>,
    },
    /// One point in detail: orbits, Poincare map, spectrum (inspect.png) and timeseries.csv.
    Inspect(InspectArgs),
    /// Merge finished shard directories of one plan into one scan directory.
    Merge {
        /// The shard directories (all N of them).
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
        /// Overwrite a non-empty output directory.
        #[arg(long)]
        force: bool,
    },
    /// Re-make a scan directory's figures from its files (no integration).
    Plot {
        dir: PathBuf,
        /// State coordinate of the bifurcation diagram: xd yd xj yj vxd vyd vxj vyj.
        #[arg(long, default_value = "xj")]
        coord: String,
        /// Enlargement of the swept axis, START:STOP.
        #[arg(long, value_name = "START:STOP")]
        range: Option<String>,
    },
    /// Rebuild summary.csv from a hits.mcap without integrating again.
    Reclassify {
        file: PathBuf,
        /// Classification tolerance (default: the scan's).
        #[arg(long)]
        tol: Option<f64>,
        /// Largest period looked for (default: the scan's).
        #[arg(long)]
        max_period: Option<u32>,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Overwrite a non-empty output directory.
        #[arg(long)]
        force: bool,
    },
}

/// The plan: axes, fixed values, start and numerics.
#[derive(Debug, Clone, Args)]
pub struct PlanArgs {
    /// A grid axis NAME=START:STOP:COUNT (inclusive; repeat for up to 3 axes; the first is the
    /// continuation axis). Without any: the seed's Figure 3(a) sweep, omega=0.05:5:496 with
    /// mu=0 and k=0 unless --set says otherwise.
    #[arg(long = "axis", value_name = "NAME=START:STOP:COUNT")]
    pub axes: Vec<String>,
    /// Fix a parameter NAME=VALUE (repeatable); seed values otherwise.
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub sets: Vec<String>,
    /// Initial state, 8 comma-separated numbers xd,yd,xj,yj,vxd,vyd,vxj,vyj.
    #[arg(long, value_name = "S", default_value = "0,0,0.01,0,0,0,0,0")]
    pub initial: String,
    /// Along the first axis, start each point from the previous point's final state.
    #[arg(long)]
    pub continuation: bool,
    /// Forcing periods discarded before recording.
    #[arg(long, default_value_t = Numerics::default().transient)]
    pub transient: u32,
    /// Section hits recorded per point.
    #[arg(long, default_value_t = Numerics::default().record)]
    pub record: u32,
    /// Largest fixed RK4 step (N = ceil(T / max-step) steps per forcing period).
    #[arg(long, default_value_t = Numerics::default().max_step)]
    pub max_step: f64,
    /// Period tolerance: max-norm distance of positions, in units of the air gap.
    #[arg(long, default_value_t = Numerics::default().tol)]
    pub tol: f64,
    /// Largest period looked for.
    #[arg(long, default_value_t = Numerics::default().max_period)]
    pub max_period: u32,
    /// Relative tolerance of the rk45 engine.
    #[arg(long, default_value_t = Numerics::default().rtol)]
    pub rtol: f64,
    /// Absolute tolerance of the rk45 engine.
    #[arg(long, default_value_t = Numerics::default().atol)]
    pub atol: f64,
    /// Also compute each point's largest Lyapunov exponent (tangent equations; all engines).
    #[arg(long)]
    pub lyapunov: bool,
    /// With --lyapunov: non-synchronous points above this exponent (1/tau) are chaotic.
    #[arg(long, default_value_t = crate::plan::default_chaos_threshold())]
    pub chaos_threshold: f64,
}

impl PlanArgs {
    /// Turn the arguments into a validated plan.
    pub fn to_plan(&self) -> anyhow::Result<Plan> {
        let mut axes: Vec<Axis> = self
            .axes
            .iter()
            .map(|a| a.parse())
            .collect::<Result<_, _>>()?;
        let mut plan = Plan::new(Vec::new());
        if axes.is_empty() {
            axes.push("omega=0.05:5:496".parse()?);
            plan.params.mu = 0.0;
            plan.params.k = 0.0;
        }
        plan.axes = axes;
        for s in &self.sets {
            let (idx, v) = parse_set(s)?;
            plan.params.set(idx, v);
        }
        plan.initial = parse_initial(&self.initial)?;
        plan.start = if self.continuation {
            StartMode::Continuation
        } else {
            StartMode::Fresh
        };
        plan.numerics = Numerics {
            transient: self.transient,
            record: self.record,
            max_step: self.max_step,
            tol: self.tol,
            max_period: self.max_period,
            rtol: self.rtol,
            atol: self.atol,
            lyapunov: self.lyapunov,
            chaos_threshold: self.chaos_threshold,
        };
        plan.validate()?;
        Ok(plan)
    }
}

#[derive(Debug, Clone, Args)]
pub struct EngineArgs {
    /// Engine: auto (GPU if an adapter exists, else cpu), gpu, cpu, cpu-f32, rk45.
    #[arg(long, value_enum, default_value_t = EngineKind::Auto)]
    pub engine: EngineKind,
    /// Pick the wgpu adapter whose name contains this (see `rotorsweep adapters`).
    #[arg(long, value_name = "SUBSTRING")]
    pub adapter: Option<String>,
}

#[derive(Debug, Args)]
pub struct ScanArgs {
    #[command(flatten)]
    pub plan: PlanArgs,
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Output directory.
    #[arg(long, default_value = "out/scan")]
    pub out: PathBuf,
    /// Overwrite a non-empty output directory.
    #[arg(long)]
    pub force: bool,
    /// No progress lines.
    #[arg(long)]
    pub quiet: bool,
    /// Chunk compression of hits.mcap.
    #[arg(long, value_enum, default_value_t = Compression::Zstd)]
    pub compression: Compression,
    /// Do not write hits.mcap (summary.csv and scan.json only).
    #[arg(long)]
    pub no_hits: bool,
    /// Do not draw figures.
    #[arg(long)]
    pub no_plots: bool,
    /// State coordinate of the bifurcation diagram.
    #[arg(long, default_value = "xj")]
    pub coord: String,
    /// Read flags from a TOML file (flags given here override it).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Print the resolved configuration as TOML and exit.
    #[arg(long)]
    pub print_config: bool,
    /// Continue the interrupted scan in DIR (its plan and engine come from DIR/manifest.json).
    #[arg(long, value_name = "DIR", conflicts_with = "force")]
    pub resume: Option<PathBuf>,
    /// Run shard I of N (0-based) of the grid: contiguous, continuation chains kept whole.
    /// Default: from SLURM_ARRAY_TASK_ID/COUNT/MIN, or JOB_COMPLETION_INDEX with --shard-count.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Number of shards, with Kubernetes' JOB_COMPLETION_INDEX.
    #[arg(long, value_name = "N")]
    pub shard_count: Option<u32>,
    /// Chains (points, when starting fresh) per tile, the checkpoint unit (default: the
    /// engine's preference).
    #[arg(long, value_name = "N")]
    pub tile: Option<u64>,
    /// Without a terminal: seconds between progress lines.
    #[arg(long, default_value_t = 30.0)]
    pub log_every: f64,
}

#[derive(Debug, Args)]
pub struct InspectArgs {
    /// Parameter values NAME=VALUE (repeatable); seed values otherwise.
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub sets: Vec<String>,
    /// Initial state, 8 comma-separated numbers.
    #[arg(long, value_name = "S", default_value = "0,0,0.01,0,0,0,0,0")]
    pub initial: String,
    /// Forcing periods discarded first.
    #[arg(long, default_value_t = Numerics::default().transient)]
    pub transient: u32,
    /// Forcing periods recorded (every step) after the transient.
    #[arg(long, default_value_t = 256)]
    pub periods: u32,
    /// Largest RK4 step.
    #[arg(long, default_value_t = Numerics::default().max_step)]
    pub max_step: f64,
    /// Period tolerance.
    #[arg(long, default_value_t = Numerics::default().tol)]
    pub tol: f64,
    /// Largest period looked for.
    #[arg(long, default_value_t = Numerics::default().max_period)]
    pub max_period: u32,
    /// Also compute the largest Lyapunov exponent over the recorded periods.
    #[arg(long)]
    pub lyapunov: bool,
    /// Output directory.
    #[arg(long, default_value = "out/inspect")]
    pub out: PathBuf,
    /// Overwrite a non-empty output directory.
    #[arg(long)]
    pub force: bool,
}

#[derive(Debug, Args)]
pub struct ValidateArgs {
    #[command(flatten)]
    pub plan: PlanArgs,
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Points sampled evenly from the plan (all when the plan is smaller).
    #[arg(long, default_value_t = 256)]
    pub sample: u64,
    /// Least fraction of points whose period class must agree.
    #[arg(long, default_value_t = 0.98)]
    pub min_agreement: f64,
    /// Largest section distance (max-norm, units of the air gap) between the engines'
    /// cycles at points both call periodic with the same period.
    #[arg(long, default_value_t = 1e-4)]
    pub max_distance: f64,
    /// Points allowed above --max-distance (bifurcation-boundary points converge slowly);
    /// default: 2% of the periodic points.
    #[arg(long)]
    pub allowed_outliers: Option<u64>,
}

/// Run a parsed command line. `matches` (when given) tells which flags were typed, so a
/// `--config` file can fill in the others.
pub fn run(cli: Cli, matches: Option<&ArgMatches>) -> anyhow::Result<()> {
    match cli.command {
        Command::Scan(a) => run_scan(a, matches.and_then(|m| m.subcommand_matches("scan"))),
        Command::Validate(a) => validate::run_cli(a),
        Command::Inspect(a) => run_inspect(a),
        Command::Bench {
            points,
            periods,
            no_rk45,
            json,
        } => {
            if points < 4 || periods < 4 {
                return Err(InputError::new("bench: --points >= 4 and --periods >= 4").into());
            }
            let rows = crate::bench::run(points, periods, no_rk45)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&rows)?);
            } else {
                print!("{}", crate::bench::markdown(&rows));
            }
            Ok(())
        }
        Command::Merge { dirs, out, force } => {
            for f in crate::merge::merge(&dirs, &out, force)? {
                println!("wrote {}", f.display());
            }
            Ok(())
        }
        Command::Plot { dir, coord, range } => {
            let range = range.as_deref().map(parse_range).transpose()?;
            for f in png::plot_dir(&dir, &coord, range)? {
                println!("wrote {}", f.display());
            }
            Ok(())
        }
        Command::Info { file, recover } => hitfile::info(&file, recover.as_deref()),
        Command::Reclassify {
            file,
            tol,
            max_period,
            out,
            force,
        } => {
            let counts = hitfile::reclassify(&file, tol, max_period, &out, force)?;
            println!("classes:  {counts}");
            println!("summary:  {}", out.join("summary.csv").display());
            Ok(())
        }
        Command::Adapters => {
            let list = engine::gpu::list_adapters();
            if list.is_empty() {
                println!("no wgpu adapters found (for the software adapter: apt-get install mesa-vulkan-drivers libvulkan1)");
            }
            for (i, a) in list.iter().enumerate() {
                println!("{i}: {}  driver: {}", a.label(), a.driver);
            }
            Ok(())
        }
    }
}

fn run_inspect(a: InspectArgs) -> anyhow::Result<()> {
    // Reuse the plan checks: one point, the given values.
    let plan_args = PlanArgs {
        axes: vec!["omega=1:1:1".into()],
        sets: Vec::new(),
        initial: a.initial.clone(),
        continuation: false,
        transient: a.transient,
        record: a.periods.max(a.max_period + 1),
        max_step: a.max_step,
        tol: a.tol,
        max_period: a.max_period,
        rtol: 1e-10,
        atol: 1e-12,
        lyapunov: false,
        chaos_threshold: crate::plan::default_chaos_threshold(),
    };
    let mut plan = plan_args.to_plan()?;
    for s in &a.sets {
        let (idx, v) = parse_set(s)?;
        plan.params.set(idx, v);
    }
    if a.periods < 2 {
        return Err(InputError::new("--periods: allowed >= 2").into());
    }
    plan.params.validate()?;
    scan::prepare_out_dir(&a.out, a.force)?;
    let p = plan.params;
    let ins = crate::inspect::inspect_point(
        &p,
        plan.initial,
        a.transient,
        a.periods,
        a.max_step,
        a.tol,
        a.max_period,
    );
    crate::inspect::write_outputs(&p, &ins, a.transient, &a.out)?;
    println!("point:    omega={} mu={} k={}", p.omega, p.mu, p.k);
    println!(
        "class:    {:?} ({} hits after {} transient periods)",
        ins.class,
        ins.hits.len(),
        a.transient
    );
    if a.lyapunov {
        // The tangent run repeats the integration with dual numbers (same hits, bit for bit).
        let mut lp = plan.clone();
        lp.numerics.record = a.periods;
        lp.numerics.lyapunov = true;
        let run = crate::engine::cpu::run_point_tangent(&lp, &p, plan.initial);
        match run.lyapunov {
            Some(l) => println!(
                "lyapunov: {l:.6} per unit tau ({})",
                crate::section::refined_class(ins.class, Some(l), lp.numerics.chaos_threshold)
            ),
            None => println!("lyapunov: none (diverged)"),
        }
    }
    println!("figure:   {}", a.out.join("inspect.png").display());
    println!("series:   {}", a.out.join("timeseries.csv").display());
    Ok(())
}

/// `START:STOP` for `--range`.
pub fn parse_range(text: &str) -> anyhow::Result<(f64, f64)> {
    let bad = || {
        InputError::new(format!(
            "--range '{text}': expected START:STOP with START < STOP"
        ))
    };
    let (a, b) = text.split_once(':').ok_or_else(bad)?;
    let (a, b): (f64, f64) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    );
    if a.partial_cmp(&b) != Some(std::cmp::Ordering::Less) {
        return Err(bad().into());
    }
    Ok((a, b))
}

/// Was this flag of `scan` given on the command line (not defaulted)?
fn explicit(m: Option<&ArgMatches>, id: &str) -> bool {
    m.is_some_and(|m| m.value_source(id) == Some(ValueSource::CommandLine))
}

/// The scan's arguments with a config file merged in: the file's values, then every flag
/// given on the command line on top.
fn merge_config(a: &mut ScanArgs, m: Option<&ArgMatches>) -> anyhow::Result<()> {
    let Some(path) = a.config.clone() else {
        return Ok(());
    };
    let c = ScanConfig::load(&path)?;
    let p = &mut a.plan;
    macro_rules! take {
        ($field:expr, $id:literal, $val:expr) => {
            if let Some(v) = $val {
                if !explicit(m, $id) {
                    $field = v;
                }
            }
        };
    }
    if !c.axis.is_empty() && !explicit(m, "axes") {
        p.axes = c.axis.clone();
    }
    // File sets first, command-line sets after them (a later --set wins).
    let mut sets: Vec<String> = c.set.iter().map(|(k, v)| format!("{k}={v}")).collect();
    sets.append(&mut p.sets);
    p.sets = sets;
    take!(
        p.initial,
        "initial",
        c.initial.as_ref().map(|v| v
            .iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(","))
    );
    take!(p.continuation, "continuation", c.continuation);
    take!(p.transient, "transient", c.transient);
    take!(p.record, "record", c.record);
    take!(p.max_step, "max_step", c.max_step);
    take!(p.tol, "tol", c.tol);
    take!(p.max_period, "max_period", c.max_period);
    take!(p.rtol, "rtol", c.rtol);
    take!(p.atol, "atol", c.atol);
    take!(a.engine.engine, "engine", c.engine);
    if c.adapter.is_some() && !explicit(m, "adapter") {
        a.engine.adapter = c.adapter.clone();
    }
    take!(a.out, "out", c.out.clone());
    take!(a.compression, "compression", c.compression);
    take!(a.no_hits, "no_hits", c.no_hits);
    if c.tile.is_some() && !explicit(m, "tile") {
        a.tile = c.tile;
    }
    Ok(())
}

/// The resolved configuration of a scan, for `--print-config`.
fn resolved_config(a: &ScanArgs, plan: &crate::plan::Plan) -> ScanConfig {
    let mut set = BTreeMap::new();
    for (i, n) in crate::model::PARAM_NAMES.iter().enumerate() {
        if !plan.axes.iter().any(|x| x.name == *n) {
            set.insert(n.to_string(), plan.params.get(i));
        }
    }
    let n = plan.numerics;
    ScanConfig {
        axis: plan
            .axes
            .iter()
            .map(|x| format!("{}={}:{}:{}", x.name, x.start, x.stop, x.count))
            .collect(),
        set,
        initial: Some(plan.initial.to_vec()),
        continuation: Some(plan.start == crate::plan::StartMode::Continuation),
        transient: Some(n.transient),
        record: Some(n.record),
        max_step: Some(n.max_step),
        tol: Some(n.tol),
        max_period: Some(n.max_period),
        rtol: Some(n.rtol),
        atol: Some(n.atol),
        engine: Some(a.engine.engine),
        adapter: a.engine.adapter.clone(),
        out: Some(a.out.clone()),
        compression: Some(a.compression),
        no_hits: Some(a.no_hits),
        tile: a.tile,
    }
}

/// The shard to run: `--shard`, else Slurm's array variables, else Kubernetes'
/// `JOB_COMPLETION_INDEX` with `--shard-count`.
pub fn resolve_shard(
    flag: Option<&str>,
    shard_count: Option<u32>,
    env: impl Fn(&str) -> Option<String>,
) -> anyhow::Result<Shard> {
    if let Some(s) = flag {
        return Ok(Shard::parse(s)?);
    }
    let num = |name: &str| -> anyhow::Result<Option<u32>> {
        match env(name) {
            None => Ok(None),
            Some(v) => v.trim().parse().map(Some).map_err(|_| {
                InputError::new(format!("{name}='{v}': not a non-negative integer")).into()
            }),
        }
    };
    if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
        let count = num("SLURM_ARRAY_TASK_COUNT")?.ok_or_else(|| {
            InputError::new("SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not")
        })?;
        let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let index = id.checked_sub(min).ok_or_else(|| {
            InputError::new(format!(
                "SLURM_ARRAY_TASK_ID {id} < SLURM_ARRAY_TASK_MIN {min}"
            ))
        })?;
        return Ok(Shard::new(index, count)?);
    }
    if let Some(index) = num("JOB_COMPLETION_INDEX")? {
        let count = shard_count.ok_or_else(|| {
            InputError::new("JOB_COMPLETION_INDEX is set: give the number of shards with --shard-count (the Job's completions)")
        })?;
        return Ok(Shard::new(index, count)?);
    }
    if let Some(c) = shard_count {
        if c != 1 {
            return Err(InputError::new(
                "--shard-count without --shard or a job-array index: which shard is this?",
            )
            .into());
        }
    }
    Ok(Shard::WHOLE)
}

fn run_scan(mut a: ScanArgs, m: Option<&ArgMatches>) -> anyhow::Result<()> {
    merge_config(&mut a, m)?;
    if let Some(dir) = a.resume.clone() {
        a.out = dir;
    }
    let resume = a.resume.is_some();
    let (plan, shard, kind) = if resume {
        let man = Manifest::load(&a.out)?;
        let given_plan = explicit(m, "axes") || a.config.is_some();
        if given_plan && a.plan.to_plan()? != man.plan {
            return Err(InputError::new(format!(
                "--resume {}: the plan given differs from the one in its manifest.json (omit the plan flags to resume it as it was)",
                a.out.display()
            ))
            .into());
        }
        let kind =
            EngineKind::from_name(&man.engine).context("manifest names an unknown engine")?;
        if explicit(m, "engine") && a.engine.engine != kind {
            return Err(InputError::new(format!(
                "--resume {}: the scan ran on engine {}; resume it with the same engine",
                a.out.display(),
                man.engine
            ))
            .into());
        }
        (man.plan.clone(), man.shard, kind)
    } else {
        let plan = a.plan.to_plan()?;
        let shard = resolve_shard(a.shard.as_deref(), a.shard_count, |k| std::env::var(k).ok())?;
        (plan, shard, a.engine.engine)
    };
    if a.print_config {
        print!("{}", resolved_config(&a, &plan).to_toml());
        return Ok(());
    }
    if !resume && shard.count > 1 {
        // Shards of one job array share --out: each writes its own sub-directory.
        a.out = a
            .out
            .join(format!("shard-{:04}-of-{:04}", shard.index, shard.count));
    }
    if let Some(t) = a.tile {
        if t == 0 {
            return Err(InputError::new("--tile: allowed >= 1 chains per tile").into());
        }
    }
    let mut engine = engine::make_engine(kind, a.engine.adapter.as_deref())?;
    if !resume {
        scan::prepare_out_dir(&a.out, a.force)?;
    }
    let info = engine.info();
    eprintln!(
        "rotorsweep: {} points{}, engine {} ({}{}){}",
        plan.n_points(),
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
    );
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        // A second signal while the first is pending exits at once (the directory stays
        // resumable: only durable tiles are in the manifest).
        signal_hook::flag::register_conditional_shutdown(sig, 130, Arc::clone(&stop))?;
        signal_hook::flag::register(sig, Arc::clone(&stop))?;
    }
    let opts = scan::ScanOptions {
        mcap: (!a.no_hits).then_some(a.compression),
        lanes: a.tile,
        shard,
        resume,
        progress: if a.quiet {
            ProgressMode::Quiet
        } else {
            ProgressMode::Auto {
                log_every: a.log_every,
            }
        },
        stop: Some(stop),
    };
    let report = match scan::run_scan(&plan, engine.as_mut(), &a.out, &opts)
        .with_context(|| format!("scan into {}", a.out.display()))?
    {
        ScanOutcome::Finished(r) => r,
        ScanOutcome::Interrupted { complete, tiles } => {
            return Err(crate::Interrupted {
                complete,
                tiles,
                dir: a.out.display().to_string(),
            }
            .into());
        }
    };
    if resume {
        println!(
            "resumed:  computed {} of {} tiles",
            report.tiles_run, report.tiles
        );
    }
    println!("points:   {}", report.points);
    println!(
        "engine:   {} ({}{})",
        report.engine.name,
        report.engine.precision,
        report
            .engine
            .adapter
            .as_ref()
            .map(|s| format!(", {s}"))
            .unwrap_or_default()
    );
    println!("time:     {:.2} s", report.elapsed_s);
    println!(
        "speed:    {:.3e} lane-steps/s ({} RK4 lane-steps)",
        report.lane_steps as f64 / report.elapsed_s.max(1e-9),
        report.lane_steps
    );
    println!("classes:  {}", report.counts);
    println!("summary:  {}", a.out.join("summary.csv").display());
    if let Some(m) = &report.mcap {
        println!(
            "hits:     {} ({} hits, {:.1} B/hit uncompressed, {:.1} B/hit on disk; outputs took {:.2} s)",
            a.out.join("hits.mcap").display(),
            m.hits,
            m.hit_payload_bytes as f64 / m.hits.max(1) as f64,
            m.file_bytes as f64 / m.hits.max(1) as f64,
            report.sink_s
        );
    }
    println!("plan:     {}", a.out.join("scan.json").display());
    let can_plot = !(a.no_hits && plan.axes.len() == 1);
    if !a.no_plots && can_plot {
        for f in png::plot_dir(&a.out, &a.coord, None)? {
            println!("figure:   {}", f.display());
        }
    }
    if report.counts.total() != report.points {
        return Err(InputError::new("internal: class counts do not add up").into());
    }
    Ok(())
}
