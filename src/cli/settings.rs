//! The settings of a scan, defined once: each field is a command-line flag (clap) and a key
//! of the `--config` TOML file (serde, [`super::config`]), under the same name, with the same
//! default.
//!
//! [`RunSettings`] is what a run integrates (plan, numerics, engine; `scan` and `validate`
//! take it), [`OutputSettings`] what `scan` writes. The flag groups other commands share are
//! defined here once: [`NumericsSettings`] (`scan`, `validate`, `inspect`), [`ModelSettings`]
//! (`--set` and `--initial`: the same three) and [`DrawSettings`] (`scan` and `plot`).

use std::collections::BTreeMap;
use std::path::PathBuf;

use clap::{Args, FromArgMatches};
use serde::{Deserialize, Serialize};

use rotorsweep::engine::kind::EngineKind;
use rotorsweep::jobs::plot::PlotOptions;
use rotorsweep::model::{PARAM_NAMES, STATE_NAMES};
use rotorsweep::names::Named;
use rotorsweep::outputs::Compression;
use rotorsweep::plan::{
    default_chaos_threshold, parse_initial, Numerics, Plan, PlanRequest, PointSet, Sample,
    SampleMethod, SampleRange, StartMode, StartRange, Starts,
};
use rotorsweep::InputError;

/// The default initial state (the model's), as `--initial` takes it: `0,0,0.01,0,0,0,0,0`.
pub static DEFAULT_INITIAL: std::sync::LazyLock<String> = std::sync::LazyLock::new(|| {
    rotorsweep::model::DEFAULT_INITIAL
        .map(|x| x.to_string())
        .join(",")
});

/// The `--sample` spelling of a method.
fn method_name(m: SampleMethod) -> &'static str {
    match m {
        SampleMethod::Sobol => "sobol",
        SampleMethod::Lhs => "lhs",
        SampleMethod::Random => "random",
    }
}

/// A clap parser for a [`Named`] enum: its names as the possible values.
fn named_parser<T: Named + Send + Sync + Clone>() -> impl clap::builder::TypedValueParser<Value = T>
{
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(T::names())
        .map(|s| T::parse_name(&s).expect("a possible value"))
}

/// How each point is integrated and classified, for `scan`, `validate` and `inspect` alike.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
#[serde(default)]
pub struct NumericsSettings {
    /// Forcing periods discarded before recording.
    #[arg(long, allow_negative_numbers = true, default_value_t = Numerics::default().transient)]
    pub transient: u32,
    /// Largest fixed RK4 step (N = ceil(T / max-step) steps per forcing period).
    #[arg(long, allow_negative_numbers = true, default_value_t = Numerics::default().max_step)]
    pub max_step: f64,
    /// Period tolerance: max-norm distance of positions, in units of the air gap.
    #[arg(long, allow_negative_numbers = true, default_value_t = Numerics::default().tol)]
    pub tol: f64,
    /// Largest period looked for.
    #[arg(long, allow_negative_numbers = true, default_value_t = Numerics::default().max_period)]
    pub max_period: u32,
    /// Also compute each point's largest Lyapunov exponent over its recorded periods
    /// (tangent equations; all engines).
    #[arg(long)]
    pub lyapunov: bool,
    /// With --lyapunov: non-synchronous points above this exponent (1/tau) are chaotic.
    #[arg(long, allow_negative_numbers = true, default_value_t = default_chaos_threshold())]
    pub chaos_threshold: f64,
    /// Also compute each periodic run's Floquet multipliers (the eigenvalues of its p-period
    /// map's monodromy, f64 from its last section hit), the stability margin and
    /// bifurcations.csv (all engines).
    #[arg(long)]
    pub floquet: bool,
    /// With --floquet: bisect each located bifurcation N times with extra runs (CPU f64,
    /// each from the state the sweep carried there), to 2^-N of a grid step.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub refine: u32,
}

impl Default for NumericsSettings {
    fn default() -> Self {
        clap_defaults()
    }
}

