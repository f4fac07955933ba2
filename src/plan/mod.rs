//! A scan plan: which parameter points, from which initial states, with which numerics.
//!
//! Points form a grid of 0 to 3 axes over any of the twelve parameters, the rest fixed. The
//! point index runs with the **first axis fastest**: `index = i0 + n0 (i1 + n1 i2)`.
//!
//! Each point runs from one or more starts ([`starts`]: initial-state axes and `--starts`).
//! The engines integrate **runs**: one start of one point, in one direction for
//! `--continuation both`. Runs form chains (state carried from position to position), and the
//! run index is `chain * chain_len + position`, where chain `c` is start `c % S` of grid chain
//! `c / S` (S starts a point). A grid chain is one point when starting fresh, else all points
//! along the first axis for fixed values of the others: `n0` positions forward, and for
//! `both` `n0` more backward (position `n0 + j` is axis index `n0 - 1 - j`). So a chain is a
//! contiguous run range and all starts of a point are S consecutive chains: tiles and shards
//! cut on S-chain boundaries by arithmetic, and a tile holds every start of its points. With
//! one start and one direction, run index = point index.

use std::ops::Range;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::model::{ParamError, Params, State, DEFAULT_INITIAL, PARAM_NAMES};

pub mod coverage;
pub mod points;
pub mod starts;

pub use coverage::Coverage;
pub use points::{PointSet, Sample, SampleMethod, SampleRange};
pub use starts::{StartRange, Starts, STATE_NAMES};

/// The default `--tol`: 1e-4 of the air gap (max norm of the positions, see
/// [`crate::section::position_distance`]).
///
/// Why: an f32 RK4 orbit at the default step agrees with the f64 reference to ~1e-5 on
/// periodic attractors (see `tests/gpu.rs` and the `validate` command), so 1e-4 leaves a
/// factor of 10 for rounding; and the default transient of 1000 periods decays far below it
/// at periodic points away from bifurcations, while chaotic and quasi-periodic orbits spread
/// over 1e-2 and more. Near a period-doubling point the splitting of the orbit is below any
/// tolerance, so the boundary moves by a small amount that shrinks with `tol`.
pub const DEFAULT_TOL: f64 = 1e-4;

/// Largest grid a plan accepts (point indices stay below 2^32 on the GPU with room to spare).
pub const MAX_POINTS: u64 = 1 << 30;
/// Most section hits recorded per point (`--record`).
pub const MAX_RECORD: u32 = 1 << 20;
/// Most forcing periods a point integrates (`--transient` + `--record`); the GPU counts
/// periods in 32 bits.
pub const MAX_PERIODS: u64 = 1 << 30;
/// Most RK4 steps per forcing period, N = ceil(T / max-step): each point's forcing table holds
/// 2N + 1 entries.
pub const MAX_STEPS_PER_PERIOD: u64 = 1 << 20;
/// At most this many axes (parameter and initial-state axes together).
pub const MAX_AXES: usize = 8;

/// A plan that cannot be run, with the field and what is allowed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("--axis '{0}': expected NAME=START:STOP:COUNT[:log] or NAME=V1,V2,..., e.g. omega=0.05:5:200, omega=0.1:10:50:log or mu=0,0.1,0.2")]
    AxisSyntax(String),
    #[error("--axis '{0}': a log axis needs START > 0 and STOP > 0")]
    AxisLog(String),
    #[error("--axis '{text}': {what} '{value}' is not a number")]
    AxisNumber {
        text: String,
        what: &'static str,
        value: String,
    },
    #[error("--axis '{0}': COUNT must be an integer >= 1")]
    AxisCount(String),
    #[error("--set {0}: given twice; a parameter takes one value")]
    SetTwice(String),
    #[error("--set '{0}': expected NAME=VALUE, e.g. mu=0.2")]
    SetSyntax(String),
    #[error("--set '{text}': '{value}' is not a number")]
    SetNumber { text: String, value: String },
    #[error("{0}")]
    Param(#[from] ParamError),
    #[error("--axis {name}: {source}")]
    AxisParam { name: String, source: ParamError },
    #[error("too many axes: {0} given, at most {MAX_AXES} allowed (parameter and initial-state axes together)")]
    TooManyAxes(usize),
    #[error("parameter '{0}' is given as an axis twice")]
    DuplicateAxis(String),
    #[error("the grid has {0} points; at most {MAX_POINTS} allowed (split it into shards or several scans)")]
    TooLarge(u128),
    #[error(
        "--initial: expected 8 comma-separated numbers (xd,yd,xj,yj,vxd,vyd,vxj,vyj), got '{0}'"
    )]
    Initial(String),
    #[error("--initial: the journal must start inside the magnet gap (|xj| < 1 and |yj| < 1)")]
    InitialOutside,
    #[error("{field} = {value}: allowed {range}")]
    Numerics {
        field: &'static str,
        value: String,
        range: &'static str,
    },
    #[error("{0}")]
    Limit(Box<Limit>),
    #[error(
        "--axis '{0}': unknown parameter '{0}' (parameters: {params}; initial-state axes: {states})",
        params = PARAM_NAMES.join(", "),
        states = starts::state_axis_names()
    )]
    AxisName(String),
    #[error("'{0}': not a state component (known: {names})", names = STATE_NAMES.join(", "))]
    StartName(String),
    #[error("--start-range '{0}': expected NAME=LO:HI with LO < HI, e.g. xj=-0.4:0.4")]
    StartRange(String),
    #[error("--starts needs at least one --start-range NAME=LO:HI (the box the starts fill)")]
    StartRangeMissing,
    #[error("--start-range {0}: the component is already an initial-state axis or range")]
    StartTwice(String),
    #[error("{field} = {value}: the journal must start inside the magnet poles (|xj|, |yj| < 1)")]
    StartOutside { field: String, value: String },
    #[error("{0}")]
    Points(String),
    #[error("--continuation: the first axis must be a parameter axis ({0} is not one, or none is given)")]
    ContinuationAxis(String),
}

