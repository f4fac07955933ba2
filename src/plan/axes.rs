//! Grid axes (linear, log or listed values) and the parsers of the plan's texts: `--axis`,
//! `--set`, `--initial`.

use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::errors::PlanError;
use crate::model::{Params, State, PARAM_NAMES};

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
        crate::model::state_axis_index(&self.name).is_some()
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
        if Params::index_of(name).is_err() && crate::model::state_axis_index(name).is_none() {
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
