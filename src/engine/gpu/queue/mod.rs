//! Host side of the persistent-lane kernel (`shaders/queue.wgsl`): a fixed number of lanes
//! in flight works through a queue of points, a lane taking the next point as soon as its
//! point ends (all periods run, settled early, or diverged).
//!
//! A call to [`Queue::run`] covers whole continuation chains, and each chain is one lane's:
//! the lane runs the chain's positions one after another, the state carried in the lane
//! (starting fresh, a chain is one point). The tile's chains, sorted by their steps per
//! period, longest first, are one queue (cut only where their forcing tables would
//! overflow the forcing texture): lanes that claim at about the same time, neighbours in a subgroup,
//! have similar N, and the chains that set the queue's end start first. A point appends its
//! hits (tagged with its job and period) and, at its end, its completion record to two lists
//! through atomic counters; each list has two halves, which rounds use in turn. A queue runs
//! in **rounds**, each one submission in its half:
//!
//! 1. the uniform, naming the half;
//! 2. copies of the used parts of the lists the round before last appended to this half
//!    (their counts were read by then), and the clearing of its counters;
//! 3. dispatches of [`steps_per_dispatch`] steps for every lane in flight (none once
//!    every point's record is counted);
//! 4. a copy of the half's two counters.
//!
//! Round k+1 is submitted before round k is read, so the device always has the next round
//! queued while the host parses the last one (a staging buffer per half). Nothing waits for
//! a slot: a lane pauses only where a list is full, until the next round. Lanes in flight
//! come from the adapter ([`Queue::lanes_in_flight`]), never from the plan's structure, and
//! the lists never cap them ([`HITS_PER_LANE`] and [`DONE_PER_LANE`] entries a lane, within
//! the device's binding size). Only what was appended crosses to the host. A queue that
//! stops making progress (no point completes in twice the longest point's dispatches) is an
//! error, not a hang ([`Watchdog`]), and so is a list the host finds inconsistent (a hit out
//! of order, a point completed twice or missing hits).
//!
//! The kernel is built in one of two loop shapes ([`LoopShape`]): flat on a hardware adapter
//! (a lane never waits at its period end for its subgroup's longest N), an inner loop to each
//! period's end on a software one (llvmpipe runs a loop's branches under a mask). Both give
//! the same bits.
//!
//! `--lyapunov` runs go through the same queue with the tangent stepping
//! (`shaders/queue_tangent.wgsl`, compiled on first use): each lane carries its point's
//! tangent vector and sum of ln |v| on the device, reset when it starts a point, and the sum
//! comes back in the point's completion record.

mod buffers;
mod rounds;
mod sizing;

use crate::engine::gpu::device::GpuContext;
#[cfg(doc)]
use crate::engine::gpu::kernel::steps_per_dispatch;
use crate::engine::gpu::kernel::{compute_pipeline, layouts, split_by_forcing};
use crate::engine::run::{chain_jobs, PositionJob, Stop};
use crate::engine::DispatchStats;
use crate::engine::PointRun;
use crate::model::State;
use crate::plan::{Numerics, Plan, Tile};
use buffers::{upload, Buffers};
use rounds::Rounds;
use sizing::{adapter_lanes, lanes_in_flight, max_binding, max_texels};

pub use buffers::Job;
pub use sizing::{
    lanes_from_env, record_floats, Lists, DONE_PER_LANE, DONE_WORDS, HALF_BYTES_MAX, HITS_PER_LANE,
    HIT_BYTES as LIST_HIT_BYTES, KNOWN_SMS, LANES_DISCRETE, LANES_ENV, LANES_SOFTWARE_PER_CORE,
    MAX_LANES, RESIDENT_PER_SM, TILES_IN_FLIGHT,
};

/// The persistent-lane kernel: model + stepping kernel (for its helpers and bindings) +
/// the orbit metrics + the plain stepping + `shaders/queue.wgsl`.
pub const QUEUE_SHADER_SOURCE: &str = concat!(
    include_str!("../../../../shaders/model.wgsl"),
    "\n",
    include_str!("../../../../shaders/rk4.wgsl"),
    "\n",
    include_str!("../../../../shaders/metrics.wgsl"),
    "\n",
    include_str!("../../../../shaders/queue_step.wgsl"),
    "\n",
    include_str!("../../../../shaders/queue.wgsl")
);

/// The same queue with the tangent stepping (`--lyapunov`): model + stepping kernel +
/// metrics + `shaders/tangent.wgsl` + `shaders/queue_tangent.wgsl` + `shaders/queue.wgsl`.
pub const QUEUE_TANGENT_SHADER_SOURCE: &str = concat!(
    include_str!("../../../../shaders/model.wgsl"),
    "\n",
    include_str!("../../../../shaders/rk4.wgsl"),
    "\n",
    include_str!("../../../../shaders/metrics.wgsl"),
    "\n",
    include_str!("../../../../shaders/tangent.wgsl"),
    "\n",
    include_str!("../../../../shaders/queue_tangent.wgsl"),
    "\n",
    include_str!("../../../../shaders/queue.wgsl")
);

