//! Point lists and space-filling samples: plans whose points are rows, not a grid.
//!
//! - `--points FILE.csv`: one point per row; the header names parameters (`omega`, `k`, ...)
//!   and, optionally, initial-state columns (`xj0`, `vyj0`, ...).
//! - `--sample sobol:N | lhs:N | random:N` with `--range NAME=LO:HI[:log]` per varied
//!   parameter and `--seed S`: N points in the box. Sobol is Owen-scrambled (Burley's hash,
//!   the `sobol_burley` crate, as the multi-start boxes use); Latin hypercube is one point per
//!   stratum of every range, strata permuted and jittered by a ChaCha8 generator
//!   (`rand_chacha`, portable across platforms and versions) seeded from S and the range's
//!   index; random is uniform from the same generator.
//!
//! Either way the plan stores the rows themselves ([`PointSet::rows`]), so `scan.json` runs
//! again exactly, and a sample's rows are checked against its recipe when a plan is read
//! back. Point `i` is row `i`: tiles, checkpoints, resume, shards and merge are those of a
//! one-axis grid.

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use super::errors::PlanError;
use crate::model::state_axis_index;
use crate::model::{Params, State};

/// Most rows a point list or sample holds (its rows live in `scan.json`).
pub const MAX_LIST_POINTS: usize = 1 << 22;

/// How a sample fills its box.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SampleMethod {
    Sobol,
    Lhs,
    Random,
}

/// One varied parameter of a sample: `NAME=LO:HI[:log]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SampleRange {
    pub name: String,
    pub lo: f64,
    pub hi: f64,
    #[serde(default)]
    pub log: bool,
}

/// A sample's recipe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sample {
    pub method: SampleMethod,
    pub count: u32,
    pub ranges: Vec<SampleRange>,
    pub seed: u32,
}

/// The points of a list or sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointSet {
    /// The file the list was read from, or `None` for a sample.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// The sample's recipe, when it is one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sample: Option<Sample>,
    /// Column names: parameters and initial-state columns (`xj0`).
    pub names: Vec<String>,
    /// One row per point, in `names` order.
    pub rows: Vec<Vec<f64>>,
}

/// Most bytes of a `--points` file: 1 GiB, about 2^25 rows of 8 parameters, far above what
/// a scan runs in a night, far below what exhausts memory.
pub const POINTS_FILE_LIMIT: u64 = 1 << 30;

fn bad(field: &str, value: impl std::fmt::Display, allowed: &str) -> PlanError {
    PlanError::Points(format!("{field} = {value}: allowed {allowed}"))
}

impl std::str::FromStr for SampleRange {
    type Err = PlanError;
    fn from_str(text: &str) -> Result<Self, PlanError> {
        let syntax = || {
            bad(
                "--range",
                format!("'{text}'"),
                "NAME=LO:HI or NAME=LO:HI:log with LO < HI, e.g. omega=0.5:3",
            )
        };
        let (name, r) = text.split_once('=').ok_or_else(syntax)?;
        let parts: Vec<&str> = r.split(':').collect();
        let log = match parts.as_slice() {
            [_, _] => false,
            [_, _, "log"] => true,
            _ => return Err(syntax()),
        };
        let num = |s: &str| s.trim().parse::<f64>().ok().filter(|x| x.is_finite());
        let (Some(lo), Some(hi)) = (num(parts[0]), num(parts[1])) else {
            return Err(syntax());
        };
        if lo >= hi {
            return Err(syntax());
        }
        if log && lo <= 0.0 {
            return Err(bad("--range", format!("'{text}'"), "LO > 0 on a log range"));
        }
        let name = name.trim();
        Params::index_of(name).map_err(|_| {
            bad(
                "--range",
                format!("'{text}'"),
                &format!(
                    "a parameter name ({})",
                    crate::model::PARAM_NAMES.join(", ")
                ),
            )
        })?;
        Ok(SampleRange {
            name: name.into(),
            lo,
            hi,
            log,
        })
    }
}

/// Parse `--sample METHOD:N`.
pub fn parse_sample(text: &str) -> Result<(SampleMethod, u32), PlanError> {
    let allowed = "sobol:N, lhs:N or random:N with 1 <= N <= 4194304";
    let (m, n) = text
        .split_once(':')
        .ok_or_else(|| bad("--sample", format!("'{text}'"), allowed))?;
    let method = match m.trim() {
        "sobol" => SampleMethod::Sobol,
        "lhs" => SampleMethod::Lhs,
        "random" => SampleMethod::Random,
        _ => return Err(bad("--sample", format!("'{text}'"), allowed)),
    };
    let n: u32 = n
        .trim()
        .parse()
        .ok()
        .filter(|n| *n >= 1 && *n as usize <= MAX_LIST_POINTS)
        .ok_or_else(|| bad("--sample", format!("'{text}'"), allowed))?;
    Ok((method, n))
}