/// A derived size over its limit: the flag, its value, what it makes, and the limit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field} = {value}: {what} is {amount}; at most {limit} allowed ({hint})")]
pub struct Limit {
    pub field: &'static str,
    pub value: String,
    pub what: &'static str,
    pub amount: String,
    pub limit: String,
    pub hint: &'static str,
}

impl Limit {
    /// A limit error of `field` = `value`, whose `what` is over its limit (see `is`).
    fn error(field: &'static str, value: String, what: &'static str) -> Self {
        Limit {
            field,
            value,
            what,
            amount: String::new(),
            limit: String::new(),
            hint: "",
        }
    }

    /// What it amounts to, and the limit.
    fn is(mut self, amount: String, limit: u64) -> Self {
        (self.amount, self.limit) = (amount, limit.to_string());
        self
    }

    /// How to stay within it; the finished error.
    fn hint(mut self, hint: &'static str) -> PlanError {
        self.hint = hint;
        PlanError::Limit(Box::new(self))
    }
}

/// How an axis's values are spaced.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Scale {
    /// Evenly spaced.
    #[default]
    Linear,
    /// Evenly spaced in the logarithm (`NAME=LO:HI:COUNT:log`).
    Log,
}

impl Scale {
    fn is_linear(&self) -> bool {
        *self == Scale::Linear
    }
}

/// One grid axis: `count` values from `start` to `stop` inclusive, evenly spaced (in the
/// logarithm for a log axis), or an explicit list of values (`start`, `stop` and `count` then
/// are the list's first, last and length).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    pub name: String,
    pub start: f64,
    pub stop: f64,
    pub count: u32,
    #[serde(default, skip_serializing_if = "Scale::is_linear")]
    pub scale: Scale,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub values: Vec<f64>,
}

/// `x` or the shortest decimal of at most 12 significant digits within 2 ulps of it: axis
/// values computed as `0.06` plus rounding print as `0.06`, while a value with no short
/// decimal (1/3, sqrt 10) is kept as computed.
pub fn snap_decimal(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let ulp = f64::EPSILON * x.abs();
    for digits in 1..=12 {
        let r: f64 = format!("{:.*e}", digits - 1, x).parse().expect("a number");
        if (r - x).abs() <= 2.0 * ulp {
            return r;
        }
    }
    x
}

impl Axis {
    /// A linear axis.
    pub fn linear(name: &str, start: f64, stop: f64, count: u32) -> Self {
        Axis {
            name: name.into(),
            start,
            stop,
            count,
            scale: Scale::Linear,
            values: Vec::new(),
        }
    }

    /// Is this an initial-state axis (`xj0`)?
    pub fn is_state(&self) -> bool {
        starts::state_axis_index(&self.name).is_some()
    }

    /// Index of this axis's parameter in [`PARAM_NAMES`].
    pub fn param_index(&self) -> usize {
        Params::index_of(&self.name).expect("validated axis name")
    }

    /// The `i`-th value (`start` when `count` is 1). Computed from the index, never
    /// accumulated, and snapped to the shortest decimal within 2 ulps ([`snap_decimal`]).
    pub fn value(&self, i: u32) -> f64 {
        if !self.values.is_empty() {
            return self.values[i as usize];
        }
        if self.count <= 1 || i == 0 {
            return self.start;
        }
        if i + 1 == self.count {
            return self.stop;
        }
        let m = (self.count - 1) as f64;
        let v = match self.scale {
            // One division of the weighted ends: exact for integer-valued ends.
            Scale::Linear => (self.start * (m - i as f64) + self.stop * i as f64) / m,
            Scale::Log => {
                let (a, b) = (self.start.ln(), self.stop.ln());
                ((a * (m - i as f64) + b * i as f64) / m).exp()
            }
        };
        snap_decimal(v)
    }

    /// The axis with `count` of its values: the same ends (a list: evenly spaced picks).
    pub fn subsample(&self, count: u32) -> Axis {
        if self.values.is_empty() {
            return Axis {
                count,
                ..self.clone()
            };
        }
        let m = (self.count - 1) as u64;
        let k = (count.max(2) - 1) as u64;
        let values: Vec<f64> = (0..count as u64)
            .map(|i| self.values[(i * m / k) as usize])
            .collect();
        Axis {
            start: values[0],
            stop: values[values.len() - 1],
            count,
            values,
            ..self.clone()
        }
    }

    /// The smallest and largest value.
    pub fn extent(&self) -> (f64, f64) {
        if self.values.is_empty() {
            (self.start.min(self.stop), self.start.max(self.stop))
        } else {
            let lo = self.values.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = self
                .values
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max);
            (lo, hi)
        }
    }
}