impl NumericsSettings {
    /// These settings with `record` recorded periods and the rest of the numerics' defaults.
    pub fn numerics(&self, record: u32) -> Numerics {
        Numerics {
            transient: self.transient,
            record,
            max_step: self.max_step,
            tol: self.tol,
            max_period: self.max_period,
            lyapunov: self.lyapunov,
            chaos_threshold: self.chaos_threshold,
            floquet: self.floquet,
            refine: self.refine,
            ..Numerics::default()
        }
    }

    /// The flags that give `n` (the rest of it is not theirs).
    pub fn of(n: &Numerics) -> NumericsSettings {
        NumericsSettings {
            transient: n.transient,
            max_step: n.max_step,
            tol: n.tol,
            max_period: n.max_period,
            lyapunov: n.lyapunov,
            chaos_threshold: n.chaos_threshold,
            floquet: n.floquet,
            refine: n.refine,
        }
    }
}

/// The model's point: parameter values and the initial state, for `scan`, `validate` and
/// `inspect` alike.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
#[serde(default)]
pub struct ModelSettings {
    /// Fix a parameter NAME=VALUE (repeatable); seed values otherwise.
    #[arg(long = "set", value_name = "NAME=VALUE")]
    #[serde(with = "set_table", skip_serializing_if = "Vec::is_empty")]
    pub set: Vec<String>,
    /// Initial state, 8 comma-separated numbers xd,yd,xj,yj,vxd,vyd,vxj,vyj.
    #[arg(long, value_name = "S", default_value = DEFAULT_INITIAL.as_str())]
    #[serde(with = "number_list")]
    pub initial: String,
}

impl Default for ModelSettings {
    fn default() -> Self {
        clap_defaults()
    }
}

/// How a scan's figures show it, for `scan` and `plot` alike.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
#[serde(default)]
pub struct DrawSettings {
    /// State coordinate of the bifurcation diagram: xd yd xj yj vxd vyd vxj vyj.
    #[arg(long, default_value = "xj")]
    pub coord: String,
    /// basin_stability_map.png shows the fraction of starts reaching this class (P1, P2, ...,
    /// nonsync) instead of the dominant attractor.
    #[arg(long, value_name = "CLASS")]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stability_class: Option<String>,
}

impl Default for DrawSettings {
    fn default() -> Self {
        clap_defaults()
    }
}

impl DrawSettings {
    /// The figures' options these flags ask for, checked.
    pub fn options(&self) -> Result<PlotOptions, InputError> {
        if !STATE_NAMES.contains(&self.coord.as_str()) {
            return Err(InputError::new(format!(
                "--coord '{}': allowed {}",
                self.coord,
                STATE_NAMES.join(", ")
            )));
        }
        Ok(PlotOptions {
            coord: self.coord.clone(),
            stability_class: self
                .stability_class
                .as_deref()
                .map(parse_class)
                .transpose()?,
            ..Default::default()
        })
    }
}

