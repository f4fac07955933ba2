//! Engines: the things that turn a range of plan points into [`PointRun`]s.
//!
//! All engines implement [`Engine`] over the same [`Plan`] and hand back raw section hits;
//! classification ([`crate::classify`]) and output ([`crate::sink`]) are shared. Every CPU
//! path integrates a point through the one driver in [`run`]. A call covers whole continuation
//! chains (see [`Plan::chains`]); under continuation each chain's points run in order, each
//! starting from the previous point's final state, or from the plan's initial state when the
//! previous point diverged (a diverged state cannot be continued).
//!
//! - [`cpu::CpuEngine`]: fixed-step RK4 on all cores (rayon over pools of equal-N points, each
//!   run as a SIMD lane queue), in f64 (`cpu`) or in f32 (`cpu-f32`, the
//!   operation-for-operation twin of the GPU shader).
//! - [`rk45::Rk45Engine`]: adaptive Dormand–Prince in f64, the accuracy reference.
//! - [`gpu::GpuEngine`]: RK4 in a WGSL compute shader (f32), on persistent lanes over a work
//!   queue of chains, a lane carrying its chain's state from position to position
//!   (`--lyapunov` too, the lane stepping its tangent vector along).
//!
//! Every engine ends a point's transient early once its hits repeat ([`settle`]).

use std::ops::Range;

use serde::Serialize;

use crate::model::{Params, State};
use crate::plan::{Plan, Tile};

pub mod cpu;
pub mod gpu;
pub mod kind;
pub mod lanes;
pub mod metrics;
pub mod rk45;
pub mod run;
pub mod settle;
pub mod simd;

pub use run::{PointRun, Stop};

/// How much slower a `--lyapunov` (tangent) run is than a plain one: about 1.5x on the GPU,
/// 10x on the CPU, where the tangent path is scalar f64 (measured, docs/performance.md).
pub fn rate_factor_lyapunov(gpu: bool) -> f64 {
    if gpu {
        1.5
    } else {
        10.0
    }
}

/// What ran a scan, for `scan.json` and the human summary.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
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

/// What an engine hands back for a tile: one run per point.
pub type Runs = anyhow::Result<Vec<PointRun>>;

/// What the dispatches of a run issued, for `rotorsweep bench --json`: how full the lanes
/// were and how much was read back.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct DispatchStats {
    pub dispatches: u64,
    /// Lane-step slots issued: lanes x steps of every dispatch (a lane past its period end
    /// idles through the rest of its slots).
    pub lane_slots: u64,
    /// Sum over dispatches of their lanes (mean lanes in flight = this / dispatches).
    pub lanes: u64,
    pub readback_bytes: u64,
    /// Rounds in which a lane found one of the GPU queue's lists full (and paused until the
    /// next round).
    pub full_rounds: u64,
}

/// A periodic run's monodromy to compute (`--floquet`): the derivative of the `periods`-period
/// map at the section state `start`, at `params`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonodromyJob {
    pub params: Params,
    pub start: State<f64>,
    pub periods: u32,
}

/// A monodromy: `m[i][j]` = d s_i / d s0_j over the periods.
pub type Monodromy = [[f64; crate::model::DIM]; crate::model::DIM];

/// A scan engine.
pub trait Engine {
    fn info(&self) -> EngineInfo;

    /// How many chains (points, when starting fresh) one tile should hold to keep the engine
    /// busy while bounding memory.
    fn preferred_lanes(&self) -> u64;

    /// Lane-steps per second this engine reaches on a large scan (plain RK4; the tangent
    /// runs of `--lyapunov` cost more, see [`rate_factor_lyapunov`]): what tiles are sized
    /// by. Measured on the faster of this project's machines (`results/bench/runs/2026-12-13T0540Z-xeon-2c/report.md`
    /// and `T0649Z.md`), rounded down; the current one runs 2-5x slower
    /// (`results/bench/LATEST.md`), so its tiles take longer than the target, and the stop
    /// check inside a tile (every engine but the scalar ones) keeps Ctrl-C within seconds.
    fn rate_hint(&self) -> f64;

    /// Check `stop` between units of work and give up a tile with [`run::Stopped`] once it
    /// is set. Engines that do not (the scalar ones) stop at tile boundaries.
    fn set_stop(&mut self, _stop: Stop) {}

