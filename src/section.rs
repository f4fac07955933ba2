//! The stroboscopic Poincaré section (MODEL.md: the state at `tau_n = n T`) and what an
//! engine hands back for each point.
//!
//! Engines integrate `transient` periods unrecorded, then record the state at the end of each
//! of `record` further periods. They return a [`PointRun`] per point; classification
//! ([`crate::classify`]) and every sink work from these, so all engines share them.

use crate::classify::{classify, Class};
use crate::model::State;
use crate::plan::Numerics;

/// The raw result of integrating one point.
#[derive(Debug, Clone, PartialEq)]
pub struct PointRun {
    /// Recorded section hits, in period order (fewer than `record` if the point diverged).
    /// Stored as f64 whatever the engine's precision; f32 engines' values convert exactly.
    pub hits: Vec<State<f64>>,
    /// Set when the point diverged; the period (counted from the start, 0-based) in which
    /// it happened.
    pub diverged_at: Option<u32>,
    /// State at the end of the integration (the last good state if diverged); what a
    /// continuation chain carries to its next point.
    pub final_state: State<f64>,
    /// Largest Lyapunov exponent (1/tau) over the recorded periods, when asked for.
    pub lyapunov: Option<f64>,
}

impl PointRun {
    /// Classify with the plan's numerics.
    pub fn classify(&self, n: &Numerics) -> Class {
        classify(&self.hits, self.diverged_at.is_some(), n.tol, n.max_period)
    }

    /// The last recorded section point, if any.
    pub fn last_hit(&self) -> Option<&State<f64>> {
        self.hits.last()
    }
}

/// Drive one point through transient and record phases with a per-period stepping
/// function `period(&mut state) -> bool` (false = diverged). Shared by the CPU engines.
pub fn run_point<T: Copy>(
    numerics: &Numerics,
    mut state: State<T>,
    to_f64: impl Fn(T) -> f64,
    mut period: impl FnMut(&mut State<T>) -> bool,
) -> PointRun {
    let mut hits = Vec::with_capacity(numerics.record as usize);
    let total = numerics.transient + numerics.record;
    let conv = |s: &State<T>| -> State<f64> { std::array::from_fn(|i| to_f64(s[i])) };
    for n in 0..total {
        let before = state;
        if !period(&mut state) {
            return PointRun {
                hits,
                diverged_at: Some(n),
                final_state: conv(&before),
                lyapunov: None,
            };
        }
        if n >= numerics.transient {
            hits.push(conv(&state));
        }
    }
    PointRun {
        hits,
        diverged_at: None,
        final_state: conv(&state),
        lyapunov: None,
    }
}

/// The refined class of `summary.csv`'s `class` column: `periodic`, `quasiperiodic`
/// (non-synchronous, exponent at most `threshold`), `chaotic` (above it), `diverged`.
pub fn refined_class(
    class: crate::classify::Class,
    lyapunov: Option<f64>,
    threshold: f64,
) -> &'static str {
    use crate::classify::Class;
    match (class, lyapunov) {
        (Class::Periodic(_), _) => "periodic",
        (Class::Diverged, _) => "diverged",
        (Class::NonSync, Some(l)) if l > threshold => "chaotic",
        (Class::NonSync, Some(_)) => "quasiperiodic",
        (Class::NonSync, None) => "nonsync",
    }
}
