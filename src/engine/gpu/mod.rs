//! The GPU engine: fixed-step RK4 in a WGSL compute shader, f32, on any wgpu adapter.
//!
//! This is the only module that imports wgpu. It is split in four:
//!
//! - [`device`]: finding adapters and opening a device ([`GpuContext`]), separate from the
//!   work so tests and benches can open one device and pass it in;
//! - [`queue`]: persistent lanes over a work queue (`shaders/queue.wgsl`), the engine of
//!   every run (`--lyapunov` too, with the tangent stepping): a fixed number of lanes in
//!   flight, sized from the adapter, each running a whole continuation chain (one point when
//!   starting fresh) and taking the next chain as soon as its own ends, hits drained through
//!   two lists appended to; its sizing, buffers and rounds in files of their own;
//! - [`monodromy`]: `--floquet`'s monodromies on the device (`shaders/monodromy.wgsl`, one
//!   lane per point and tangent direction over the point's p periods);
//! - [`kernel`]: what the kernel's host side needs that is not about the queue (shader
//!   sources, the WGSL structs' Rust twins, forcing tables, pipelines, buffers, reads, and
//!   what a dispatch holds);
//! - here: [`GpuEngine`], the device and the queue behind the [`Engine`] trait.
//!
//! The shader is `shaders/model.wgsl` (the twin of `src/model.rs`) followed by
//! `shaders/rk4.wgsl` (the twin of `src/integrate/rk4.rs`), a stepping file and
//! `shaders/queue.wgsl`; the CPU engine `cpu-f32` runs the same arithmetic in the same order.

use super::{Engine, EngineInfo, Monodromy, MonodromyJob, PointRun, Runs, Stop};
use crate::model::State;
use crate::plan::{Plan, Tile};

pub mod device;
pub mod kernel;
pub mod monodromy;
pub mod queue;

pub use crate::engine::DispatchStats;
pub use device::{find_adapter, list_adapters, AdapterSummary, GpuContext, GpuError};
pub use kernel::MAX_STEPS_PER_DISPATCH;
pub use kernel::{DispatchParams, Lane, FORCING_WIDTH, SHADER_SOURCE, TANGENT_SHADER_SOURCE};
pub use monodromy::MONODROMY_SHADER_SOURCE;
pub use queue::{Job, QUEUE_SHADER_SOURCE, QUEUE_TANGENT_SHADER_SOURCE};

/// The GPU engine: a device plus the compiled pipelines.
pub struct GpuEngine {
    ctx: GpuContext,
    queue: queue::Queue,
    /// Checked before every round: a set flag gives up the tile.
    stop: Stop,
    /// `--floquet`'s kernel, compiled on first use.
    monodromy: Option<monodromy::MonodromyKernel>,
}

impl GpuEngine {
    /// Build the pipeline on an open device, its loop in `shape`.
    pub fn new(ctx: GpuContext, shape: queue::LoopShape) -> Self {
        GpuEngine {
            queue: queue::Queue::new(&ctx, shape),
            ctx,
            stop: Stop::default(),
            monodromy: None,
        }
    }

    /// Open the best adapter (or the one matching `filter`) and build the engine, its loop
    /// in the adapter's shape ([`queue::LoopShape::for_adapter`]).
    pub fn open(filter: Option<&str>) -> Result<Self, GpuError> {
        let ctx = GpuContext::open(filter)?;
        let shape = queue::LoopShape::for_adapter(ctx.adapter.is_software())
            .map_err(|e| GpuError::Setting(e.0))?;
        let lanes = queue::lanes_from_env().map_err(|e| GpuError::Setting(e.0))?;
        let mut engine = Self::new(ctx, shape);
        engine.set_lanes_in_flight(lanes);
        Ok(engine)
    }

    /// The kernel's loop shape.
    pub fn shape(&self) -> queue::LoopShape {
        self.queue.shape
    }

