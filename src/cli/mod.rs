//! The command line's types: the subcommands and their flags (clap), the settings shared
//! with the `--config` file and the flag groups commands share ([`settings`]), and the file
//! itself ([`config`]). Nothing here runs anything: `src/commands/` turns
//! these into calls of the library.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

pub mod config;
pub mod settings;

pub use settings::{DrawSettings, ModelSettings, NumericsSettings, OutputSettings, RunSettings};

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
    Bench(BenchArgs),
    /// Summarise a hits.mcap file and check its integrity (CRCs); exit 1 if damaged.
    Info(InfoArgs),
    /// One point in detail: orbits, Poincare map, spectrum (inspect.png) and timeseries.csv.
    Inspect(InspectArgs),
    /// Merge finished shard directories of one plan into one scan directory.
    Merge(MergeArgs),
    /// Re-make a scan directory's figures from its files (no integration).
    Plot(PlotArgs),
    /// Rebuild summary.csv from a hits.mcap without integrating again.
    Reclassify(ReclassifyArgs),
    /// A statistic of a finished scan over some of its axes: a table and a map.
    Reduce(ReduceArgs),
    /// A finished scan as a dataset (Zarr by default: xarray.open_zarr; or NetCDF).
    Export(ExportArgs),
    /// An interactive page of a finished scan: DIR/view.html (no server, no network).
    View(ViewArgs),
}

#[derive(Debug, Args)]
pub struct ViewArgs {
    /// The scan directory (scan.json, summary.csv, and hits.mcap for the hit panel).
    pub dir: PathBuf,
    /// Periods with a colour of their own, as for `plot --classes`.
    #[arg(long, value_name = "LIST")]
    pub classes: Option<String>,
    #[command(flatten)]
    pub scope: ScopeArgs,
}

/// Which directories a reading command accepts (plot, view, reduce).
#[derive(Debug, Args)]
pub struct ScopeArgs {
    /// Accept one finished shard and show its points alone: every output says
    /// "partial: N of M points", and the other points are left blank.
    #[arg(long)]
    pub partial: bool,
}

impl ScopeArgs {
    pub fn scope(&self) -> rotorsweep::jobs::scandir::Scope {
        match self.partial {
            true => rotorsweep::jobs::scandir::Scope::Partial,
            false => rotorsweep::jobs::scandir::Scope::Whole,
        }
    }
}

#[derive(Debug, Args)]
pub struct ScanArgs {
    #[command(flatten)]
    pub run: RunSettings,
    #[command(flatten)]
    pub output: OutputSettings,
    /// Overwrite a non-empty output directory.
    #[arg(long)]
    pub force: bool,
    /// No progress lines.
    #[arg(long)]
    pub quiet: bool,
    /// Without a terminal: seconds between progress lines.
    #[arg(long, default_value_t = 30.0)]
    pub log_every: f64,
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
}