impl std::fmt::Display for Axis {
    /// The `--axis` text that parses back to this axis.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if !self.values.is_empty() {
            let v: Vec<String> = self.values.iter().map(|x| x.to_string()).collect();
            return write!(f, "{}={}", self.name, v.join(","));
        }
        write!(
            f,
            "{}={}:{}:{}",
            self.name, self.start, self.stop, self.count
        )?;
        if self.scale == Scale::Log {
            write!(f, ":log")?;
        }
        Ok(())
    }
}

impl FromStr for Axis {
    type Err = PlanError;
    fn from_str(text: &str) -> Result<Self, PlanError> {
        let (name, range) = text
            .split_once('=')
            .ok_or_else(|| PlanError::AxisSyntax(text.into()))?;
        let name = name.trim();
        if Params::index_of(name).is_err() && starts::state_axis_index(name).is_none() {
            return Err(PlanError::AxisName(name.into()));
        }
        let num = |what, v: &str| {
            v.trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| PlanError::AxisNumber {
                    text: text.into(),
                    what,
                    value: v.into(),
                })
        };
        if range.contains(',') {
            let values = range
                .split(',')
                .map(|v| num("VALUE", v))
                .collect::<Result<Vec<f64>, _>>()?;
            return Ok(Axis {
                start: values[0],
                stop: values[values.len() - 1],
                count: values.len() as u32,
                values,
                ..Axis::linear(name, 0.0, 0.0, 0)
            });
        }
        let parts: Vec<&str> = range.split(':').collect();
        let scale = match parts.get(3).map(|s| s.trim()) {
            None => Scale::Linear,
            Some("log") if parts.len() == 4 => Scale::Log,
            Some(_) => return Err(PlanError::AxisSyntax(text.into())),
        };
        if parts.len() < 3 {
            // A single value is a one-point list.
            return match parts.as_slice() {
                [v] => Ok(Axis {
                    values: vec![num("VALUE", v)?],
                    ..Axis::linear(name, num("VALUE", v)?, num("VALUE", v)?, 1)
                }),
                _ => Err(PlanError::AxisSyntax(text.into())),
            };
        }
        let start = num("START", parts[0])?;
        let stop = num("STOP", parts[1])?;
        let count: u32 = parts[2]
            .trim()
            .parse()
            .ok()
            .filter(|c| *c >= 1)
            .ok_or_else(|| PlanError::AxisCount(text.into()))?;
        if scale == Scale::Log && !(start > 0.0 && stop > 0.0) {
            return Err(PlanError::AxisLog(text.into()));
        }
        Ok(Axis {
            scale,
            ..Axis::linear(name, start, stop, count)
        })
    }
}

/// Parse `NAME=VALUE` for `--set`.
pub fn parse_set(text: &str) -> Result<(usize, f64), PlanError> {
    let (name, value) = text
        .split_once('=')
        .ok_or_else(|| PlanError::SetSyntax(text.into()))?;
    let idx = Params::index_of(name.trim())?;
    let v = value
        .trim()
        .parse::<f64>()
        .map_err(|_| PlanError::SetNumber {
            text: text.into(),
            value: value.into(),
        })?;
    Params::check_value(PARAM_NAMES[idx], v)?;
    Ok((idx, v))
}

/// Parse every `--set`: each parameter at most once.
pub fn parse_sets(texts: &[String]) -> Result<Vec<(usize, f64)>, PlanError> {
    let mut out: Vec<(usize, f64)> = Vec::new();
    for t in texts {
        let (idx, v) = parse_set(t)?;
        if out.iter().any(|(i, _)| *i == idx) {
            return Err(PlanError::SetTwice(PARAM_NAMES[idx].into()));
        }
        out.push((idx, v));
    }
    Ok(out)
}

/// Two numbers `A<sep>B` (`--shard 2/4`, `--range 0:2.5`); `None` if malformed.
pub fn parse_pair<T: FromStr>(text: &str, sep: char) -> Option<(T, T)> {
    let (a, b) = text.split_once(sep)?;
    Some((a.trim().parse().ok()?, b.trim().parse().ok()?))
}

/// Parse `--initial` (8 comma-separated numbers).
pub fn parse_initial(text: &str) -> Result<State<f64>, PlanError> {
    let v: Vec<f64> = text
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| PlanError::Initial(text.into()))?;
    let s: State<f64> = v.try_into().map_err(|_| PlanError::Initial(text.into()))?;
    if s.iter().any(|x| !x.is_finite()) {
        return Err(PlanError::Initial(text.into()));
    }
    Ok(s)
}

/// Check an initial state: finite, and the journal inside the magnet gap.
pub fn check_initial(s: &State<f64>) -> Result<(), PlanError> {
    if s.iter().any(|x| !x.is_finite()) {
        return Err(PlanError::Initial(format!("{s:?}")));
    }
    if s[2].abs() >= 1.0 || s[3].abs() >= 1.0 {
        return Err(PlanError::InitialOutside);
    }
    Ok(())
}

/// A unit of work: a block of chains and a segment of positions along them (the first axis).
/// Under fresh starts a chain is one point and the segment is `0..1`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Tile {
    pub chains: Range<u64>,
    pub positions: Range<u32>,
}

impl Tile {
    /// Runs of the tile (chains times positions).
    pub fn n_runs(&self) -> u64 {
        (self.chains.end - self.chains.start) * (self.positions.end - self.positions.start) as u64
    }
}

/// How each point's integration starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StartMode {
    /// Every point from the plan's initial state.
    Fresh,
    /// Along the first axis, each point from the previous point's final state.
    Continuation,
    /// Continuation forward along the first axis, then backward from the forward sweep's
    /// last state (hysteresis).
    Both,
}