    /// Rebuild the kernel in `shape` (tests and `bench` run both on one device).
    pub fn set_shape(&mut self, shape: queue::LoopShape) {
        if shape != self.queue.shape {
            let (lists, lanes) = (self.queue.list_per_lane, self.queue.lanes_wanted);
            self.queue = queue::Queue::new(&self.ctx, shape);
            (self.queue.list_per_lane, self.queue.lanes_wanted) = (lists, lanes);
        }
    }

    pub fn adapter(&self) -> &AdapterSummary {
        &self.ctx.adapter
    }

    /// The device the engine runs on (tests run probe kernels of their own on it).
    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// Entries of each list half per lane in flight for the queue's later tiles (`None`:
    /// [`queue::HITS_PER_LANE`] and [`queue::DONE_PER_LANE`]): a test's way to fill the
    /// lists so lanes pause and retry.
    pub fn set_list_per_lane(&mut self, entries: Option<u32>) {
        self.queue.list_per_lane = entries.map(|n| n.max(1));
    }

    /// Lanes in flight wanted (`None`: the adapter's, `queue::sizing::adapter_lanes`); the
    /// device's limits and the plan's chains still cap them.
    pub fn set_lanes_in_flight(&mut self, lanes: Option<u32>) {
        self.queue.lanes_wanted = lanes;
    }

    /// Lane-steps the last [`Engine::run`] executed (for throughput figures).
    pub fn lane_steps(&self) -> u64 {
        self.queue.lane_steps
    }
}

impl Engine for GpuEngine {
    fn info(&self) -> EngineInfo {
        EngineInfo {
            name: "gpu".into(),
            precision: "f32".into(),
            adapter: Some(self.adapter().label()),
            threads: None,
        }
    }

    fn preferred_lanes(&self) -> u64 {
        // Points per tile, not lanes in flight: the queue balances lanes only with points
        // to spare, so a discrete GPU's tile holds up to four times its 2^18 lanes in flight
        // (`results/bench/gpu-schedule-*.md`), within the hits a tile may hold
        // (`jobs::scan::MAX_TILE_HIT_BYTES`: 2^20 points at the default 128 hits).
        if self.adapter().is_software() {
            1 << 16
        } else {
            1 << 20
        }
    }

    fn rate_hint(&self) -> f64 {
        if self.adapter().is_software() {
            // lavapipe on this project's 2-core machines: 9.27e7 measured on the AMD EPYC
            // since the forcing texture (`results/bench/runs/2026-12-17T1754Z-epyc-2c/report.md`; 3.35e7 before,
            // on the Xeon, `2026-12-17T0636Z.md`, where the CPU rates below come from).
            9.0e7
        } else {
            // Not measured here (no GPU lent): an estimate for a discrete GPU, about a third
            // of an H100's f32 rate at 450 operations a lane-step. Too high only makes tiles
            // longer; the stop check still ends a tile within seconds.
            2.0e10
        }
    }

    fn set_stop(&mut self, stop: Stop) {
        self.stop = stop;
    }

    fn dispatch_stats(&self) -> Option<DispatchStats> {
        Some(self.queue.stats)
    }

    fn run_tile(&mut self, plan: &Plan, tile: &Tile, starts: &[State<f64>]) -> Runs {
        self.queue.run(&self.ctx, &self.stop, plan, tile, starts)
    }

    fn tiles_in_flight(&self, tile_runs: u64) -> usize {
        self.queue.tiles_in_flight(&self.ctx, tile_runs)
    }

    fn run_tiles(
        &mut self,
        plan: &Plan,
        tiles: &[(Tile, Vec<State<f64>>)],
        done: &mut dyn FnMut(usize, Vec<PointRun>) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        self.queue
            .run_tiles(&self.ctx, &self.stop, plan, tiles, done)
    }

    fn monodromies(
        &mut self,
        max_step: f64,
        jobs: &[MonodromyJob],
    ) -> anyhow::Result<Option<Vec<Option<Monodromy>>>> {
        let ctx = &self.ctx;
        let kernel = self
            .monodromy
            .get_or_insert_with(|| monodromy::MonodromyKernel::new(ctx));
        kernel.run(ctx, &self.stop, max_step, jobs).map(Some)
    }
}
