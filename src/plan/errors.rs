//! What a plan may not be: the limits every plan is held to and the errors naming the
//! field, its value and what is allowed.

use crate::model::{ParamError, PARAM_NAMES, STATE_NAMES};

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
    #[error("--set '{text}': {name} is also swept by --axis {axis}; a parameter is either an axis or fixed")]
    SetSwept {
        text: String,
        name: String,
        axis: String,
    },
    #[error(
        "--set '{text}': {name} is also given by {from}; a parameter is either varied or fixed"
    )]
    SetListed {
        text: String,
        name: String,
        from: &'static str,
    },
    #[error("--early-exit: not with --lyapunov (the tangent vector needs the whole transient to align with the leading direction)")]
    EarlyExitLyapunov,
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
        states = crate::model::state_axis_names()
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
    pub(super) fn error(field: &'static str, value: String, what: &'static str) -> Self {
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
    pub(super) fn is(mut self, amount: String, limit: u64) -> Self {
        (self.amount, self.limit) = (amount, limit.to_string());
        self
    }

    /// How to stay within it; the finished error.
    pub(super) fn hint(mut self, hint: &'static str) -> PlanError {
        self.hint = hint;
        PlanError::Limit(Box::new(self))
    }
}