/// The queue kernel's entry point.
const ENTRY: &str = "rk4_queue";

/// The compiled queue kernel on a device, and reusable buffers.
pub struct Queue {
    layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    /// The kernel's loop shape, which both pipelines are built with.
    pub shape: LoopShape,
    pipeline: wgpu::ComputePipeline,
    /// The tangent kernel, compiled on the first `--lyapunov` run.
    tangent_pipeline: Option<wgpu::ComputePipeline>,
    bufs: Option<Buffers>,
    /// Lane-steps executed by the last [`Queue::run`] or [`Queue::run_tiles`].
    pub lane_steps: u64,
    /// What the last [`Queue::run`] or [`Queue::run_tiles`] issued.
    pub stats: DispatchStats,
    /// Entries of each list half per lane in flight where not [`HITS_PER_LANE`] and
    /// [`DONE_PER_LANE`] (tests set one, so lanes find the lists full and pause).
    pub list_per_lane: Option<u32>,
    /// Lanes in flight wanted, where not the adapter's ([`adapter_lanes`]): `bench --kernel`'s
    /// curve, or [`LANES_ENV`].
    pub lanes_wanted: Option<u32>,
}

/// How the queue kernel's steps loop (`shaders/queue.wgsl`, its `PERIOD_LOOP` override).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopShape {
    /// One loop of one step an iteration, a period's end and a point's end branches in it:
    /// no lane waits at its period end for its subgroup's longest N. For hardware GPUs.
    Flat,
    /// The steps to each period's end as an inner loop: for software adapters, which run
    /// every branch of a loop's body under a mask (the flat shape was 8x slower on map48 on
    /// lavapipe, `docs/performance.md`).
    PeriodLoop,
}

impl LoopShape {
    /// The variable that overrides the adapter's shape (`flat` or `period`): for tests and
    /// for measuring both shapes on one device (`results/gpu-engine/run.sh`).
    pub const ENV: &'static str = "ROTORSWEEP_GPU_LOOP";

    /// The shape [`LoopShape::ENV`] names, `None` where it is unset or empty; an unknown
    /// value is an input error.
    pub fn from_env() -> Result<Option<Self>, crate::InputError> {
        match std::env::var(Self::ENV).ok().as_deref() {
            None | Some("") => Ok(None),
            Some("flat") => Ok(Some(LoopShape::Flat)),
            Some("period") => Ok(Some(LoopShape::PeriodLoop)),
            Some(other) => Err(crate::InputError::new(format!(
                "{} = '{other}': allowed flat, period (or unset: the adapter's)",
                Self::ENV
            ))),
        }
    }

    /// The shape for an adapter: [`LoopShape::PeriodLoop`] on a software one, else
    /// [`LoopShape::Flat`], unless [`LoopShape::from_env`] names one.
    pub fn for_adapter(software: bool) -> Result<Self, crate::InputError> {
        Ok(Self::from_env()?.unwrap_or(match software {
            true => LoopShape::PeriodLoop,
            false => LoopShape::Flat,
        }))
    }

    /// The pipeline's override constants.
    fn constants(self) -> &'static [(&'static str, f64)] {
        match self {
            LoopShape::Flat => &[("PERIOD_LOOP", 0.0)],
            LoopShape::PeriodLoop => &[("PERIOD_LOOP", 1.0)],
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            LoopShape::Flat => "flat",
            LoopShape::PeriodLoop => "period",
        }
    }
}

impl Queue {
    /// Compile the kernel, in `shape`, and build its pipeline.
    pub fn new(ctx: &GpuContext, shape: LoopShape) -> Self {
        // The storage bindings `rk4_queue` uses (numbered as rk4.wgsl, tangent.wgsl and
        // queue.wgsl declare them; the forcing texture is 2); the plain kernel leaves the
        // tangent's (7, 8) unused.
        let storage = [
            (3, false),
            (4, false),
            (6, false),
            (7, false),
            (8, false),
            (9, true),
            (10, false),
            (11, false),
        ];
        let (layout, pl) = layouts(&ctx.device, "queue", &storage);
        let constants = shape.constants();
        let pipeline = compute_pipeline(&ctx.device, &pl, (QUEUE_SHADER_SOURCE, ENTRY), constants);
        Queue {
            layout,
            pipeline_layout: pl,
            shape,
            pipeline,
            tangent_pipeline: None,
            bufs: None,
            lane_steps: 0,
            stats: DispatchStats::default(),
            list_per_lane: None,
            lanes_wanted: None,
        }
    }

