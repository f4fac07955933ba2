//! rotorsweep: parameter sweeps of a magnetically supported flexible rotor with an auxiliary
//! (catcher) bearing, on the GPU and the CPU.
//!
//! The pieces, in the order data flows through them:
//!
//! - [`model`]: the parameters, their validity and the right-hand side (`shared/MODEL.md`);
//!   the one CPU copy of the physics.
//! - [`integrate`]: fixed-step RK4 (integer clock) and Dormand–Prince 5(4) (reference).
//! - [`plan`]: grids of 1 to 3 axes, fresh or continuation starts, numerics.
//! - [`engine`]: CPU, reference and GPU engines behind one trait; [`engine::gpu`] is the only
//!   module that touches wgpu.
//! - [`section`] and [`classify`]: section hits per point and their period class.
//! - [`scan`]: tiles through an engine into `summary.csv`, `scan.json` and `hits.mcap`
//!   ([`sink`]).
//! - [`cli`]: command-line arguments to a validated plan.

pub mod bench;
pub mod checkpoint;
pub mod classify;
pub mod cli;
pub mod config;
pub mod engine;
pub mod hitfile;
pub mod inspect;
pub mod integrate;
pub mod merge;
pub mod model;
pub mod plan;
pub mod progress;
pub mod scan;
pub mod section;
pub mod sink;
pub mod validate;

/// Bad input from the user: printed as is and mapped to exit code 2.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct InputError(pub String);

impl InputError {
    pub fn new(msg: impl Into<String>) -> Self {
        InputError(msg.into())
    }
}

/// A scan stopped by SIGINT/SIGTERM at a tile boundary; its directory is resumable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "interrupted after {complete} of {tiles} tiles; resume with: rotorsweep scan --resume {dir}"
)]
pub struct Interrupted {
    pub complete: u32,
    pub tiles: u32,
    pub dir: String,
}

/// Exit code for an error: 2 for bad input (anything the user can fix by changing the
/// command), 130 for an interrupted scan, 1 otherwise.
pub fn exit_code(err: &anyhow::Error) -> i32 {
    if err.downcast_ref::<Interrupted>().is_some() {
        return 130;
    }
    if err.downcast_ref::<InputError>().is_some()
        || err.downcast_ref::<plan::PlanError>().is_some()
        || err.downcast_ref::<model::ParamError>().is_some()
    {
        2
    } else {
        1
    }
}
