//! Engines: the things that turn a range of plan points into [`PointRun`]s.
//!
//! All engines implement [`Engine`] over the same [`Plan`] and hand back raw section hits;
//! classification and output are shared ([`crate::scan`]). A call covers whole continuation
//! chains (see [`Plan::chains`]); under continuation each chain's points run in order, each
//! starting from the previous point's final state, or from the plan's initial state when the
//! previous point diverged (a diverged state cannot be continued).
//!
//! - [`cpu::CpuEngine`]: fixed-step RK4 on all cores (rayon over chains), in f64 (`cpu`) or
//!   in f32 (`cpu-f32`, the operation-for-operation twin of the GPU shader).
//! - [`rk45::Rk45Engine`]: adaptive Dormand–Prince in f64, the accuracy reference.
//! - [`gpu::GpuEngine`]: lockstep RK4 in a WGSL compute shader (f32).

use std::ops::Range;

use serde::Serialize;

use crate::model::State;
use crate::plan::{Plan, StartMode, Tile};
use crate::section::PointRun;

pub mod cpu;
pub mod gpu;
pub mod rk45;
pub mod simd;

/// What ran a scan, for `scan.json` and the human summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EngineInfo {
    /// `cpu`, `cpu-f32`, `rk45` or `gpu`.
    pub name: String,
    /// `f64` or `f32`.
    pub precision: String,
    /// The wgpu adapter (name, backend, type), for the GPU engine.
    pub adapter: Option<String>,
    /// Worker threads, for the CPU engines.
    pub threads: Option<usize>,
}

/// A scan engine.
pub trait Engine {
    fn info(&self) -> EngineInfo;

    /// How many chains (points, when starting fresh) one tile should hold to keep the engine
    /// busy while bounding memory.
    fn preferred_lanes(&self) -> u64;

    /// Integrate a tile. `starts` holds, per chain, the state its first position starts from
    /// (see [`next_start`]). Returns one run per point in [`Plan::tile_points`] order.
    fn run_tile(
        &mut self,
        plan: &Plan,
        tile: &Tile,
        starts: &[State<f64>],
    ) -> anyhow::Result<Vec<PointRun>>;

    /// Integrate whole chains covering the chain-aligned point range `points`, from the
    /// plan's initial state; runs in point order.
    fn run(&mut self, plan: &Plan, points: Range<u64>) -> anyhow::Result<Vec<PointRun>> {
        let len = plan.chain_len();
        let tile = plan.whole_chains(points.start / len..points.end.div_ceil(len));
        let starts = vec![plan.initial; (tile.chains.end - tile.chains.start) as usize];
        self.run_tile(plan, &tile, &starts)
    }
}

/// Where the point after `prev` along a chain starts: `prev`'s final state under
/// continuation, the plan's initial state when starting fresh or when `prev` diverged (a
/// diverged state cannot be continued).
pub fn next_start(plan: &Plan, prev: &PointRun) -> State<f64> {
    match plan.start {
        StartMode::Continuation if prev.diverged_at.is_none() => prev.final_state,
        _ => plan.initial,
    }
}

/// Engine choice on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EngineKind {
    /// The GPU when an adapter exists (hardware first, then software), else `cpu`.
    Auto,
    /// WGSL compute shader on a wgpu adapter (f32).
    Gpu,
    /// Fixed-step RK4 on all CPU cores, f64.
    Cpu,
    /// Fixed-step RK4 on all CPU cores, f32: the CPU twin of the shader.
    CpuF32,
    /// Fixed-step RK4, one scalar f64 point per thread: the benchmarks' baseline.
    CpuScalar,
    /// Adaptive Dormand–Prince 5(4), f64: the accuracy reference.
    Rk45,
}

impl EngineKind {
    /// The kind that runs the engine named `name` (as in [`EngineInfo::name`]).
    pub fn from_name(name: &str) -> Option<EngineKind> {
        Some(match name {
            "gpu" => EngineKind::Gpu,
            "cpu" => EngineKind::Cpu,
            "cpu-f32" => EngineKind::CpuF32,
            "cpu-scalar" => EngineKind::CpuScalar,
            "rk45" => EngineKind::Rk45,
            _ => return None,
        })
    }
}

/// Build the engine for a choice. `auto` prefers a GPU adapter and falls back to `cpu` with
/// a notice on stderr; `gpu` without an adapter is an input error (exit 2) that says how to
/// get one.
pub fn make_engine(kind: EngineKind, adapter: Option<&str>) -> anyhow::Result<Box<dyn Engine>> {
    Ok(match kind {
        EngineKind::Cpu => Box::new(cpu::CpuEngine::<f64>::new()),
        EngineKind::CpuF32 => Box::new(cpu::CpuEngine::<f32>::new()),
        EngineKind::CpuScalar => Box::new(cpu::ScalarEngine),
        EngineKind::Rk45 => Box::new(rk45::Rk45Engine),
        EngineKind::Gpu => Box::new(
            gpu::GpuEngine::open(adapter)
                .map_err(|e| crate::InputError::new(format!("--engine gpu: {e}")))?,
        ),
        EngineKind::Auto => match gpu::GpuEngine::open(adapter) {
            Ok(g) => Box::new(g),
            Err(e) => {
                eprintln!("rotorsweep: notice: no GPU engine ({e}); using the cpu engine");
                Box::new(cpu::CpuEngine::<f64>::new())
            }
        },
    })
}