#[derive(Debug, Args)]
pub struct ValidateArgs {
    #[command(flatten)]
    pub run: RunSettings,
    /// Points compared, picked evenly from the plan (all when the plan is smaller). (Was
    /// `--sample`, which now draws a plan's points: `--sample sobol:N`.)
    #[arg(long = "compare", value_name = "N", default_value_t = 256)]
    pub compare: u64,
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

#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Runs: points times starts (the points rounded to a square grid).
    #[arg(long, default_value_t = 16384)]
    pub runs: u64,
    /// Forcing periods per point (half transient, half recorded).
    #[arg(long, default_value_t = 64)]
    pub periods: u32,
    /// Starts per point: --runs runs as runs/starts grid points (a multi-start scan,
    /// attractor grouping included in the time).
    #[arg(long, default_value_t = 1)]
    pub starts: u32,
    /// Leave out the rk45 row.
    #[arg(long)]
    pub no_rk45: bool,
    /// Leave out every CPU row (and rk45): the GPU adapters' rows and dispatch figures only.
    #[arg(long, conflicts_with_all = ["emulate", "kernel"])]
    pub no_cpu: bool,
    /// Time the GPU kernel alone on every adapter, not the host: its steady-state rate is
    /// the difference of two runs of --runs points without early exit (transients of
    /// --periods and 5 x --periods, 2 periods recorded) over the difference of their
    /// lane-steps, so start-up, compilation and read-back cancel; in both loop shapes, and
    /// with --lanes at each count of lanes in flight.
    #[arg(long, conflicts_with = "emulate")]
    pub kernel: bool,
    /// With --kernel: counts of lanes in flight to time, a rate against lanes curve, in the
    /// adapter's loop shape (default: the adapter's own count alone).
    #[arg(
        long,
        value_name = "N,N,...",
        value_delimiter = ',',
        requires = "kernel"
    )]
    pub lanes: Vec<u32>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Also write every timing as CSV to this new file (a record's raw.csv).
    #[arg(long, value_name = "FILE", conflicts_with = "emulate")]
    pub raw: Option<std::path::PathBuf>,
    /// Integrate nothing: compute the GPU schedule of a GRID x GRID Omega x K map
    /// (Omega 0.05..5, the default transient and record) on a device of --lanes-in-flight
    /// lanes, as the bucket engine and the queue engine build it.
    #[arg(long)]
    pub emulate: bool,
    /// With --emulate: lanes a dispatch may hold (default: an H100's resident lanes, 132 SMs
    /// x 640).
    #[arg(long, default_value_t = 132 * rotorsweep::engine::gpu::queue::RESIDENT_PER_SM, requires = "emulate")]
    pub lanes_in_flight: u32,
    /// With --emulate: the map's side.
    #[arg(long, default_value_t = 1024, requires = "emulate")]
    pub grid: u32,
    /// With --emulate: points per tile.
    #[arg(long, default_value_t = 1 << 18, requires = "emulate")]
    pub tile_points: u64,
    /// With --emulate: also schedule the queue with each point's work as early exit gives
    /// it, measured by integrating a subgrid of K Omega values by every K value of the map on
    /// cpu-f32.
    #[arg(long, value_name = "K", requires = "emulate")]
    pub sample_early_exit: Option<u32>,
    /// With --emulate: lanes of a subgroup, the unit a SIMT device issues for (32: an
    /// NVIDIA warp; 64: an AMD wave64).
    #[arg(long, default_value_t = 32, requires = "emulate")]
    pub subgroup: u32,
    /// With --emulate: what a period end's branch costs a subgroup in the flat loop, in steps
    /// (an estimate from the shader's operation counts; vary it to see what it moves).
    #[arg(long, default_value_t = rotorsweep::jobs::bench::emulate::PERIOD_END_STEPS, requires = "emulate")]
    pub period_end_steps: f64,
}

#[derive(Debug, Args)]
pub struct InfoArgs {
    pub file: PathBuf,
    /// Salvage the complete chunks of a damaged or truncated file into this new file.
    #[arg(long, value_name = "OUT.mcap")]
    pub recover: Option<PathBuf>,
    /// With --recover: replace an existing OUT.mcap.
    #[arg(long, requires = "recover")]
    pub force: bool,
}

