//! Period classification of a point's recorded Poincaré section hits (MODEL.md, "Poincare
//! section and period").
//!
//! A point is period-p when `max_i |X_{i+p} - X_i| <= tol` over the recorded hits, for the
//! smallest such `p <= max_period`, where `|X - Y|` is [`position_distance`] (the max norm
//! of the positions, in units of the air gap). No such `p`: non-synchronous. A point that
//! diverged, or whose hits are not finite, is diverged whatever its hits say. The default
//! `tol` and why: [`crate::plan::DEFAULT_TOL`].
//!
//! Every engine's hits go through this one function, so engines differ only in their hits.
//! Also here: the refined class of `--lyapunov` scans and the class counts of a scan.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::engine::PointRun;
use crate::model::{is_diverged, State};
use crate::plan::{Numerics, Plan};
use crate::section::position_distance;

/// A point's response class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Class {
    /// Period-p: hits repeat every `p` forcing periods (p = 1 is synchronous).
    Periodic(u32),
    /// No period up to `max_period`: quasi-periodic or chaotic.
    NonSync,
    /// The journal reached a magnet pole or the state stopped being finite.
    Diverged,
}

impl Class {
    /// The `period` column of `summary.csv`: p, 0 for non-synchronous, -1 for diverged.
    pub fn code(self) -> i32 {
        match self {
            Class::Periodic(p) => p as i32,
            Class::NonSync => 0,
            Class::Diverged => -1,
        }
    }

    /// Inverse of [`Class::code`].
    pub fn from_code(code: i32) -> Class {
        match code {
            c if c > 0 => Class::Periodic(c as u32),
            0 => Class::NonSync,
            _ => Class::Diverged,
        }
    }

    /// The class as outputs name it: `P2`, `non-synchronous`, `diverged`.
    pub fn label(self) -> String {
        match self {
            Class::Periodic(p) => format!("P{p}"),
            Class::NonSync => "non-synchronous".into(),
            Class::Diverged => "diverged".into(),
        }
    }

    /// The `status` column of `summary.csv`.
    pub fn status(self) -> &'static str {
        match self {
            Class::Periodic(_) => "periodic",
            Class::NonSync => "nonsync",
            Class::Diverged => "diverged",
        }
    }
}

/// Classify recorded hits. `diverged` is the engine's own verdict (it stops a point at the
/// first diverged step, so `hits` may then be short).
pub fn classify(hits: &[State<f64>], diverged: bool, tol: f64, max_period: u32) -> Class {
    if diverged || hits.iter().any(is_diverged) {
        return Class::Diverged;
    }
    let n = hits.len();
    for p in 1..=(max_period as usize).min(n.saturating_sub(1)) {
        let repeats = (0..n - p).all(|i| position_distance(&hits[i + p], &hits[i]) <= tol);
        if repeats {
            return Class::Periodic(p as u32);
        }
    }
    Class::NonSync
}

/// Classify an engine's run with the plan's numerics.
pub fn run_class(run: &PointRun, n: &Numerics) -> Class {
    classify(&run.hits, run.diverged_at.is_some(), n.tol, n.max_period)
}

/// The refined class of `summary.csv`'s `class` column: `periodic`, `quasiperiodic`
/// (non-synchronous, exponent at most `threshold`), `chaotic` (above it), `diverged`.
pub fn refined_class(class: Class, lyapunov: Option<f64>, threshold: f64) -> &'static str {
    match (class, lyapunov) {
        (Class::Periodic(_), _) => "periodic",
        (Class::Diverged, _) => "diverged",
        (Class::NonSync, Some(l)) if l > threshold => "chaotic",
        (Class::NonSync, Some(_)) => "quasiperiodic",
        (Class::NonSync, None) => "nonsync",
    }
}

/// Counts of points per class, keyed for display in a stable order.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ClassCounts {
    /// period -> count, for periodic points.
    pub periodic: BTreeMap<u32, u64>,
    pub nonsync: u64,
    pub diverged: u64,
    /// With `--lyapunov`: the non-synchronous points whose exponent is above the chaos
    /// threshold (the rest are quasi-periodic).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chaotic: Option<u64>,
}