impl Sample {
    /// The sample's rows, in `ranges` order.
    pub fn rows(&self) -> Vec<Vec<f64>> {
        let n = self.count as usize;
        let dims = self.ranges.len();
        // Unit-cube coordinates u[i][d].
        let mut u = vec![vec![0.0; dims]; n];
        for d in 0..dims {
            let mut rng =
                rand_chacha::ChaCha8Rng::seed_from_u64(((self.seed as u64) << 32) | d as u64);
            match self.method {
                SampleMethod::Sobol => {
                    for (i, row) in u.iter_mut().enumerate() {
                        row[d] = sobol_burley::sample(i as u32, d as u32, self.seed) as f64;
                    }
                }
                SampleMethod::Lhs => {
                    let mut strata: Vec<usize> = (0..n).collect();
                    for i in (1..n).rev() {
                        strata.swap(i, rng.random_range(0..=i));
                    }
                    for (row, s) in u.iter_mut().zip(strata) {
                        row[d] = (s as f64 + rng.random::<f64>()) / n as f64;
                    }
                }
                SampleMethod::Random => {
                    for row in u.iter_mut() {
                        row[d] = rng.random::<f64>();
                    }
                }
            }
        }
        u.into_iter()
            .map(|row| {
                row.iter()
                    .zip(&self.ranges)
                    .map(|(&x, r)| match r.log {
                        true => (r.lo.ln() + x * (r.hi.ln() - r.lo.ln())).exp(),
                        false => r.lo + x * (r.hi - r.lo),
                    })
                    .collect()
            })
            .collect()
    }
}

impl PointSet {
    /// Whether column `name` was sampled on a log scale (`--range NAME=LO:HI:log`): its
    /// figures draw it on a log axis.
    pub fn is_log(&self, name: &str) -> bool {
        self.sample
            .as_ref()
            .and_then(|s| s.ranges.iter().find(|r| r.name == name))
            .is_some_and(|r| r.log)
    }

    /// A sample's point set.
    pub fn of_sample(sample: Sample) -> Self {
        PointSet {
            file: None,
            names: sample.ranges.iter().map(|r| r.name.clone()).collect(),
            rows: sample.rows(),
            sample: Some(sample),
        }
    }

    /// Read a point list: a CSV header of column names, one row of numbers per point; at
    /// most [`POINTS_FILE_LIMIT`] bytes, checked before it is read.
    pub fn read_csv(path: &std::path::Path) -> Result<Self, PlanError> {
        let field = format!("--points {}", path.display());
        let bytes = crate::outputs::read_bounded(path, POINTS_FILE_LIMIT, "--points")
            .map_err(|e| PlanError::Points(e.0))?;
        let mut r = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .comment(Some(b'#'))
            .from_reader(bytes.as_slice());
        let names: Vec<String> = r
            .headers()
            .map_err(|e| bad(&field, "the header", &format!("a CSV header ({e})")))?
            .iter()
            .map(str::to_string)
            .collect();
        let mut rows = Vec::new();
        for (i, rec) in r.records().enumerate() {
            let line = i + 2;
            let rec = rec.map_err(|e| {
                bad(
                    &field,
                    format!("line {line}"),
                    &format!("{} values, as the header names ({e})", names.len()),
                )
            })?;
            let row = rec
                .iter()
                .zip(&names)
                .map(|(v, name)| {
                    v.parse::<f64>()
                        .ok()
                        .filter(|x| x.is_finite())
                        .ok_or_else(|| {
                            bad(
                                &format!("{field}, line {line}, column {name}"),
                                format!("'{v}'"),
                                "a finite number",
                            )
                        })
                })
                .collect::<Result<Vec<f64>, _>>()?;
            rows.push(row);
        }
        Ok(PointSet {
            file: Some(path.display().to_string()),
            sample: None,
            names,
            rows,
        })
    }

    /// Check names, values and size; a sample's rows against its recipe.
    pub fn validate(&self) -> Result<(), PlanError> {
        let field = match &self.file {
            Some(f) => format!("--points {f}"),
            None => "--sample".to_string(),
        };
        if self.names.is_empty() {
            return Err(bad(&field, "no columns", "at least one parameter column"));
        }
        for (i, n) in self.names.iter().enumerate() {
            if Params::index_of(n).is_err() && state_axis_index(n).is_none() {
                return Err(bad(
                    &format!("{field}, column {}", i + 1),
                    format!("'{n}'"),
                    &format!(
                        "a parameter ({}) or an initial-state column ({})",
                        crate::model::PARAM_NAMES.join(", "),
                        crate::model::state_axis_names()
                    ),
                ));
            }
            if self.names[..i].contains(n) {
                return Err(bad(
                    &field,
                    format!("column '{n}' twice"),
                    "each column once",
                ));
            }
        }
        if self.rows.is_empty() || self.rows.len() > MAX_LIST_POINTS {
            return Err(bad(
                &field,
                format!("{} points", self.rows.len()),
                "1 ..= 4194304 points",
            ));
        }
        for (r, row) in self.rows.iter().enumerate() {
            if row.len() != self.names.len() {
                return Err(bad(
                    &format!("{field}, point {r}"),
                    format!("{} values", row.len()),
                    &format!("{} (one per column)", self.names.len()),
                ));
            }
            for (name, &v) in self.names.iter().zip(row) {
                let what = format!("{field}, point {r}, {name}");
                match Params::index_of(name) {
                    Ok(k) => Params::check_value(crate::model::PARAM_NAMES[k], v)
                        .map_err(|e| bad(&what, v, &e.to_string()))?,
                    Err(_) => {
                        let c = state_axis_index(name).expect("checked above");
                        if (c == 2 || c == 3) && v.abs() >= 1.0 {
                            return Err(bad(&what, v, "|value| < 1 (inside the magnet poles)"));
                        }
                    }
                }
            }
        }
        if let Some(s) = &self.sample {
            if s.rows() != self.rows {
                return Err(bad(
                    &field,
                    "rows that differ from the recipe",
                    "the rows the recipe gives (scan.json edited?)",
                ));
            }
        }
        Ok(())
    }