/// What a run integrates: the plan, its numerics and the engine.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
#[serde(default)] // unknown keys: `ConfigFile` checks them against the flags
pub struct RunSettings {
    /// A grid axis NAME=START:STOP:COUNT (inclusive; up to 8 axes in all, the first is the
    /// continuation axis), or an initial-state axis (xd0 yd0 xj0 yj0 vxd0 vyd0 vxj0 vyj0): a
    /// grid of starts at every point. Without any: one point where --set fixes omega, else
    /// the seed's Figure 3(a) sweep, omega=0.05:5:496 with mu=0 and k=0 unless --set says
    /// otherwise.
    #[arg(long = "axis", value_name = "NAME=START:STOP:COUNT")]
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub axis: Vec<String>,
    #[command(flatten)]
    #[serde(flatten)]
    pub model: ModelSettings,
    /// Along the first axis, start each point from the previous point's final state;
    /// `--continuation both` sweeps forward, then back from the forward sweep's last state.
    #[arg(long, value_name = "both", num_args = 0..=1, default_missing_value = "forward",
          value_parser = ["forward", "both"])]
    #[serde(with = "continuation", skip_serializing_if = "Option::is_none")]
    pub continuation: Option<String>,
    /// Starts per point: a scrambled Sobol sequence in the --start-range box.
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub starts: Option<u32>,
    /// The interval NAME=LO:HI (NAME a state component: xd yd xj yj vxd vyd vxj vyj) that
    /// --starts draws from (repeatable); components not named take --initial.
    #[arg(long = "start-range", value_name = "NAME=LO:HI")]
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub start_range: Vec<String>,
    /// Scrambling seed of the --starts Sobol sequence.
    #[arg(
        long,
        value_name = "SEED",
        allow_negative_numbers = true,
        default_value_t = 0
    )]
    pub start_seed: u32,
    /// A point list instead of axes: a CSV file with a header of parameter names (and,
    /// optionally, initial-state columns xj0 ...), one point per row.
    #[arg(long, value_name = "FILE.csv")]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub points: Option<std::path::PathBuf>,
    /// A sample instead of axes: sobol:N, lhs:N or random:N points in the --range box.
    #[arg(long, value_name = "METHOD:N")]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sample: Option<String>,
    /// A parameter range NAME=LO:HI[:log] of --sample (repeatable).
    #[arg(long = "range", value_name = "NAME=LO:HI[:log]")]
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub range: Vec<String>,
    /// The seed of --sample.
    #[arg(
        long,
        value_name = "SEED",
        allow_negative_numbers = true,
        default_value_t = 0
    )]
    pub seed: u32,
    #[command(flatten)]
    #[serde(flatten)]
    pub numerics: NumericsSettings,
    /// Section hits recorded per point.
    #[arg(long, allow_negative_numbers = true, default_value_t = Numerics::default().record)]
    pub record: u32,
    /// Relative tolerance of the rk45 engine.
    #[arg(long, allow_negative_numbers = true, default_value_t = Numerics::default().rtol)]
    pub rtol: f64,
    /// Absolute tolerance of the rk45 engine.
    #[arg(long, allow_negative_numbers = true, default_value_t = Numerics::default().atol)]
    pub atol: f64,
    /// Run every point's full --transient: no early exit once its section hits repeat
    /// (docs/performance.md, "Early exit"). Early exit is on by default for fresh starts
    /// (never with --lyapunov: the tangent vector needs the whole transient).
    #[arg(long)]
    pub no_early_exit: bool,
    /// Early exit for --continuation sweeps too (off by default there: a carried state
    /// nudged in its 9th digit moves a sweep across coexisting branches, as a 1e-12 nudge of
    /// the start does; results/early-exit/REPORT.md).
    #[arg(long)]
    pub early_exit: bool,
    /// Engine: auto (gpu on a hardware adapter for 4096 chains and more, else cpu-f32, or cpu
    /// without any adapter), gpu (WGSL, f32), cpu (SIMD f64),
    /// cpu-f32 (SIMD f32, the shader's CPU twin), cpu-scalar (the baseline), rk45 (adaptive
    /// Dormand-Prince, the reference).
    #[arg(long, value_parser = named_parser::<EngineKind>(), default_value_t = EngineKind::Auto)]
    pub engine: EngineKind,
    /// Pick the wgpu adapter whose name contains this (see `rotorsweep adapters`).
    #[arg(long, value_name = "SUBSTRING")]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub adapter: Option<String>,
}

