//! rotorsweep: parameter sweeps of a magnetically supported flexible rotor with an auxiliary
//! (catcher) bearing, on the GPU and the CPU.
//!
//! The pipeline, in the order data flows through it. Each stage owns the types it produces,
//! and a module imports only from stages above it in this list (`tests/layering.rs` checks
//! the `use crate::` lines against it):
//!
//! 1. Foundations: [`model`] (parameters, validity, the right-hand side of
//!    `shared/MODEL.md`: the one CPU copy of the physics), [`integrate`] (fixed-step RK4
//!    with an integer clock, Dormand–Prince 5(4), dual-number tangents), [`meta`] (version,
//!    git revision, time), [`outputs`] (the names of every file written), [`names`]
//!    (choices made by name) and [`lock`] (one owner per output directory).
//! 2. [`plan`]: what to run. Grids of up to 8 axes (linear, log or listed values), point
//!    lists and samples, many starts per point (initial-state axes, Sobol starts), fresh,
//!    continuation or both-way starts, numerics; validated before anything is created.
//! 3. [`engine`]: integrate. `cpu`/`cpu-f32` (SIMD), `cpu-scalar`, `rk45` and `gpu` behind
//!    one trait; every CPU path runs a point through the one driver [`engine::run`], which
//!    owns [`engine::PointRun`]. [`engine::gpu`] is the only module that touches wgpu.
//! 4. [`section`]: distances between Poincaré section hits and between cycles of them.
//! 5. [`classify`]: period classes, refined (Lyapunov) classes, class counts;
//!    [`attractor`]: a point's starts grouped into attractors with their basin fractions;
//!    [`floquet`]: a periodic run's Floquet multipliers (the monodromy of its p-period map);
//!    [`family`]: attractors grouped into families of images under the model's symmetries;
//!    [`outcome`]: all of that for one tile of runs;
//!    [`bifurcation`]: class and stability changes between neighbouring grid cells, typed
//!    from the multipliers and located.
//! 6. [`sink`]: `summary.csv`, `hits.mcap`, figures (PNG and SVG, [`sink::figure`]).
//! 7. [`jobs`]: the work of each command, in sub-stages (each uses only those before it and
//!    the stages above):
//! 8. [`jobs::checkpoint`] (tiles, shards, manifest), [`jobs::progress`] and [`jobs::hits`]
//!    (`hits.mcap` read back: every CRC checked, batches decoded, salvage);
//! 9. [`jobs::scandir`] (the one owner of a scan directory: prepares it, and verifies a
//!    finished one before anything reads it), [`jobs::plot`] (every figure a directory's
//!    files support), [`jobs::refine`] (`bifurcations.csv`, bisected by `--refine`),
//!    [`jobs::tracks`] (attractors followed along the first axis), [`jobs::branches`] (a
//!    both-way scan's directions on different cycles of one class, or on images) and
//!    [`jobs::census`] (a multi-start scan's attractors and families at a glance);
//! 10. [`jobs::scan`] (tiles through an engine into a directory, and `--resume`),
//!     [`jobs::validate`] (an engine against the reference) and [`jobs::bench`] (every engine
//!     timed);
//! 11. [`jobs::info`] (a hits file's report and salvage) and [`jobs::reclassify`];
//! 12. [`jobs::merge`] (shards into one directory), [`jobs::reduce`] (a statistic over some
//!     axes), [`jobs::export`] (a dataset), [`jobs::inspect`] (one point in detail) and
//!     [`jobs::view`] (one interactive HTML page).
//!
//! On top, in the `rotorsweep` binary and not in this library (which knows nothing of
//! clap): `src/cli/` (the clap types and the config file) and `src/commands/`, one file per
//! subcommand, each turning validated settings into calls of this library and printing its
//! report.

pub mod attractor;
pub mod bifurcation;
pub mod classify;
pub mod engine;
pub mod family;
pub mod floquet;
pub mod integrate;
pub mod jobs;
pub mod lock;
pub mod meta;
pub mod model;
pub mod names;
pub mod outcome;
pub mod outputs;
pub mod plan;
pub mod section;
pub mod sink;

/// Say something on stderr (`rotorsweep: ...`). A full or closed stderr is not a reason to
/// stop a scan, so a write error is ignored rather than a panic.
pub fn say(msg: impl std::fmt::Display) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "rotorsweep: {msg}");
}

/// `n` and its noun, plural unless `n` is 1: `1 point`, `256 runs`, `2 families`.
pub fn counted(n: u64, noun: &str) -> String {
    match (n, noun.strip_suffix('y')) {
        (1, _) => format!("1 {noun}"),
        (_, Some(stem)) if !stem.ends_with(['a', 'e', 'o', 'u']) => format!("{n} {stem}ies"),
        _ => format!("{n} {noun}s"),
    }
}

/// A notice on stderr (`rotorsweep: notice: ...`), as [`say`].
pub fn notice(msg: impl std::fmt::Display) {
    say(format_args!("notice: {msg}"));
}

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