    /// Fresh tiles of `tile_runs` runs one queue should hold ([`Queue::run_tiles`]): up to
    /// [`TILES_IN_FLIGHT`], as many as one binding holds the jobs of.
    pub fn tiles_in_flight(&self, ctx: &GpuContext, tile_runs: u64) -> usize {
        let per_tile = tile_runs.max(1) * std::mem::size_of::<Job>() as u64;
        ((max_binding(ctx) / per_tile) as usize).clamp(1, TILES_IN_FLIGHT)
    }

    /// Lanes in flight and list sizes for a queue ([`sizing::lanes_in_flight`] with this
    /// queue's [`Queue::lanes_wanted`] and [`Queue::list_per_lane`]).
    pub fn lanes_in_flight(
        &self,
        ctx: &GpuContext,
        (chains, points): (u32, u32),
        numerics: &Numerics,
    ) -> (u32, Lists) {
        let a = &ctx.adapter;
        let target = self
            .lanes_wanted
            .unwrap_or_else(|| adapter_lanes(a.is_software(), &a.name));
        lanes_in_flight(
            ctx,
            (target, self.list_per_lane),
            (chains, points),
            numerics,
        )
    }

    /// Integrate a tile: each chain one lane's, its positions one after another with the
    /// state carried ([`crate::engine::Engine::run_tile`]).
    pub fn run(
        &mut self,
        ctx: &GpuContext,
        stop: &Stop,
        plan: &Plan,
        tile: &Tile,
        starts: &[State<f64>],
    ) -> anyhow::Result<Vec<PointRun>> {
        self.begin(ctx, plan);
        let (jobs, len) = chain_jobs(plan, tile, starts);
        self.run_sorted(ctx, stop, plan, (&longest_first(&jobs, len), len))
    }

    /// [`Queue::run`] of a tile's jobs, sorted ([`longest_first`]), whole chains of `len`.
    fn run_sorted(
        &mut self,
        ctx: &GpuContext,
        stop: &Stop,
        plan: &Plan,
        (sorted, len): (&[PositionJob], usize),
    ) -> anyhow::Result<Vec<PointRun>> {
        let mut out: Vec<Option<PointRun>> = (0..sorted.len()).map(|_| None).collect();
        for r in split_by_forcing(sorted, len, max_texels(ctx)) {
            let part = &sorted[r];
            let mut put = |_, runs: Vec<PointRun>| {
                for (j, run) in part.iter().zip(runs) {
                    out[j.slot] = Some(run);
                }
                Ok(())
            };
            let numerics = &plan.numerics;
            self.run_queue(
                ctx,
                stop,
                numerics,
                (part, len as u32),
                &[part.len()],
                &mut put,
            )?;
        }
        Ok(out
            .into_iter()
            .map(|r| r.expect("every point ran"))
            .collect())
    }

    /// Integrate fresh tiles, handing each tile's runs to `done` as soon as its last point is
    /// read ([`crate::engine::Engine::run_tiles`]). Consecutive tiles join one queue, each
    /// tile's chains longest first and the tiles in order, where N never rises across the
    /// join ([`joinable`]): then the lanes that a tile's last points would leave idle take the
    /// next tile's points instead. Other tiles run one at a time.
    pub fn run_tiles(
        &mut self,
        ctx: &GpuContext,
        stop: &Stop,
        plan: &Plan,
        tiles: &[(Tile, Vec<State<f64>>)],
        done: &mut dyn FnMut(usize, Vec<PointRun>) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        let sorted: Vec<(Vec<PositionJob>, usize)> = tiles
            .iter()
            .map(|(tile, starts)| {
                let (jobs, len) = chain_jobs(plan, tile, starts);
                (longest_first(&jobs, len), len)
            })
            .collect();
        self.begin(ctx, plan);
        let mut first = 0;
        while first < tiles.len() {
            let limits = (max_texels(ctx), self.shape);
            let (jobs, bounds) = joinable(&sorted, first, limits);
            let len = sorted[first].1;
            if bounds.len() == 1 {
                let runs = self.run_sorted(ctx, stop, plan, (&jobs, len))?;
                done(first, runs)?;
            } else {
                let mut hand = |i, runs| done(first + i, runs);
                self.run_joined(ctx, stop, plan, (&jobs, len), &bounds, &mut hand)?;
            }
            first += bounds.len();
        }
        Ok(())
    }