/// What `scan` writes, and where.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
#[serde(default)] // unknown keys: `ConfigFile` checks them against the flags
pub struct OutputSettings {
    /// Output directory.
    #[arg(long, default_value = "out/scan")]
    pub out: PathBuf,
    /// Chunk compression of hits.mcap.
    #[arg(long, value_parser = named_parser::<Compression>(), default_value_t = Compression::Zstd)]
    pub compression: Compression,
    /// Do not write hits.mcap (summary.csv and scan.json only).
    #[arg(long)]
    pub no_hits: bool,
    /// Do not draw figures.
    #[arg(long)]
    pub no_plots: bool,
    #[command(flatten)]
    #[serde(flatten)]
    pub draw: DrawSettings,
    /// Chains (points, when starting fresh) per tile, the checkpoint unit (default: the
    /// engine's preference).
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tile: Option<u64>,
    /// Fresh tiles the engine may run at once, each still written as soon as it is complete:
    /// the GPU runs them as one queue so that a tile's longest points leave no lanes idle
    /// (default: the engine's choice; the CPU engines run one at a time).
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tiles_in_flight: Option<i64>,
}

/// The defaults of a clap-derived struct: what parsing no flags gives.
fn clap_defaults<T: Args + FromArgMatches>() -> T {
    let cmd = T::augment_args(clap::Command::new("defaults"));
    T::from_arg_matches(&cmd.get_matches_from(["defaults"])).expect("defaults parse")
}

impl Default for RunSettings {
    fn default() -> Self {
        clap_defaults()
    }
}

impl Default for OutputSettings {
    fn default() -> Self {
        clap_defaults()
    }
}

/// The ids (= long flag names with `_`, = config keys) of a clap-derived struct.
pub fn ids<T: Args>() -> Vec<String> {
    T::augment_args(clap::Command::new("ids"))
        .get_arguments()
        .map(|a| a.get_id().to_string())
        .collect()
}

impl RunSettings {
    /// Turn the settings into a validated plan: the flags copied into a request, whose rules
    /// are the plan's ([`Plan::resolve`]).
    pub fn to_plan(&self) -> anyhow::Result<Plan> {
        if self.early_exit && self.no_early_exit {
            let m = "--early-exit and --no-early-exit: give one of them";
            return Err(InputError::new(m.to_string()).into());
        }
        let request = PlanRequest {
            axes: self
                .axis
                .iter()
                .map(|a| a.parse())
                .collect::<Result<_, _>>()?,
            points: self.point_set()?,
            sets: self.model.set.clone(),
            initial: parse_initial(&self.model.initial)?,
            start: match self.continuation.as_deref() {
                None => StartMode::Fresh,
                Some("both") => StartMode::Both,
                Some(_) => StartMode::Continuation,
            },
            starts: self.sobol_starts()?,
            numerics: self.numerics(),
            early_exit: match (self.early_exit, self.no_early_exit) {
                (true, _) => Some(true),
                (_, true) => Some(false),
                _ => None,
            },
        };
        Ok(Plan::resolve(request)?)
    }

    /// `--points FILE` or `--sample` with its ranges and seed; a range without `--sample`
    /// is an error.
    fn point_set(&self) -> anyhow::Result<Option<PointSet>> {
        if let Some(path) = &self.points {
            if let Some(s) = &self.sample {
                let m = format!(
                    "--points {} and --sample {s}: give the points one way",
                    path.display()
                );
                return Err(InputError::new(m).into());
            }
            if let Some(r) = self.range.first() {
                let m = format!(
                    "--range {r}: a --points file gives its points; --range bounds a --sample"
                );
                return Err(InputError::new(m).into());
            }
            return Ok(Some(PointSet::read_csv(path)?));
        }
        let ranges: Vec<SampleRange> = self
            .range
            .iter()
            .map(|r| r.parse())
            .collect::<Result<_, _>>()?;
        let Some(text) = &self.sample else {
            if let Some(r) = self.range.first() {
                let m = format!(
                    "--range {r}: give the sample with --sample sobol:N (or lhs:N, random:N)"
                );
                return Err(InputError::new(m).into());
            }
            return Ok(None);
        };
        let (method, count) = rotorsweep::plan::points::parse_sample(text)?;
        if ranges.is_empty() {
            let m = format!("--sample {text}: give the box with --range NAME=LO:HI (repeatable)");
            return Err(InputError::new(m).into());
        }
        if let Some(i) =
            (1..ranges.len()).find(|&i| ranges[..i].iter().any(|r| r.name == ranges[i].name))
        {
            let m = format!(
                "--range {}: {} is given twice",
                self.range[i], ranges[i].name
            );
            return Err(InputError::new(m).into());
        }
        let sample = Sample {
            method,
            count,
            ranges,
            seed: self.seed,
        };
        Ok(Some(PointSet::of_sample(sample)))
    }