impl ClassCounts {
    pub fn add(&mut self, c: Class) {
        match c {
            Class::Periodic(p) => *self.periodic.entry(p).or_default() += 1,
            Class::NonSync => self.nonsync += 1,
            Class::Diverged => self.diverged += 1,
        }
    }

    /// Add `c`, with its exponent where the counts split the non-synchronous points
    /// (`chaotic` is `Some`).
    pub fn add_refined(&mut self, c: Class, lyapunov: Option<f64>, threshold: f64) {
        self.add(c);
        if let Some(n) = &mut self.chaotic {
            *n += (refined_class(c, lyapunov, threshold) == "chaotic") as u64;
        }
    }

    /// Add another set of counts to these.
    pub fn merge(&mut self, other: &ClassCounts) {
        for (p, n) in &other.periodic {
            *self.periodic.entry(*p).or_default() += n;
        }
        self.nonsync += other.nonsync;
        self.diverged += other.diverged;
        self.chaotic = match (self.chaotic, other.chaotic) {
            (None, None) => None,
            (a, b) => Some(a.unwrap_or(0) + b.unwrap_or(0)),
        };
    }

    pub fn total(&self) -> u64 {
        self.periodic.values().sum::<u64>() + self.nonsync + self.diverged
    }
}

impl std::fmt::Display for Class {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.label())
    }
}

impl std::fmt::Display for ClassCounts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut parts: Vec<String> = self
            .periodic
            .iter()
            .map(|(p, n)| format!("P{p}: {n}"))
            .collect();
        parts.push(match self.chaotic {
            None => format!("non-synchronous: {}", self.nonsync),
            Some(c) => format!(
                "non-synchronous: {} (chaotic: {c}, quasi-periodic: {})",
                self.nonsync,
                self.nonsync.saturating_sub(c)
            ),
        });
        parts.push(format!("diverged: {}", self.diverged));
        write!(f, "{}", parts.join(", "))
    }
}

/// A window of the first axis where the forward and backward sweeps of `--continuation
/// both` end on different classes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Window {
    /// First-axis values of the window's first and last point.
    pub from: f64,
    pub to: f64,
    /// Points in the window.
    pub points: u64,
    /// The other axes' values of its chain (`mu=0.2`), empty for a 1-axis sweep.
    pub at: String,
    /// The classes each direction ends on in the window (period codes, distinct, in axis
    /// order).
    pub forward: Vec<i32>,
    pub backward: Vec<i32>,
}

impl Window {
    /// Hysteresis needs the two directions apart over at least two neighbouring points; a
    /// single point is more often one direction still converging at a slow bifurcation
    /// (K 1.11, 1.81 and 3.55 of the seed's sweep: the multiplier near the circle).
    pub fn is_slow_convergence(&self) -> bool {
        self.points < 2
    }

    /// `P1` or `P2/P4`: a direction's classes in the window.
    pub fn classes(codes: &[i32]) -> String {
        let labels: Vec<String> = codes.iter().map(|&c| Class::from_code(c).label()).collect();
        labels.join("/")
    }
}

/// The windows of a both-way scan where the directions disagree, chain by chain along the
/// first axis, from its rows `(point, period code)` (a point's forward row, then its
/// backward one, as `summary.csv` holds them).
pub fn hysteresis_windows(plan: &Plan, rows: &[(u64, i32)]) -> Vec<Window> {
    let axis = &plan.axes[0];
    let n0 = axis.count as usize;
    let mut out: Vec<Window> = Vec::new();
    let add = |v: &mut Vec<i32>, c: i32| {
        if !v.contains(&c) {
            v.push(c);
        }
    };
    for (p, pair) in rows.chunks(2).enumerate() {
        let i0 = (p % n0) as u32;
        if pair[0].1 == pair[1].1 {
            continue;
        }
        let at = plan.axes[1..]
            .iter()
            .zip(&plan.coords(p as u64)[1..])
            .map(|(a, &c)| format!("{}={}", a.name, a.value(c)))
            .collect::<Vec<_>>()
            .join(" ");
        let x = axis.value(i0);
        match out.last_mut() {
            Some(w)
                if w.at == at
                    && i0 > 0
                    && pair_differs(rows, p - 1)
                    && w.to == axis.value(i0 - 1) =>
            {
                w.to = x;
                w.points += 1;
                add(&mut w.forward, pair[0].1);
                add(&mut w.backward, pair[1].1);
            }
            _ => out.push(Window {
                from: x,
                to: x,
                points: 1,
                at,
                forward: vec![pair[0].1],
                backward: vec![pair[1].1],
            }),
        }
    }
    out
}