/// Which start and direction of which point a run is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunPoint {
    pub point: u64,
    /// Start index within the point.
    pub start: u32,
    /// The backward sweep of `--continuation both`.
    pub backward: bool,
}

impl RunPoint {
    /// `forward` or `backward`, the `direction` column.
    pub fn direction(&self) -> &'static str {
        if self.backward {
            "backward"
        } else {
            "forward"
        }
    }
}

/// Integration and classification settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Numerics {
    /// Forcing periods discarded before recording.
    pub transient: u32,
    /// Section hits recorded per point.
    pub record: u32,
    /// Largest fixed RK4 step; N = ceil(T / max_step) steps per period.
    pub max_step: f64,
    /// Classification tolerance (max-norm on positions, units of the air gap).
    pub tol: f64,
    /// Largest period looked for.
    pub max_period: u32,
    /// Relative tolerance of the rk45 reference.
    pub rtol: f64,
    /// Absolute tolerance of the rk45 reference.
    pub atol: f64,
    /// Also compute each point's largest Lyapunov exponent (tangent equations).
    #[serde(default)]
    pub lyapunov: bool,
    /// Non-synchronous points with an exponent above this are `chaotic`, the others
    /// `quasiperiodic` (units of 1/tau).
    #[serde(default = "default_chaos_threshold")]
    pub chaos_threshold: f64,
    /// End a point's transient early once its hits repeat (`crate::engine::settle`); off
    /// for plans written before it existed, so they resume as they began. Ignored with
    /// `lyapunov` ([`Numerics::settles`]).
    #[serde(default)]
    pub early_exit: bool,
}

/// Largest `--max-period` early exit works with: the GPU kernel packs the lag (16 bits), the
/// verified span (up to 3 x max-period, 15 bits) and a settled flag into one word
/// (`crate::engine::settle`).
pub const EARLY_EXIT_MAX_PERIOD: u32 = 8191;

/// Default `--chaos-threshold` (see `docs/lyapunov.md` for the measured distribution).
pub fn default_chaos_threshold() -> f64 {
    0.002
}

impl Default for Numerics {
    fn default() -> Self {
        Numerics {
            transient: 1000,
            record: 128,
            max_step: 0.02,
            tol: DEFAULT_TOL,
            max_period: 32,
            rtol: 1e-10,
            atol: 1e-12,
            lyapunov: false,
            chaos_threshold: default_chaos_threshold(),
            early_exit: true,
        }
    }
}

impl Numerics {
    /// Whether settled points end their transient early: `early_exit`, but never with
    /// `lyapunov`, whose tangent vector needs the whole transient to turn into the leading
    /// direction (measured: cutting it moved a P1 exponent by 5 %, `tests/lyapunov.rs`).
    pub fn settles(&self) -> bool {
        self.early_exit && !self.lyapunov
    }

    pub fn validate(&self) -> Result<(), PlanError> {
        let bad = |field, value: String, range| {
            Err(PlanError::Numerics {
                field,
                value,
                range,
            })
        };
        if self.record < 2 {
            return bad("--record", self.record.to_string(), ">= 2");
        }
        if self.max_period < 1 || self.max_period >= self.record {
            return bad(
                "--max-period",
                self.max_period.to_string(),
                "1 ..= record - 1 (a period p needs at least p + 1 hits)",
            );
        }
        if !(self.max_step > 0.0 && self.max_step <= 1.0) {
            return bad("--max-step", self.max_step.to_string(), "0 < max-step <= 1");
        }
        if !(self.tol > 0.0 && self.tol < 1.0) {
            return bad("--tol", self.tol.to_string(), "0 < tol < 1");
        }
        if !(self.rtol > 0.0 && self.rtol < 1.0) {
            return bad("--rtol", self.rtol.to_string(), "0 < rtol < 1");
        }
        if !(self.atol > 0.0 && self.atol < 1.0) {
            return bad("--atol", self.atol.to_string(), "0 < atol < 1");
        }
        if !(self.chaos_threshold.is_finite() && self.chaos_threshold >= 0.0) {
            let v = self.chaos_threshold.to_string();
            return bad("--chaos-threshold", v, "a finite number >= 0 (1/tau)");
        }
        if self.early_exit && self.max_period > EARLY_EXIT_MAX_PERIOD {
            return bad(
                "--max-period",
                self.max_period.to_string(),
                "1 ..= 8191 with early exit (pass --no-early-exit for longer periods)",
            );
        }
        if self.record > MAX_RECORD {
            return bad("--record", self.record.to_string(), "2 ..= 1048576");
        }
        let periods = self.transient as u64 + self.record as u64;
        if periods > MAX_PERIODS {
            let t = self.transient.to_string();
            return Err(Limit::error("--transient", t, "transient + record")
                .is(format!("{periods} periods"), MAX_PERIODS)
                .hint("lower --transient or --record"));
        }
        Ok(())
    }

    /// Check the steps per period at the smallest forcing frequency `omega_min`.
    pub fn check_steps(&self, omega_min: f64) -> Result<(), PlanError> {
        let n = (std::f64::consts::TAU / omega_min / self.max_step).ceil();
        if n > MAX_STEPS_PER_PERIOD as f64 {
            let what = "N, the steps per forcing period,";
            return Err(Limit::error("--max-step", self.max_step.to_string(), what)
                .is(format!("{n:.0} at omega {omega_min}"), MAX_STEPS_PER_PERIOD)
                .hint("raise --max-step or the smallest omega"));
        }
        Ok(())
    }
}