    /// `--starts` with its boxes and seed; a box without `--starts` is an error.
    fn sobol_starts(&self) -> anyhow::Result<Option<Starts>> {
        let ranges: Vec<StartRange> = self
            .start_range
            .iter()
            .map(|r| r.parse())
            .collect::<Result<_, _>>()?;
        match self.starts {
            Some(count) => Ok(Some(Starts {
                count,
                ranges,
                seed: self.start_seed,
            })),
            None if !ranges.is_empty() => Err(InputError::new(format!(
                "--start-range {}: give the number of starts with --starts N",
                self.start_range[0]
            ))
            .into()),
            None => Ok(None),
        }
    }

    /// Check what a plan does not hold: that `--adapter` goes with an engine that uses it.
    pub fn check_engine(&self) -> Result<(), InputError> {
        match (&self.adapter, self.engine) {
            (
                Some(a),
                EngineKind::Cpu | EngineKind::CpuF32 | EngineKind::CpuScalar | EngineKind::Rk45,
            ) => Err(InputError::new(format!(
                "--adapter '{a}': applies to --engine gpu or auto, not --engine {}",
                self.engine
            ))),
            _ => Ok(()),
        }
    }

    /// The numerics these settings give (not validated).
    pub fn numerics(&self) -> Numerics {
        Numerics {
            rtol: self.rtol,
            atol: self.atol,
            early_exit: !self.no_early_exit,
            ..self.numerics.numerics(self.record)
        }
    }

    /// Settings that give exactly `plan`: every fixed parameter spelled out (so a printed
    /// config does not depend on the seed defaults), the engine and adapter as given.
    pub fn resolved(plan: &Plan, engine: EngineKind, adapter: Option<String>) -> Self {
        let varied = plan.varied_params();
        let set = PARAM_NAMES
            .iter()
            .enumerate()
            .filter(|(_, n)| !varied.iter().any(|v| v == **n))
            .map(|(i, n)| format!("{n}={}", plan.params.get(i)))
            .collect();
        let n = plan.numerics;
        let starts = plan.starts.as_ref();
        let sample = plan.points.as_ref().and_then(|p| p.sample.as_ref());
        RunSettings {
            axis: plan
                .axes
                .iter()
                .chain(&plan.state_axes)
                .map(|x| x.to_string())
                .collect(),
            model: ModelSettings {
                set,
                initial: plan.initial.map(|x| x.to_string()).join(","),
            },
            continuation: match plan.start {
                StartMode::Fresh => None,
                StartMode::Continuation => Some("forward".into()),
                StartMode::Both => Some("both".into()),
            },
            starts: starts.map(|s| s.count),
            start_range: starts
                .iter()
                .flat_map(|s| &s.ranges)
                .map(|r| format!("{}={}:{}", r.name, r.lo, r.hi))
                .collect(),
            start_seed: starts.map_or(0, |s| s.seed),
            points: plan
                .points
                .as_ref()
                .and_then(|p| p.file.as_ref())
                .map(Into::into),
            sample: sample.map(|s| format!("{}:{}", method_name(s.method), s.count)),
            range: sample
                .iter()
                .flat_map(|s| &s.ranges)
                .map(|r| {
                    format!(
                        "{}={}:{}{}",
                        r.name,
                        r.lo,
                        r.hi,
                        if r.log { ":log" } else { "" }
                    )
                })
                .collect(),
            seed: sample.map_or(0, |s| s.seed),
            numerics: NumericsSettings::of(&n),
            record: n.record,
            rtol: n.rtol,
            atol: n.atol,
            no_early_exit: plan.start == StartMode::Fresh && !n.early_exit,
            early_exit: plan.start != StartMode::Fresh && n.early_exit,
            engine,
            adapter,
        }
    }
}