fn pair_differs(rows: &[(u64, i32)], p: usize) -> bool {
    rows[2 * p].1 != rows[2 * p + 1].1
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sequence with exact period `p`: distinct, non-trivial values within each cycle,
    /// plus a small deterministic wobble below `tol`.
    fn periodic(p: usize, n: usize, wobble: f64) -> Vec<State<f64>> {
        (0..n)
            .map(|i| {
                let k = (i % p) as f64;
                let w = wobble * ((i as f64 * 1.7).sin());
                [
                    0.1 * (k + 1.0).sin() + w,
                    0.2 * (k * 0.37).cos(),
                    0.3 + 0.05 * k.powi(2).sin(),
                    -0.04 * k,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                ]
            })
            .collect()
    }

    #[test]
    fn finds_smallest_period() {
        for p in [1, 2, 3, 4, 8, 16] {
            let hits = periodic(p, 128, 1e-6);
            assert_eq!(
                classify(&hits, false, 1e-4, 32),
                Class::Periodic(p as u32),
                "p = {p}"
            );
        }
    }

    #[test]
    fn period_above_max_is_nonsync() {
        let hits = periodic(16, 128, 0.0);
        assert_eq!(classify(&hits, false, 1e-4, 8), Class::NonSync);
    }

    #[test]
    fn wobble_above_tol_breaks_period() {
        let hits = periodic(2, 128, 1e-3);
        assert_eq!(classify(&hits, false, 1e-4, 32), Class::NonSync);
    }

    #[test]
    fn quasi_periodic_and_chaotic_are_nonsync() {
        // Irrational rotation on a circle (quasi-periodic) and the logistic map at r = 4.
        let golden = (5f64.sqrt() - 1.0) / 2.0;
        let qp: Vec<State<f64>> = (0..128)
            .map(|i| {
                let th = std::f64::consts::TAU * golden * i as f64;
                [0.0, 0.0, 0.4 * th.cos(), 0.4 * th.sin(), 0.0, 0.0, 0.0, 0.0]
            })
            .collect();
        assert_eq!(classify(&qp, false, 1e-4, 32), Class::NonSync);
        let mut x = 0.3f64;
        let chaos: Vec<State<f64>> = (0..128)
            .map(|_| {
                x = 4.0 * x * (1.0 - x);
                [0.0, 0.0, x - 0.5, 0.0, 0.0, 0.0, 0.0, 0.0]
            })
            .collect();
        assert_eq!(classify(&chaos, false, 1e-4, 32), Class::NonSync);
    }

    #[test]
    fn diverged_and_nan() {
        let hits = periodic(1, 64, 0.0);
        assert_eq!(classify(&hits, true, 1e-4, 32), Class::Diverged);
        let mut h = hits.clone();
        h[10][2] = f64::NAN;
        assert_eq!(classify(&h, false, 1e-4, 32), Class::Diverged);
        let mut h = hits.clone();
        h[5][3] = 1.0;
        assert_eq!(classify(&h, false, 1e-4, 32), Class::Diverged);
        assert_eq!(classify(&[], true, 1e-4, 32), Class::Diverged);
    }

    #[test]
    fn codes_round_trip() {
        for c in [
            Class::Periodic(1),
            Class::Periodic(7),
            Class::NonSync,
            Class::Diverged,
        ] {
            assert_eq!(Class::from_code(c.code()), c);
        }
    }
}