/// Everything needed to run a scan exactly again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// Fixed parameter values (an axis overrides its parameter).
    pub params: Params,
    /// Parameter axes (with the state axes, at most [`MAX_AXES`]); the first is the
    /// continuation axis.
    pub axes: Vec<Axis>,
    /// Initial-state axes (`xj0`): a grid of starts at every point.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub state_axes: Vec<Axis>,
    /// Initial state of every fresh point and of every chain's first point (the components
    /// that state axes and `--starts` do not set).
    pub initial: State<f64>,
    pub start: StartMode,
    /// `--starts N` Sobol starts per point.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub starts: Option<Starts>,
    /// A point list or sample instead of parameter axes: point `i` is its row `i`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub points: Option<PointSet>,
    pub numerics: Numerics,
}

impl Plan {
    /// A plan with the seed's parameters, default numerics and the given axes.
    pub fn new(axes: Vec<Axis>) -> Self {
        Plan {
            params: Params::SEED,
            axes,
            state_axes: Vec::new(),
            initial: DEFAULT_INITIAL,
            start: StartMode::Fresh,
            starts: None,
            points: None,
            numerics: Numerics::default(),
        }
    }

    /// Check everything a run depends on; the error names the field.
    pub fn validate(&self) -> Result<(), PlanError> {
        self.params.validate()?;
        if let Some(ps) = &self.points {
            self.validate_points(ps)?;
        } else if self.axes.is_empty() && self.state_axes.is_empty() {
            return Err(PlanError::AxisSyntax("(none given)".into()));
        }
        if self.start != StartMode::Fresh && self.axes.is_empty() {
            let first = self.state_axes.first().map_or("-", |a| a.name.as_str());
            return Err(PlanError::ContinuationAxis(first.into()));
        }
        if let Some(a) = self.axes.iter().find(|a| a.is_state()) {
            // State axes live in `state_axes`; here the name is not a parameter.
            return Err(PlanError::AxisName(a.name.clone()));
        }
        if self.axes.len() + self.state_axes.len() > MAX_AXES {
            return Err(PlanError::TooManyAxes(
                self.axes.len() + self.state_axes.len(),
            ));
        }
        for (i, a) in self.axes.iter().enumerate() {
            let idx = Params::index_of(&a.name)?;
            if self.axes[..i].iter().any(|b| b.name == a.name) {
                return Err(PlanError::DuplicateAxis(a.name.clone()));
            }
            if a.count == 0 {
                return Err(PlanError::AxisCount(a.name.clone()));
            }
            // Every validity constraint is an interval, so the extremes decide.
            let (lo, hi) = a.extent();
            for v in [lo, hi] {
                Params::check_value(PARAM_NAMES[idx], v).map_err(|source| {
                    PlanError::AxisParam {
                        name: a.name.clone(),
                        source,
                    }
                })?;
            }
        }
        starts::validate(&self.state_axes, self.starts.as_ref())?;
        let total: u128 =
            self.n_points() as u128 * self.n_starts() as u128 * self.directions() as u128;
        if total > MAX_POINTS as u128 {
            return Err(PlanError::TooLarge(total));
        }
        check_initial(&self.initial)?;
        self.numerics.validate()?;
        self.numerics.check_steps(self.omega_min())
    }

    /// A point list or sample goes with no parameter axes, fresh starts, and initial-state
    /// columns only without other starts.
    fn validate_points(&self, ps: &PointSet) -> Result<(), PlanError> {
        let field = if ps.file.is_some() {
            "--points"
        } else {
            "--sample"
        };
        if let Some(a) = self.axes.first() {
            return Err(PlanError::Points(format!(
                "{field} gives the points: --axis {a} cannot be added (initial-state axes can)"
            )));
        }
        if self.start != StartMode::Fresh {
            return Err(PlanError::Points(format!(
                "{field}: points are not a sweep, so --continuation does not apply"
            )));
        }
        if ps.has_states() && self.multi_start() {
            return Err(PlanError::Points(format!(
                "{field}: initial-state columns give each point its start; drop the state axes and --starts, or those columns"
            )));
        }
        ps.validate()
    }

    /// The smallest forcing frequency of the plan (an axis's ends, a point list's smallest,
    /// or the fixed value).
    pub fn omega_min(&self) -> f64 {
        if let Some(ps) = &self.points {
            if let Some(c) = ps.names.iter().position(|n| n == "omega") {
                return ps.rows.iter().map(|r| r[c]).fold(f64::INFINITY, f64::min);
            }
        }
        match self.axes.iter().find(|a| a.name == "omega") {
            Some(a) => a.extent().0,
            None => self.params.omega,
        }
    }

    /// Number of grid points (parameter points; 1 without parameter axes).
    pub fn n_points(&self) -> u64 {
        if let Some(ps) = &self.points {
            return ps.rows.len() as u64;
        }
        self.axes.iter().map(|a| a.count as u64).product()
    }

    /// `summary.csv` rows of tile `t`: its points times directions.
    pub fn tile_rows(&self, t: &Tile) -> u64 {
        t.n_runs() / self.n_starts()
    }