    /// Does the list give initial states?
    pub fn has_states(&self) -> bool {
        self.names.iter().any(|n| state_axis_index(n).is_some())
    }

    /// Point `i`'s parameters, over `base`.
    pub fn params(&self, i: u64, base: &Params) -> Params {
        let mut p = *base;
        for (name, &v) in self.names.iter().zip(&self.rows[i as usize]) {
            if let Ok(k) = Params::index_of(name) {
                p.set(k, v);
            }
        }
        p
    }

    /// Point `i`'s initial state, over `base`.
    pub fn initial(&self, i: u64, base: &State<f64>) -> State<f64> {
        let mut s = *base;
        for (name, &v) in self.names.iter().zip(&self.rows[i as usize]) {
            if let Some(c) = state_axis_index(name) {
                s[c] = v;
            }
        }
        s
    }

    /// The parameter columns, as indices into [`crate::model::PARAM_NAMES`].
    pub fn param_indices(&self) -> Vec<usize> {
        self.names
            .iter()
            .filter_map(|n| Params::index_of(n).ok())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(method: SampleMethod, count: u32, seed: u32) -> Sample {
        Sample {
            method,
            count,
            ranges: vec!["p=1.5:3".parse().unwrap(), "d=0.1:10:log".parse().unwrap()],
            seed,
        }
    }

    #[test]
    fn samples_fill_their_box_and_repeat() {
        for m in [SampleMethod::Sobol, SampleMethod::Lhs, SampleMethod::Random] {
            let rows = sample(m, 256, 7).rows();
            assert_eq!(rows, sample(m, 256, 7).rows(), "{m:?} repeats");
            assert_ne!(rows, sample(m, 256, 8).rows(), "{m:?} follows the seed");
            for r in &rows {
                assert!(
                    (1.5..3.0).contains(&r[0]) && (0.1..10.0).contains(&r[1]),
                    "{r:?}"
                );
            }
            // The log range: as many points below 1 as above (in distribution).
            let below = rows.iter().filter(|r| r[1] < 1.0).count();
            assert!((96..160).contains(&below), "{m:?}: {below} of 256 below 1");
        }
        // Latin hypercube: exactly one point per stratum of each range.
        let rows = sample(SampleMethod::Lhs, 64, 3).rows();
        let mut strata: Vec<usize> = rows
            .iter()
            .map(|r| ((r[0] - 1.5) / 1.5 * 64.0) as usize)
            .collect();
        strata.sort();
        assert_eq!(strata, (0..64).collect::<Vec<_>>());
    }

    #[test]
    fn bad_lists_and_samples_are_named() {
        assert!(parse_sample("halton:10")
            .unwrap_err()
            .to_string()
            .contains("--sample"));
        assert!(parse_sample("sobol:0").is_err());
        assert!("p=3:1"
            .parse::<SampleRange>()
            .unwrap_err()
            .to_string()
            .contains("--range"));
        assert!("d=0:1:log"
            .parse::<SampleRange>()
            .unwrap_err()
            .to_string()
            .contains("LO > 0"));
        assert!("bogus=0:1"
            .parse::<SampleRange>()
            .unwrap_err()
            .to_string()
            .contains("parameter name"));
        let mut ps = PointSet {
            file: Some("x.csv".into()),
            sample: None,
            names: vec!["omega".into(), "speed".into()],
            rows: vec![vec![1.0, 2.0]],
        };
        assert!(ps.validate().unwrap_err().to_string().contains("column 2"));
        ps.names = vec!["omega".into(), "xj0".into()];
        ps.rows = vec![vec![1.0, 1.5]];
        assert!(ps
            .validate()
            .unwrap_err()
            .to_string()
            .contains("magnet poles"));
        ps.rows = vec![vec![-1.0, 0.1]];
        assert!(ps.validate().unwrap_err().to_string().contains("omega"));
        ps.rows = vec![vec![1.0, 0.1]];
        ps.validate().unwrap();
        assert_eq!(ps.initial(0, &[0.0; 8])[2], 0.1);
        assert_eq!(ps.params(0, &Params::SEED).omega, 1.0);
        let mut s = PointSet::of_sample(sample(SampleMethod::Sobol, 8, 1));
        s.validate().unwrap();
        s.rows[3][0] = 2.0;
        assert!(s.validate().unwrap_err().to_string().contains("recipe"));
    }
}