    /// Joined sorted tiles (their jobs, whole chains of `len`, each tile ending at its
    /// `bounds` entry) as one queue, each tile's runs to `hand` in tile order as soon as the
    /// tile is complete.
    fn run_joined(
        &mut self,
        ctx: &GpuContext,
        stop: &Stop,
        plan: &Plan,
        (all, len): (&[PositionJob], usize),
        bounds: &[usize],
        hand: &mut dyn FnMut(usize, Vec<PointRun>) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        let lo = |i: usize| i.checked_sub(1).map_or(0, |i| bounds[i]);
        let numerics = &plan.numerics;
        self.run_queue(
            ctx,
            stop,
            numerics,
            (all, len as u32),
            bounds,
            &mut |i, runs| {
                let mut out: Vec<Option<PointRun>> = (0..runs.len()).map(|_| None).collect();
                for (j, run) in all[lo(i)..bounds[i]].iter().zip(runs) {
                    out[j.slot] = Some(run);
                }
                let runs = out.into_iter().map(|r| r.expect("every point ran"));
                hand(i, runs.collect())
            },
        )
    }

    /// Reset the counters of a run (one tile's, or `run_tiles`' all) and compile what it
    /// needs.
    fn begin(&mut self, ctx: &GpuContext, plan: &Plan) {
        self.lane_steps = 0;
        self.stats = DispatchStats::default();
        if plan.numerics.lyapunov && self.tangent_pipeline.is_none() {
            let (pl, src) = (&self.pipeline_layout, QUEUE_TANGENT_SHADER_SOURCE);
            let constants = self.shape.constants();
            self.tangent_pipeline =
                Some(compute_pipeline(&ctx.device, pl, (src, ENTRY), constants));
        }
    }

    /// Integrate one queue of whole chains of `chain_len` jobs each, cut into consecutive
    /// groups of jobs ending at `bounds`: each group's runs, in job order, go to `hand` (with
    /// the group's index) as soon as they are all read, the groups in order.
    fn run_queue(
        &mut self,
        ctx: &GpuContext,
        stop: &Stop,
        numerics: &Numerics,
        (jobs, chain_len): (&[PositionJob], u32),
        bounds: &[usize],
        hand: &mut dyn FnMut(usize, Vec<PointRun>) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        let chains = jobs.len() as u32 / chain_len;
        let sizes = self.lanes_in_flight(ctx, (chains, jobs.len() as u32), numerics);
        let bufs = upload(&mut self.bufs, (ctx, &self.layout), sizes, numerics, jobs);
        let pipeline = match numerics.lyapunov {
            true => self.tangent_pipeline.as_ref().expect("compiled by `begin`"),
            false => &self.pipeline,
        };
        let mut rounds = Rounds {
            ctx,
            pipeline,
            bufs,
            lane_steps: &mut self.lane_steps,
            stats: &mut self.stats,
        };
        rounds.run(stop, numerics, (jobs, chain_len), sizes, bounds, hand)
    }
}

/// The end of the tiles from `first` that join one queue: while their forcing tables fit
/// one texture of `max_texels`, and in the period-loop shape ([`LoopShape::PeriodLoop`]) only
/// while the next tile's longest chain is no longer than the last one's shortest (N never
/// rises across a join). There lanes that claim far apart in the queue run side by side in
/// a subgroup, which waits at each period end for its longest lane; a rise in N at a join
/// would put a tile's longest points beside the last one's shortest. Joined anyway, map48 in
/// four tiles that each span the Omega axis (N 63..6284) ran 1.5x slower on lavapipe than
/// one tile at a time (`docs/performance.md`, "Tiles that overlap"). The flat loop has no
/// such wait, so there any tiles join. Returns the joined tiles' jobs and where each tile
/// ends in them (one entry: the tile runs alone).
fn joinable(
    sorted: &[(Vec<PositionJob>, usize)],
    first: usize,
    (max_texels, shape): (u64, LoopShape),
) -> (Vec<PositionJob>, Vec<usize>) {
    let steps = |c: &[PositionJob]| c.iter().map(|j| j.n as u64).sum::<u64>();
    let len = sorted[first].1;
    let mut all = sorted[first].0.clone();
    let mut bounds = vec![all.len()];
    for (next, _) in &sorted[first + 1..] {
        let shortest = all.rchunks(len).next().map_or(0, steps);
        let longest = next.chunks(len).next().map_or(0, steps);
        if shape == LoopShape::PeriodLoop && longest > shortest {
            break;
        }
        all.extend_from_slice(next);
        if split_by_forcing(&all, len, max_texels).len() > 1 {
            all.truncate(bounds[bounds.len() - 1]);
            break;
        }
        bounds.push(all.len());
    }
    (all, bounds)
}

/// `jobs` (whole chains of `len`), the chains sorted by their steps, longest first: the
/// chains that set the queue's end start first, and the short ones fill in around them.
fn longest_first(jobs: &[PositionJob], len: usize) -> Vec<PositionJob> {
    let mut order: Vec<&[PositionJob]> = jobs.chunks(len).collect();
    order.sort_by_key(|c| std::cmp::Reverse(c.iter().map(|j| j.n as u64).sum::<u64>()));
    order.into_iter().flatten().copied().collect()
}
