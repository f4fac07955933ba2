//! How each point is integrated and classified: transient, record, step, tolerance, largest
//! period, early exit, Lyapunov settings; checked against the plan's limits.

use serde::{Deserialize, Serialize};

use super::errors::{Limit, PlanError, MAX_PERIODS, MAX_RECORD, MAX_STEPS_PER_PERIOD};

/// The default `--tol`: 1e-4 of the air gap (max norm of the positions, see
/// [`crate::section::position_distance`]).
///
/// Why: an f32 RK4 orbit at the default step agrees with the f64 reference to ~1e-5 on
/// periodic attractors (see `tests/gpu/main.rs` and the `validate` command), so 1e-4 leaves a
/// factor of 10 for rounding; and the default transient of 1000 periods decays far below it
/// at periodic points away from bifurcations, while chaotic and quasi-periodic orbits spread
/// over 1e-2 and more. Near a period-doubling point the splitting of the orbit is below any
/// tolerance, so the boundary moves by a small amount that shrinks with `tol`.
pub const DEFAULT_TOL: f64 = 1e-4;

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
    /// Also compute each periodic run's Floquet multipliers (`crate::floquet`): the
    /// eigenvalues of its p-period map's monodromy, from its last section hit.
    #[serde(default)]
    pub floquet: bool,
    /// With `floquet`: bisections of each located bifurcation by extra runs (0: none).
    #[serde(default)]
    pub refine: u32,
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

/// Most `--refine` bisections: 2^-30 of a grid step is below what a period class resolves.
pub const MAX_REFINE: u32 = 30;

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
            floquet: false,
            refine: 0,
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
        if self.refine > MAX_REFINE {
            let v = self.refine.to_string();
            return bad("--refine", v, "0 ..= 30 bisections (2^-30 of a grid step)");
        }
        if self.refine > 0 && !self.floquet {
            let v = self.refine.to_string();
            return bad(
                "--refine",
                v,
                "0 unless --floquet is given (it bisects what --floquet finds)",
            );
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