/// Most fresh tiles `--tiles-in-flight` allows.
pub const MAX_TILES_IN_FLIGHT: i64 = 64;

impl OutputSettings {
    /// Check what the plan does not: the figures' flags and the tile size.
    pub fn validate(&self) -> Result<(), InputError> {
        self.draw.options()?;
        if self.tile == Some(0) {
            return Err(InputError::new("--tile: allowed >= 1 chains per tile"));
        }
        if let Some(k) = self
            .tiles_in_flight
            .filter(|k| !(1..=MAX_TILES_IN_FLIGHT).contains(k))
        {
            return Err(InputError::new(format!(
                "--tiles-in-flight {k}: allowed 1..={MAX_TILES_IN_FLIGHT}"
            )));
        }
        Ok(())
    }
}

/// A class name (`P1` .. `P{max}`, `nonsync`) as a period code.
pub fn parse_class(text: &str) -> Result<i32, InputError> {
    if text == "nonsync" {
        return Ok(0);
    }
    text.strip_prefix('P')
        .and_then(|p| p.parse::<i32>().ok())
        .filter(|p| *p >= 1)
        .ok_or_else(|| {
            InputError::new(format!(
                "--stability-class '{text}': allowed P1, P2, ... (a period) or nonsync"
            ))
        })
}

/// `--set` values as a TOML table `{ name = value }`.
mod set_table {
    use super::*;

    pub fn serialize<S: serde::Serializer>(v: &[String], s: S) -> Result<S::Ok, S::Error> {
        let mut m = BTreeMap::new();
        for item in v {
            let (k, x) = item
                .split_once('=')
                .ok_or_else(|| serde::ser::Error::custom(format!("--set '{item}'")))?;
            let x: f64 = x
                .trim()
                .parse()
                .map_err(|_| serde::ser::Error::custom(format!("--set '{item}'")))?;
            m.insert(k.trim().to_string(), x);
        }
        m.serialize(s)
    }

    pub fn deserialize<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<String>, D::Error> {
        let m = BTreeMap::<String, f64>::deserialize(d)?;
        Ok(m.into_iter().map(|(k, v)| format!("{k}={v}")).collect())
    }
}

/// `--continuation` in a config file: `"forward"`, `"both"`, or `true` (forward) / `false`.
mod continuation {
    use super::*;

    pub fn serialize<S: serde::Serializer>(v: &Option<String>, s: S) -> Result<S::Ok, S::Error> {
        v.as_deref().unwrap_or("forward").serialize(s)
    }

    pub fn deserialize<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<String>, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Value {
            Flag(bool),
            Mode(String),
        }
        match Value::deserialize(d)? {
            Value::Flag(true) => Ok(Some("forward".into())),
            Value::Flag(false) => Ok(None),
            Value::Mode(m) if m == "forward" || m == "both" => Ok(Some(m)),
            Value::Mode(m) => Err(serde::de::Error::custom(format!(
                "continuation = '{m}': allowed \"forward\", \"both\", true or false"
            ))),
        }
    }
}

/// `--initial` as a TOML list of numbers.
mod number_list {
    use super::*;

    pub fn serialize<S: serde::Serializer>(v: &str, s: S) -> Result<S::Ok, S::Error> {
        let nums: Result<Vec<f64>, _> = v.split(',').map(|x| x.trim().parse::<f64>()).collect();
        nums.map_err(|_| serde::ser::Error::custom(format!("--initial '{v}'")))?
            .serialize(s)
    }

    pub fn deserialize<'de, D: serde::Deserializer<'de>>(d: D) -> Result<String, D::Error> {
        let v = Vec::<f64>::deserialize(d)?;
        Ok(v.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(","))
    }
}