    /// Grid coordinates of a point (unused axes are 0).
    pub fn coords(&self, index: u64) -> [u32; MAX_AXES] {
        let mut c = [0u32; MAX_AXES];
        let mut rest = index;
        for (k, a) in self.axes.iter().enumerate() {
            c[k] = (rest % a.count as u64) as u32;
            rest /= a.count as u64;
        }
        c
    }

    /// The parameters of one point.
    pub fn point_params(&self, index: u64) -> Params {
        if let Some(ps) = &self.points {
            return ps.params(index, &self.params);
        }
        let c = self.coords(index);
        let mut p = self.params;
        for (k, a) in self.axes.iter().enumerate() {
            p.set(a.param_index(), a.value(c[k]));
        }
        p
    }

    /// Starts per point: the state grid's cells times `--starts` (1 without either).
    pub fn n_starts(&self) -> u64 {
        let grid: u64 = self.state_axes.iter().map(|a| a.count as u64).product();
        grid * self.starts.as_ref().map_or(1, |s| s.count as u64)
    }

    /// Does every point run from several starts (state axes or `--starts`)? Then the outputs
    /// group them into attractors.
    pub fn multi_start(&self) -> bool {
        !self.state_axes.is_empty() || self.starts.is_some()
    }

    /// Sweep directions: 2 for `--continuation both`, else 1.
    pub fn directions(&self) -> u32 {
        if self.start == StartMode::Both {
            2
        } else {
            1
        }
    }

    /// Points along the first axis (1 without axes).
    fn first_len(&self) -> u64 {
        self.axes.first().map_or(1, |a| a.count as u64)
    }

    /// Positions per chain: 1 when starting fresh, the first axis's count under continuation,
    /// twice that for `both`.
    pub fn chain_len(&self) -> u64 {
        match self.start {
            StartMode::Continuation => self.first_len(),
            StartMode::Both => 2 * self.first_len(),
            StartMode::Fresh => 1,
        }
    }

    /// Grid chains (chains of the first start): points when starting fresh.
    pub fn n_grid_chains(&self) -> u64 {
        match self.start {
            StartMode::Fresh => self.n_points(),
            _ => self.n_points() / self.first_len(),
        }
    }

    /// Number of chains: grid chains times starts.
    pub fn n_chains(&self) -> u64 {
        self.n_grid_chains() * self.n_starts()
    }

    /// Number of runs (points times starts times directions).
    pub fn n_runs(&self) -> u64 {
        self.n_chains() * self.chain_len()
    }

    /// Rows of `summary.csv`: points times directions.
    pub fn n_rows(&self) -> u64 {
        self.n_points() * self.directions() as u64
    }

