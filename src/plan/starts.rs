//! Many starts per parameter point: where each start's integration begins.
//!
//! A point's starts are the product of two sets, both deterministic functions of the plan:
//!
//! - **initial-state axes** (`--axis xj0=LO:HI:COUNT`, any of the 8 components named with a
//!   trailing `0`): a grid of start states, first state axis fastest. Two of them at a fixed
//!   parameter point are a basin map.
//! - **`--starts N`** with `--start-range NAME=LO:HI` boxes: the first N points of an
//!   Owen-scrambled Sobol sequence (Burley's hash-based scrambling, the `sobol_burley` crate,
//!   one Sobol dimension per named component in the order given, scrambled with `seed`),
//!   mapped to the box. Components not named keep their value from `--initial`.
//!
//! Start `s` of a point is grid cell `s % G` (G = the state grid's cells) combined with Sobol
//! sample `s / G`. Sobol samples are f32 in [0, 1) (the crate's precision), widened to f64,
//! so a start is reproducible bit for bit from `scan.json`.

use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::model::{state_index, State};

use super::axes::{parse_pair, Axis};
use super::errors::PlanError;

/// Most starts per point (`--starts` times the state grid's cells).
pub const MAX_STARTS: u64 = 1 << 20;

/// One `--start-range NAME=LO:HI`: the interval a component's starts are drawn from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartRange {
    pub name: String,
    pub lo: f64,
    pub hi: f64,
}

impl FromStr for StartRange {
    type Err = PlanError;
    fn from_str(text: &str) -> Result<Self, PlanError> {
        let bad = || PlanError::StartRange(text.into());
        let (name, range) = text.split_once('=').ok_or_else(bad)?;
        let name = name.trim();
        state_index(name).ok_or_else(|| PlanError::StartName(name.into()))?;
        let (lo, hi) = parse_pair::<f64>(range, ':').ok_or_else(bad)?;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(bad());
        }
        Ok(StartRange {
            name: name.into(),
            lo,
            hi,
        })
    }
}

/// `--starts N` and its boxes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Starts {
    /// Sobol samples per point.
    pub count: u32,
    /// The components drawn, each from its interval; the others keep `--initial`.
    pub ranges: Vec<StartRange>,
    /// Scrambling seed of the Sobol sequence.
    pub seed: u32,
}

impl Starts {
    /// Sobol sample `i` placed in the boxes over `base`.
    pub fn state(&self, base: &State<f64>, i: u32) -> State<f64> {
        let mut s = *base;
        for (d, r) in self.ranges.iter().enumerate() {
            let u = sobol_burley::sample(i, d as u32, self.seed) as f64;
            s[state_index(&r.name).expect("validated")] = r.lo + u * (r.hi - r.lo);
        }
        s
    }
}

/// Check a component's allowed values: the journal must start inside the magnet poles
/// (|xj|, |yj| < 1; a start outside the clearance is a physical drop and allowed).
fn check_component(field: &str, name: &str, lo: f64, hi: f64) -> Result<(), PlanError> {
    let idx = state_index(name).expect("validated name");
    let journal = idx == 2 || idx == 3;
    if journal && (lo.abs() >= 1.0 || hi.abs() >= 1.0) {
        return Err(PlanError::StartOutside {
            field: field.into(),
            value: format!("{lo}:{hi}"),
        });
    }
    Ok(())
}

/// Check the initial-state axes and `--starts`: names known and used once, journal starts
/// inside the poles, at most [`MAX_STARTS`] starts a point.
pub fn validate(state_axes: &[Axis], starts: Option<&Starts>) -> Result<(), PlanError> {
    let mut seen: Vec<&str> = Vec::new();
    for a in state_axes {
        let name = a.name.strip_suffix('0').unwrap_or(&a.name);
        state_index(name).ok_or_else(|| PlanError::StartName(a.name.clone()))?;
        if seen.contains(&name) {
            return Err(PlanError::DuplicateAxis(a.name.clone()));
        }
        seen.push(name);
        let (lo, hi) = a.extent();
        check_component(&format!("--axis {}", a.name), name, lo, hi)?;
    }
    let mut n: u64 = state_axes.iter().map(|a| a.count as u64).product();
    if let Some(s) = starts {
        if s.count == 0 {
            return Err(PlanError::Numerics {
                field: "--starts",
                value: "0".into(),
                range: "1 ..= 1048576",
            });
        }
        if s.ranges.is_empty() {
            return Err(PlanError::StartRangeMissing);
        }
        for r in &s.ranges {
            state_index(&r.name).ok_or_else(|| PlanError::StartName(r.name.clone()))?;
            if seen.contains(&r.name.as_str()) {
                return Err(PlanError::StartTwice(r.name.clone()));
            }
            seen.push(&r.name);
            if !(r.lo.is_finite() && r.hi.is_finite() && r.lo < r.hi) {
                return Err(PlanError::StartRange(format!(
                    "{}={}:{}",
                    r.name, r.lo, r.hi
                )));
            }
            check_component(&format!("--start-range {}", r.name), &r.name, r.lo, r.hi)?;
        }
        n = n.saturating_mul(s.count as u64);
    }
    if n > MAX_STARTS {
        return Err(PlanError::Numerics {
            field: "--starts",
            value: format!("{n} starts a point"),
            range: "at most 1048576 starts a point (--starts times the state axes' cells)",
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::state_axis_index;

    #[test]
    fn sobol_starts_fill_the_box_and_repeat() {
        let s = Starts {
            count: 64,
            ranges: vec!["xj=-0.4:0.4".parse().unwrap(), "vyj=-1:1".parse().unwrap()],
            seed: 7,
        };
        let base = crate::model::DEFAULT_INITIAL;
        let pts: Vec<State<f64>> = (0..64).map(|i| s.state(&base, i)).collect();
        assert_eq!(pts, (0..64).map(|i| s.state(&base, i)).collect::<Vec<_>>());
        // Stratified: each quarter of the xj interval holds 16 of 64 Sobol points.
        for q in 0..4 {
            let lo = -0.4 + 0.2 * q as f64;
            let n = pts.iter().filter(|p| p[2] >= lo && p[2] < lo + 0.2).count();
            assert_eq!(n, 16, "quarter {q}");
        }
        assert!(pts.iter().all(|p| p[0] == 0.0 && p[3] == 0.0));
        let other = Starts {
            seed: 8,
            ..s.clone()
        };
        assert_ne!(other.state(&base, 0), pts[0]);
    }

    #[test]
    fn bad_starts_are_named() {
        let e = "xj=-1.2:0.5".parse::<StartRange>().unwrap();
        let s = Starts {
            count: 4,
            ranges: vec![e],
            seed: 0,
        };
        let msg = validate(&[], Some(&s)).unwrap_err().to_string();
        assert!(
            msg.contains("--start-range xj") && msg.contains("< 1"),
            "{msg}"
        );
        assert!("q=0:1".parse::<StartRange>().is_err());
        assert!("xj=1:0".parse::<StartRange>().is_err());
        assert_eq!(state_axis_index("vyj0"), Some(7));
        assert_eq!(state_axis_index("xj"), None);
    }
}