    /// What the last run's dispatches issued (GPU engine only).
    fn dispatch_stats(&self) -> Option<DispatchStats> {
        None
    }

    /// Integrate a tile. `starts` holds, per chain, the state its first position starts from
    /// (see [`run::next_start`]). Returns one run per run index in [`Plan::tile_runs`] order.
    fn run_tile(&mut self, plan: &Plan, tile: &Tile, starts: &[State<f64>]) -> Runs;

    /// Fresh tiles `run_tiles` should get at once ([`Engine::run_tiles`]) for tiles of
    /// `tile_runs` runs: 1 where overlapping gains nothing.
    fn tiles_in_flight(&self, _tile_runs: u64) -> usize {
        1
    }

    /// Integrate consecutive tiles whose chains all start fresh (`starts` independent of the
    /// other tiles' runs), handing each tile's runs to `done`, in tile order, as soon as the
    /// tile is complete; an error (a stop) loses only the tiles not handed over yet. One at
    /// a time by default; the GPU engine runs them as one queue, so that the lanes a tile's
    /// longest points would leave idle take the next tile's points (`docs/performance.md`,
    /// "Tiles that overlap").
    /// The monodromies of `jobs` (steps of at most `max_step`) on this engine's device, each
    /// `None` where its periods diverge; `None` in all where the engine leaves them to the
    /// host's f64 twin (`floquet::monodromy`), as the CPU engines do.
    fn monodromies(
        &mut self,
        _max_step: f64,
        _jobs: &[MonodromyJob],
    ) -> anyhow::Result<Option<Vec<Option<Monodromy>>>> {
        Ok(None)
    }

    fn run_tiles(
        &mut self,
        plan: &Plan,
        tiles: &[(Tile, Vec<State<f64>>)],
        done: &mut dyn FnMut(usize, Vec<PointRun>) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        for (i, (tile, starts)) in tiles.iter().enumerate() {
            let runs = self.run_tile(plan, tile, starts)?;
            done(i, runs)?;
        }
        Ok(())
    }

    /// Integrate whole chains covering the chain-aligned run range `runs`, each from its
    /// initial state; runs in index order.
    fn run(&mut self, plan: &Plan, runs: Range<u64>) -> Runs {
        let len = plan.chain_len();
        let tile = plan.whole_chains(runs.start / len..runs.end.div_ceil(len));
        let starts: Vec<State<f64>> = tile.chains.clone().map(|c| plan.chain_initial(c)).collect();
        self.run_tile(plan, &tile, &starts)
    }
}

/// A scalar engine: it says how one point runs, and [`Engine`] follows: each chain one point
/// after another ([`run::run_chain_with`]), chains in parallel on rayon's threads.
pub trait PointEngine: Sync {
    /// The engine's name (`cpu-scalar`, `rk45`); its arithmetic is f64.
    const NAME: &'static str;
    /// Chains per thread in a tile.
    const CHAINS_PER_THREAD: u64;
    /// Lane-steps per second per thread (see [`Engine::rate_hint`]).
    const RATE_PER_THREAD: f64;
    /// Integrate one point from `start`, giving it up between periods once a stop is
    /// requested ([`run::Stoppable`]).
    fn point(&self, plan: &Plan, params: &Params, start: State<f64>) -> PointRun;
    /// The engine's stop request.
    fn stop(&mut self) -> &mut Stop;
}

impl<E: PointEngine> Engine for E {
    fn info(&self) -> EngineInfo {
        EngineInfo::cpu(E::NAME, "f64")
    }
    fn rate_hint(&self) -> f64 {
        rayon::current_num_threads() as f64 * E::RATE_PER_THREAD
    }
    fn preferred_lanes(&self) -> u64 {
        rayon::current_num_threads() as u64 * E::CHAINS_PER_THREAD
    }
    fn set_stop(&mut self, stop: Stop) {
        *PointEngine::stop(self) = stop;
    }
    fn run_tile(&mut self, plan: &Plan, tile: &Tile, starts: &[State<f64>]) -> Runs {
        let stop = PointEngine::stop(self).clone();
        let this = &*self;
        let runs = run::par_chains(tile, starts, |c, positions, start| {
            run::run_chain_with(plan, c, positions, start, |p, s| {
                let run = this.point(plan, p, s);
                stop.count(1);
                run
            })
        });
        PointEngine::stop(self).check()?;
        Ok(runs)
    }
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