    /// Chains (run index ranges integrated in order, state carried) within a range of runs
    /// that starts and ends on chain boundaries.
    pub fn chains(&self, runs: Range<u64>) -> impl Iterator<Item = Range<u64>> + '_ {
        let len = self.chain_len();
        assert!(
            runs.start.is_multiple_of(len)
                && (runs.end.is_multiple_of(len) || runs.end == self.n_runs()),
            "run range {runs:?} is not aligned to chains of {len}"
        );
        (runs.start / len..runs.end.div_ceil(len)).map(move |c| c * len..(c + 1) * len)
    }

    /// Run index of position `pos` along chain `chain`.
    pub fn run_of(&self, chain: u64, pos: u32) -> u64 {
        chain * self.chain_len() + pos as u64
    }

    /// The point, start and direction of run `run`.
    pub fn run_point(&self, run: u64) -> RunPoint {
        let len = self.chain_len();
        let (chain, pos) = (run / len, run % len);
        let s = self.n_starts();
        let (g, start) = (chain / s, (chain % s) as u32);
        let n0 = self.first_len();
        let backward = self.start == StartMode::Both && pos >= n0;
        let i0 = if backward { 2 * n0 - 1 - pos } else { pos };
        let point = match self.start {
            StartMode::Fresh => g,
            _ => g * n0 + i0,
        };
        RunPoint {
            point,
            start,
            backward,
        }
    }

    /// The parameters of run `run`.
    pub fn run_params(&self, run: u64) -> Params {
        self.point_params(self.run_point(run).point)
    }

    /// Start state `start` of a point: state grid cell `start % G`, Sobol sample
    /// `start / G`, the rest from `initial`.
    pub fn start_state(&self, start: u32) -> State<f64> {
        let mut s = self.initial;
        let mut rest = start as u64;
        for a in &self.state_axes {
            let i = (rest % a.count as u64) as u32;
            rest /= a.count as u64;
            let c = starts::state_axis_index(&a.name).expect("validated state axis");
            s[c] = a.value(i);
        }
        match &self.starts {
            Some(st) => st.state(&s, rest as u32),
            None => s,
        }
    }

    /// The state chain `chain` starts from (and restarts from after a divergence).
    pub fn chain_initial(&self, chain: u64) -> State<f64> {
        if let Some(ps) = self.points.as_ref().filter(|p| p.has_states()) {
            return ps.initial(chain, &self.initial); // one start a point: chain = point
        }
        if !self.multi_start() {
            return self.initial;
        }
        self.start_state((chain % self.n_starts()) as u32)
    }

    /// The tile covering whole chains `chains` (all positions).
    pub fn whole_chains(&self, chains: Range<u64>) -> Tile {
        Tile {
            chains,
            positions: 0..self.chain_len() as u32,
        }
    }

    /// A tile's runs, chain by chain, positions in order (the order engines return them).
    pub fn tile_runs<'a>(&'a self, t: &'a Tile) -> impl Iterator<Item = u64> + 'a {
        t.chains
            .clone()
            .flat_map(move |c| t.positions.clone().map(move |p| self.run_of(c, p)))
    }

    /// A tile's row groups: for each point (and direction) of the tile, the offsets of its
    /// starts' runs in [`Plan::tile_runs`] order. Tiles hold whole S-chain blocks.
    pub fn tile_groups(&self, t: &Tile) -> Vec<(RunPoint, Vec<usize>)> {
        let s = self.n_starts() as usize;
        let seg = (t.positions.end - t.positions.start) as usize;
        let n = (t.chains.end - t.chains.start) as usize;
        debug_assert!(
            n.is_multiple_of(s),
            "tile {t:?} is not aligned to {s} starts"
        );
        let mut out = Vec::with_capacity(n / s * seg);
        for b in 0..n / s {
            for k in 0..seg {
                let offsets: Vec<usize> = (0..s).map(|j| (b * s + j) * seg + k).collect();
                let first = self.run_of(
                    t.chains.start + (b * s) as u64,
                    t.positions.start + k as u32,
                );
                out.push((self.run_point(first), offsets));
            }
        }
        out
    }

    /// The parameters the plan varies: its parameter axes, or a point list's columns.
    pub fn varied_params(&self) -> Vec<String> {
        match &self.points {
            Some(ps) => ps
                .param_indices()
                .iter()
                .map(|&i| PARAM_NAMES[i].to_string())
                .collect(),
            None => self.axes.iter().map(|a| a.name.clone()).collect(),
        }
    }

    /// The parameter columns of `summary.csv`: `omega, mu, k` always, then any other axis
    /// parameters in [`PARAM_NAMES`] order.
    pub fn summary_params(&self) -> Vec<usize> {
        let mut cols = vec![0, 1, 2];
        let listed = self
            .points
            .as_ref()
            .map(|p| p.param_indices())
            .unwrap_or_default();
        for (i, n) in PARAM_NAMES.iter().enumerate().skip(3) {
            if self.axes.iter().any(|a| a.name == *n) || listed.contains(&i) {
                cols.push(i);
            }
        }
        cols
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_parse() {
        let a: Axis = "omega=0.05:5:200".parse().unwrap();
        assert_eq!(a, Axis::linear("omega", 0.05, 5.0, 200));
        assert_eq!(a.value(0), 0.05);
        assert_eq!(a.value(199), 5.0);
        assert!("omega=0:1".parse::<Axis>().is_err());
        assert!("omega0:1:3".parse::<Axis>().is_err());
        assert!(matches!(
            "omega=0:1:0".parse::<Axis>(),
            Err(PlanError::AxisCount(_))
        ));
        assert!(matches!(
            "bogus=0:1:3".parse::<Axis>(),
            Err(PlanError::AxisName(_))
        ));
        assert!(matches!(
            "k=a:1:3".parse::<Axis>(),
            Err(PlanError::AxisNumber { .. })
        ));
        let one: Axis = "k=2.5:9:1".parse().unwrap();
        assert_eq!(one.value(0), 2.5);
    }

    #[test]
    fn log_list_and_exact_axes() {
        // Values print as the decimals they are meant to be.
        let a: Axis = "mu=0:0.4:401".parse().unwrap();
        assert_eq!(a.value(60).to_string(), "0.06");
        let a: Axis = "k=0:5:501".parse().unwrap();
        let shown: Vec<String> = (0..501).map(|i| a.value(i).to_string()).collect();
        assert!(shown.iter().all(|v| v.len() <= 4), "{shown:?}");
        let a: Axis = "omega=0:1:4".parse().unwrap();
        // No short decimal: kept as computed.
        assert_eq!(a.value(1), 1.0 / 3.0);
        // Log: geometric, ends exact, round trip through Display.
        let l: Axis = "omega=0.1:10:5:log".parse().unwrap();
        let v: Vec<f64> = (0..5).map(|i| l.value(i)).collect();
        assert_eq!((v[0], v[2], v[4]), (0.1, 1.0, 10.0));
        for (i, x) in v.iter().enumerate() {
            let want = 10f64.powf(i as f64 / 2.0 - 1.0);
            assert!(
                (x - want).abs() <= 4.0 * f64::EPSILON * want,
                "{x} vs {want}"
            );
        }
        assert_eq!(l.to_string().parse::<Axis>().unwrap(), l);
        assert!(matches!(
            "omega=0:10:5:log".parse::<Axis>(),
            Err(PlanError::AxisLog(_))
        ));
        assert!(matches!(
            "omega=1:10:5:lin".parse::<Axis>(),
            Err(PlanError::AxisSyntax(_))
        ));
        // Lists: any order, extent over all values, round trip.
        let list: Axis = "k=2,0.5,4".parse().unwrap();
        assert_eq!(
            (list.count, list.value(1), list.extent()),
            (3, 0.5, (0.5, 4.0))
        );
        assert_eq!(list.to_string(), "k=2,0.5,4");
        assert_eq!(list.to_string().parse::<Axis>().unwrap(), list);
        assert_eq!(list.subsample(2).values, [2.0, 4.0]);
        assert!(matches!(
            "k=1,x".parse::<Axis>(),
            Err(PlanError::AxisNumber { .. })
        ));
        // A list value outside a parameter's range is caught like an end.
        let mut plan = Plan::new(vec!["omega=1,-2,3".parse().unwrap()]);
        assert!(matches!(plan.validate(), Err(PlanError::AxisParam { .. })));
        plan.axes = vec!["omega=1,2,3".parse().unwrap()];
        plan.validate().unwrap();
    }

    #[test]
    fn index_is_first_axis_fastest() {
        let plan = Plan::new(vec![
            "omega=1:2:3".parse().unwrap(),
            "k=0:1:2".parse().unwrap(),
        ]);
        assert_eq!(plan.n_points(), 6);
        assert_eq!(plan.coords(4)[..3], [1, 1, 0]);
        let p = plan.point_params(4);
        assert_eq!((p.omega, p.k), (1.5, 1.0));
        assert_eq!(p.mu, Params::SEED.mu);
    }

    #[test]
    fn chains_are_contiguous_first_axis_runs() {
        let mut plan = Plan::new(vec![
            "k=0:5:4".parse().unwrap(),
            "mu=0:0.4:3".parse().unwrap(),
        ]);
        assert_eq!(plan.chains(0..12).count(), 12);
        plan.start = StartMode::Continuation;
        let c: Vec<_> = plan.chains(0..12).collect();
        assert_eq!(c, vec![0..4, 4..8, 8..12]);
        assert_eq!(plan.chains(4..8).collect::<Vec<_>>(), vec![4..8]);
    }

    #[test]
    fn runs_map_to_points_starts_and_directions() {
        let mut plan = Plan::new(vec![
            "k=0:5:3".parse().unwrap(),
            "mu=0:0.4:2".parse().unwrap(),
        ]);
        plan.state_axes = vec!["xj0=-0.5:0.5:2".parse().unwrap()];
        plan.start = StartMode::Both;
        assert_eq!(
            (plan.n_starts(), plan.chain_len(), plan.n_chains()),
            (2, 6, 4)
        );
        assert_eq!((plan.n_runs(), plan.n_rows()), (24, 12));
        // Chain 3 = start 1 of grid chain 1 (mu = 0.4); position 4 = backward at k index 1.
        let rp = plan.run_point(plan.run_of(3, 4));
        assert_eq!((rp.point, rp.start, rp.backward), (4, 1, true));
        assert_eq!(plan.run_point(plan.run_of(3, 2)).point, 5);
        assert_eq!(plan.run_point(plan.run_of(3, 3)).point, 5);
        assert_eq!(plan.chain_initial(3)[2], 0.5);
        assert_eq!(plan.chain_initial(2)[2], -0.5);
        // A tile of one grid chain groups each point's two starts, forward then backward.
        let tile = plan.whole_chains(2..4);
        let groups = plan.tile_groups(&tile);
        assert_eq!(groups.len(), 6);
        assert_eq!(groups[0].1, vec![0, 6]);
        assert_eq!((groups[4].0.point, groups[4].0.backward), (4, true));
        plan.validate().unwrap();
        plan.state_axes = vec!["xj0=-1.5:0.5:2".parse().unwrap()];
        let e = plan.validate().unwrap_err().to_string();
        assert!(
            e.contains("--axis xj0") && e.contains("magnet poles"),
            "{e}"
        );
        plan.state_axes.clear();
        plan.axes = vec!["xj0=0:0.1:2".parse().unwrap()];
        assert!(matches!(plan.validate(), Err(PlanError::AxisName(_))));
    }

    #[test]
    fn validation_errors_name_the_field() {
        let mut plan = Plan::new(vec!["clearance=0.2:1.0:3".parse().unwrap()]);
        let e = plan.validate().unwrap_err().to_string();
        assert!(e.contains("clearance") && e.contains("< 1"), "{e}");
        plan.axes = vec!["omega=0:1:3".parse().unwrap()];
        assert!(plan
            .validate()
            .unwrap_err()
            .to_string()
            .contains("omega > 0"));
        plan.axes = PARAM_NAMES[..9]
            .iter()
            .map(|n| format!("{n}=1:2:2").parse().unwrap())
            .collect();
        assert_eq!(plan.validate(), Err(PlanError::TooManyAxes(9)));
        plan.axes = vec!["k=0:1:2".parse().unwrap(), "k=0:1:2".parse().unwrap()];
        assert!(matches!(plan.validate(), Err(PlanError::DuplicateAxis(_))));
        plan.axes = vec!["k=0:1:2000".parse().unwrap(); 1];
        plan.axes.push("mu=0:1:2000".parse().unwrap());
        plan.axes.push("omega=1:2:2000".parse().unwrap());
        assert!(matches!(plan.validate(), Err(PlanError::TooLarge(_))));
        plan.axes = vec!["k=0:1:2".parse().unwrap()];
        plan.numerics.max_period = plan.numerics.record;
        assert!(plan
            .validate()
            .unwrap_err()
            .to_string()
            .contains("--max-period"));
    }

    #[test]
    fn set_and_initial_parse() {
        assert_eq!(parse_set("mu=0.3").unwrap(), (1, 0.3));
        assert!(parse_set("p=1").unwrap_err().to_string().contains("p > 1"));
        assert!(parse_set("mu").is_err());
        assert!(parse_set("mu=x").is_err());
        assert_eq!(
            parse_initial("0,0,0.01,0,0,0,0,0").unwrap(),
            DEFAULT_INITIAL
        );
        assert!(parse_initial("0,0,0").is_err());
    }
}