#[derive(Debug, Args)]
pub struct InspectArgs {
    /// A finished scan directory: rerun one of its cells (--point or --at) exactly, from the
    /// state its run started from, with the scan's numerics and precision.
    pub dir: Option<PathBuf>,
    /// With DIR: the cell's point index (summary.csv's `point` column).
    #[arg(long, value_name = "N", requires = "dir", conflicts_with = "at")]
    pub point: Option<u64>,
    /// With DIR: the cell nearest to these axis values, e.g. omega=2.31,k=1.2.
    #[arg(long, value_name = "NAME=V,...", requires = "dir")]
    pub at: Option<String>,
    /// With DIR of a `--continuation both` scan: which sweep's run of the cell to rerun.
    #[arg(long, value_parser = ["forward", "backward"], default_value = "forward", requires = "dir")]
    pub direction: String,
    /// With DIR of a multi-start scan: which start of the cell to rerun (default 0).
    #[arg(long, value_name = "S", requires = "dir", conflicts_with = "attractor")]
    pub start: Option<u32>,
    /// With DIR of a multi-start scan: rerun the first start that reached this attractor
    /// (attractors.csv's `attractor` and `rep_start`).
    #[arg(
        long,
        value_name = "A",
        requires = "dir",
        allow_negative_numbers = true
    )]
    pub attractor: Option<i64>,
    #[command(flatten)]
    pub model: ModelSettings,
    #[command(flatten)]
    pub numerics: NumericsSettings,
    /// Forcing periods recorded (every step) after the transient (default 256; with DIR,
    /// the scan's --record).
    #[arg(long)]
    pub record: Option<u32>,
    /// Also write timeseries.csv: every recorded step (tens of MB at the defaults).
    #[arg(long)]
    pub timeseries: bool,
    #[command(flatten)]
    pub figure: FigureArgs,
    /// Output directory.
    #[arg(long, default_value = "out/inspect")]
    pub out: PathBuf,
    /// Overwrite a non-empty output directory.
    #[arg(long)]
    pub force: bool,
}

#[derive(Debug, Args)]
pub struct MergeArgs {
    /// The shard directories (all N of them).
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    #[arg(long)]
    pub out: PathBuf,
    /// Overwrite a non-empty output directory.
    #[arg(long)]
    pub force: bool,
}

#[derive(Debug, Args)]
pub struct PlotArgs {
    pub dir: PathBuf,
    #[command(flatten)]
    pub draw: DrawSettings,
    /// Enlargement: START:STOP of the first axis, or NAME=START:STOP of any map axis
    /// (repeatable); zooms bifurcation diagrams and period and Lyapunov maps.
    #[arg(long, value_name = "[NAME=]START:STOP")]
    pub zoom: Vec<String>,
    /// An orbit metric (whirl_ratio, contact_share, ...) drawn as a panel under a 1-axis
    /// scan's bifurcation diagram (repeatable).
    #[arg(long, value_name = "NAME")]
    pub metric: Vec<String>,
    #[command(flatten)]
    pub figure: FigureArgs,
    #[command(flatten)]
    pub scope: ScopeArgs,
    /// Write the figures into this new (or empty) directory instead of beside the scan's
    /// files, whose own figures stay as they are.
    #[arg(long, value_name = "DIR2")]
    pub out: Option<PathBuf>,
    /// With --out: clear a directory of ours there first.
    #[arg(long, requires = "out")]
    pub force: bool,
}

/// How figures look: size, resolution, which periods get their own colour.
#[derive(Debug, Clone, Args)]
pub struct FigureArgs {
    /// Figure size WxH in pixels at 100 dpi (each figure has its own default).
    #[arg(long, value_name = "WxH")]
    pub size: Option<String>,
    /// PNG resolution: the PNG is SIZE x DPI/100 pixels, fonts and lines scaled with it
    /// (the SVG keeps SIZE).
    #[arg(long, default_value_t = 100)]
    pub dpi: u32,
    /// Periods with a colour of their own, e.g. 1,2,4,8,16 (default 1,2,3,4,5-7,8,16); the
    /// other periods share one grey, and the legend lists them.
    #[arg(long, value_name = "LIST")]
    pub classes: Option<String>,
}

impl FigureArgs {
    /// The look these flags ask for, checked.
    pub fn look(&self) -> Result<rotorsweep::sink::figure::Look, rotorsweep::InputError> {
        let palette = match &self.classes {
            Some(c) => c.parse()?,
            None => Default::default(),
        };
        rotorsweep::sink::figure::Look::new(self.size.as_deref(), self.dpi, palette)
    }
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The scan directory (scan.json, summary.csv).
    pub dir: PathBuf,
    /// The format: zarr (DIR/scan.zarr, a directory; xarray.open_zarr) or netcdf
    /// (DIR/scan.nc; xarray.open_dataset; a build with --features netcdf).
    #[arg(long, default_value = "zarr", value_parser = ["zarr", "netcdf"], conflicts_with = "hits")]
    pub format: String,
    /// Export the section hits instead: `--hits parquet` writes DIR/hits.parquet (one row
    /// per hit: run, point, start, direction, period, 8 states).
    #[arg(long, value_parser = ["parquet"])]
    pub hits: Option<String>,
    /// Where to write it (default: DIR/scan.zarr, DIR/scan.nc or DIR/hits.parquet).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Overwrite an existing file.
    #[arg(long)]
    pub force: bool,
}

