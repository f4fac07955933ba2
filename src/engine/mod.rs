//! Engines: the things that turn a range of plan points into [`PointRun`]s.
//!
//! All engines implement [`Engine`] over the same [`Plan`] and hand back raw section hits;
//! classification ([`crate::classify`]) and output ([`crate::sink`]) are shared. Every CPU
//! path integrates a point through the one driver in [`run`]. A call covers whole continuation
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

use crate::model::{Params, State};
use crate::plan::{Plan, StartMode, Tile};

pub mod cpu;
pub mod gpu;
pub mod rk45;
pub mod run;
pub mod simd;

pub use run::PointRun;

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

/// One point of a tile position: where its run goes (offset in [`Plan::tile_points`] order),
/// its parameters, steps per period and start state.
#[derive(Debug, Clone, Copy)]
pub struct PositionJob {
    pub slot: usize,
    pub params: crate::model::Params,
    pub n: u32,
    pub start: State<f64>,
}

/// Walk a tile position by position along its chains (one position when starting fresh). At
/// each, the jobs of all its chains, sorted by N, go to `run`, which returns one run per job
/// in the same order; a chain's next position starts from its previous run ([`next_start`]).
/// The lockstep engines (SIMD lanes, GPU) share this.
pub fn run_by_position(
    plan: &Plan,
    tile: &Tile,
    starts: &[State<f64>],
    mut run: impl FnMut(&[PositionJob]) -> anyhow::Result<Vec<PointRun>>,
) -> anyhow::Result<Vec<PointRun>> {
    let n_chains = (tile.chains.end - tile.chains.start) as usize;
    let len = (tile.positions.end - tile.positions.start) as usize;
    let mut results: Vec<Option<PointRun>> = (0..n_chains * len).map(|_| None).collect();
    for (k, pos) in tile.positions.clone().enumerate() {
        let mut jobs: Vec<PositionJob> = (0..n_chains)
            .map(|c| {
                let slot = c * len + k;
                let start = match k {
                    0 => starts[c],
                    _ => next_start(
                        plan,
                        results[slot - 1].as_ref().expect("previous position ran"),
                    ),
                };
                let params = plan.point_params(plan.point_of(tile.chains.start + c as u64, pos));
                let n = crate::integrate::rk4::steps_per_period(
                    params.period(),
                    plan.numerics.max_step,
                );
                PositionJob {
                    slot,
                    params,
                    n,
                    start,
                }
            })
            .collect();
        jobs.sort_by_key(|j| j.n);
        let runs = run(&jobs)?;
        anyhow::ensure!(
            runs.len() == jobs.len(),
            "engine returned {} runs for {} jobs",
            runs.len(),
            jobs.len()
        );
        for (j, r) in jobs.iter().zip(runs) {
            results[j.slot] = Some(r);
        }
    }
    Ok(results
        .into_iter()
        .map(|r| r.expect("every point ran"))
        .collect())
}

/// Cut N-sorted jobs into groups of at most `max` whose N `fits` the group's first.
pub fn group_by_n(
    jobs: &[PositionJob],
    max: usize,
    fits: impl Fn(u32, u32) -> bool,
) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < jobs.len() {
        let mut e = i + 1;
        while e < jobs.len() && e - i < max && fits(jobs[i].n, jobs[e].n) {
            e += 1;
        }
        out.push(i..e);
        i = e;
    }
    out
}

/// Run a tile chain by chain on rayon's threads: `chain(c, positions, start)` integrates one
/// chain's segment (the scalar engines).
pub fn par_chains(
    tile: &Tile,
    starts: &[State<f64>],
    chain: impl Fn(u64, std::ops::Range<u32>, State<f64>) -> Vec<PointRun> + Sync,
) -> Vec<PointRun> {
    use rayon::prelude::*;
    let chains: Vec<u64> = tile.chains.clone().collect();
    let runs: Vec<Vec<PointRun>> = chains
        .into_par_iter()
        .map(|c| {
            chain(
                c,
                tile.positions.clone(),
                starts[(c - tile.chains.start) as usize],
            )
        })
        .collect();
    runs.into_iter().flatten().collect()
}

/// Integrate positions `positions` of chain `chain` one point after another with
/// `point(params, start)`, the first from `start`, each next one from [`next_start`] of the
/// previous (the scalar engines' chain walk).
pub fn run_chain_with(
    plan: &Plan,
    chain: u64,
    positions: std::ops::Range<u32>,
    start: State<f64>,
    point: impl Fn(&Params, State<f64>) -> PointRun,
) -> Vec<PointRun> {
    let mut out: Vec<PointRun> = Vec::with_capacity((positions.end - positions.start) as usize);
    for pos in positions {
        let params = plan.point_params(plan.point_of(chain, pos));
        let start = match out.last() {
            Some(prev) => next_start(plan, prev),
            None => start,
        };
        out.push(point(&params, start));
    }
    out
}

impl EngineInfo {
    /// The info of a CPU engine on rayon's threads.
    pub fn cpu(name: &str, precision: &str) -> Self {
        EngineInfo {
            name: name.into(),
            precision: precision.into(),
            adapter: None,
            threads: Some(rayon::current_num_threads()),
        }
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

/// Engine choice (`--engine`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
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
    /// Every kind, in the order `--help` lists them.
    pub const ALL: [EngineKind; 6] = [
        EngineKind::Auto,
        EngineKind::Gpu,
        EngineKind::Cpu,
        EngineKind::CpuF32,
        EngineKind::CpuScalar,
        EngineKind::Rk45,
    ];

    /// The name `--engine` takes (and [`EngineInfo::name`] reports, except for `auto`).
    pub fn name(self) -> &'static str {
        match self {
            EngineKind::Auto => "auto",
            EngineKind::Gpu => "gpu",
            EngineKind::Cpu => "cpu",
            EngineKind::CpuF32 => "cpu-f32",
            EngineKind::CpuScalar => "cpu-scalar",
            EngineKind::Rk45 => "rk45",
        }
    }

    /// The kind that runs the engine named `name` (as in [`EngineInfo::name`]).
    pub fn from_name(name: &str) -> Option<EngineKind> {
        EngineKind::ALL
            .into_iter()
            .find(|k| *k != EngineKind::Auto && k.name() == name)
    }
}

impl std::fmt::Display for EngineKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for EngineKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        EngineKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = EngineKind::ALL.iter().map(|k| k.name()).collect();
                format!("'{s}': allowed {}", names.join(", "))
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