#[derive(Debug, Args)]
pub struct ReduceArgs {
    /// The scan directory (scan.json, summary.csv).
    pub dir: PathBuf,
    /// The varied parameters to reduce over, comma-separated (omega,k).
    #[arg(long, value_delimiter = ',', required = true)]
    pub over: Vec<String>,
    /// fraction:CLASS (P1, periodic, nonsync, quasiperiodic, chaotic, diverged),
    /// window:CLASS, max:lyapunov, min:lyapunov, max:attractors, or over the orbit metrics
    /// max:METRIC, min:METRIC, mean:METRIC and fraction:METRIC<VALUE (<, <=, >, >=;
    /// conditions joined by &: fraction:bending_reversal<0.01&coil_current_min>=0).
    #[arg(long)]
    pub stat: String,
    /// Bins per remaining parameter of a point list or sample.
    #[arg(long, default_value_t = 16)]
    pub bins: u32,
    #[command(flatten)]
    pub figure: FigureArgs,
    #[command(flatten)]
    pub scope: ScopeArgs,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Overwrite a non-empty output directory.
    #[arg(long)]
    pub force: bool,
}

#[derive(Debug, Args)]
pub struct ReclassifyArgs {
    pub file: PathBuf,
    /// Classification tolerance (default: the scan's).
    #[arg(long)]
    pub tol: Option<f64>,
    /// Largest period looked for (default: the scan's).
    #[arg(long)]
    pub max_period: Option<u32>,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Overwrite a non-empty output directory.
    #[arg(long)]
    pub force: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_scan_flags() {
        let cli = Cli::try_parse_from([
            "rotorsweep",
            "scan",
            "--axis",
            "omega=0.1:2:5",
            "--axis",
            "k=0:5:3",
            "--set",
            "mu=0.3",
            "--continuation",
            "--transient",
            "50",
            "--record",
            "64",
            "--max-step",
            "0.01",
            "--tol",
            "1e-5",
            "--max-period",
            "16",
            "--engine",
            "cpu-f32",
            "--out",
            "x",
        ])
        .unwrap();
        let Command::Scan(a) = cli.command else {
            panic!("not scan")
        };
        let plan = a.run.to_plan().unwrap();
        assert_eq!(plan.axes.len(), 2);
        assert_eq!(plan.n_points(), 15);
        assert_eq!(plan.params.mu, 0.3);
        assert_eq!(plan.start, rotorsweep::plan::StartMode::Continuation);
        assert_eq!(plan.numerics.transient, 50);
        assert_eq!(plan.numerics.record, 64);
        assert_eq!(plan.numerics.max_step, 0.01);
        assert_eq!(plan.numerics.tol, 1e-5);
        assert_eq!(plan.numerics.max_period, 16);
        assert_eq!(a.run.engine, rotorsweep::engine::kind::EngineKind::CpuF32);
        assert!(Cli::try_parse_from(["rotorsweep", "scan", "--engine", "warp"]).is_err());
        assert!(Cli::try_parse_from(["rotorsweep", "scan", "--record", "-3"]).is_err());

        // No axis: the seed's Figure 3(a) sweep.
        let Command::Scan(a) = Cli::try_parse_from(["rotorsweep", "scan"]).unwrap().command else {
            panic!()
        };
        let plan = a.run.to_plan().unwrap();
        assert_eq!(
            (plan.axes[0].name.as_str(), plan.params.mu, plan.params.k),
            ("omega", 0.0, 0.0)
        );
    }
}
