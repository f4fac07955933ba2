//! Host side of the persistent-lane kernel (`shaders/queue.wgsl`): a fixed number of lanes
//! in flight works through a queue of points, a lane taking the next point as soon as its
//! point ends (all periods run, settled early, or diverged).
//!
//! A call to [`Queue::run`] covers whole continuation chains, and each chain is one lane's:
//! the lane runs the chain's positions one after another, the state carried in the lane
//! (starting fresh, a chain is one point). The tile's chains, sorted by their steps per
//! period, longest first, are one queue (cut only where their forcing tables would
//! overflow the forcing texture): lanes that claim at about the same time, neighbours in a subgroup,
//! have similar N, and the chains that set the queue's end start first. A point takes the
//! next ring slot when it starts; the host drains the slots in that order. A queue runs in
//! **rounds**, each one submission:
//!
//! 1. the uniform with `limit`, the first sequence number whose ring slot is undrained;
//! 2. dispatches of [`MAX_STEPS_PER_DISPATCH`] steps for every lane in flight (none once
//!    every point is known complete);
//! 3. a copy of the ring's `done` words, and a copy of the hits and final states of the
//!    points found complete (a contiguous run of sequence numbers) by an earlier round.
//!
//! Round k+1 is submitted before round k's copies are read, so the device always has the
//! next round queued while the host drains the last one (two staging buffers, used in turn).
//! Lanes in flight come from the adapter ([`Queue::lanes_in_flight`]), never from the
//! plan's structure; the ring holds up to [`RING_PER_LANE`] slots per lane in flight, within the
//! device's binding size. Only section hits, final states and the done words cross to the
//! host. A queue that stops making progress (no point completes in twice the longest
//! point's dispatches) is an error, not a hang ([`Watchdog`]).
//!
//! The kernel is built in one of two loop shapes ([`LoopShape`]): flat on a hardware adapter
//! (a lane never waits at its period end for its subgroup's longest N), an inner loop to each
//! period's end on a software one (llvmpipe runs a loop's branches under a mask). Both give
//! the same bits.
//!
//! `--lyapunov` runs go through the same queue with the tangent stepping
//! (`shaders/queue_tangent.wgsl`, compiled on first use): each lane carries its point's
//! tangent vector and sum of ln |v| on the device, reset when it starts a point, and the sum
//! comes back in the point's ring slot.

use bytemuck::{Pod, Zeroable};

use super::device::GpuContext;
use super::kernel::{
    bind_buffers, compute_pipeline, forcing_texture, lane_records, layouts, plain_buffer, range,
    read_mapped, split_by_forcing, storage_buffer, write_forcing, DispatchParams, Lane,
    FORCING_WIDTH, WORKGROUP,
};
use super::schedule::{
    CLOCK_BYTES, LNSUM_BYTES, MAX_STEPS_PER_DISPATCH, STATE_BYTES, SUBMISSION_LANE_STEPS,
};
use crate::engine::run::{chain_jobs, PositionJob, Stop};
use crate::engine::settle::SettleRule;
use crate::engine::DispatchStats;
use crate::engine::PointRun;
use crate::model::{State, DIM};
use crate::plan::{Numerics, Plan, Tile};

/// The persistent-lane kernel: model + stepping kernel (for its helpers and bindings) +
/// the plain stepping + `shaders/queue.wgsl`.
pub const QUEUE_SHADER_SOURCE: &str = concat!(
    include_str!("../../../shaders/model.wgsl"),
    "\n",
    include_str!("../../../shaders/rk4.wgsl"),
    "\n",
    include_str!("../../../shaders/queue_step.wgsl"),
    "\n",
    include_str!("../../../shaders/queue.wgsl")
);

/// The same queue with the tangent stepping (`--lyapunov`): model + stepping kernel +
/// `shaders/tangent.wgsl` + `shaders/queue_tangent.wgsl` + `shaders/queue.wgsl`.
pub const QUEUE_TANGENT_SHADER_SOURCE: &str = concat!(
    include_str!("../../../shaders/model.wgsl"),
    "\n",
    include_str!("../../../shaders/rk4.wgsl"),
    "\n",
    include_str!("../../../shaders/tangent.wgsl"),
    "\n",
    include_str!("../../../shaders/queue_tangent.wgsl"),
    "\n",
    include_str!("../../../shaders/queue.wgsl")
);

/// One point of a queue: its lane record and start state. WGSL twin: `Job` in
/// `shaders/queue.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct Job {
    pub lane: Lane,
    pub start: [f32; DIM],
}

/// Lanes in flight on a software adapter, per core: lavapipe runs a workgroup of 64 on one
/// core, and the fewer lanes beyond that, the sooner a lane refills and the shorter the
/// queue's tail. Measured on the 48 x 48 map (2 cores): 128 lanes 29.7 s, 256 34.8 s, 512
/// 36.0 s, all 2304 at once 39.0 s (`docs/performance.md`).
pub const LANES_SOFTWARE_PER_CORE: u32 = 64;

/// Cores a software adapter runs workgroups on.
fn cores() -> u32 {
    std::thread::available_parallelism().map_or(1, |n| n.get()) as u32
}

/// Lanes in flight on a software adapter: one workgroup per core.
fn software_lanes() -> u32 {
    LANES_SOFTWARE_PER_CORE * cores()
}

/// Live lanes per workgroup for `lanes` lanes in flight. A software adapter runs a
/// workgroup on one core, so fewer lanes than a workgroup per core (a few continuation
/// chains) are spread over all cores; a hardware one takes full workgroups.
fn group_lanes(software: bool, lanes: u32) -> u32 {
    match software {
        true => lanes.div_ceil(cores()).clamp(1, WORKGROUP),
        false => WORKGROUP,
    }
}
/// Lanes in flight on a discrete GPU: about an H100's resident threads (132 SMs x 2048).
pub const LANES_DISCRETE: u32 = 1 << 18;
/// Ring slots per lane in flight, at least: fewer lanes run where the binding cannot hold
/// this many.
pub const RING_PER_LANE_MIN: u32 = 4;
/// Ring slots per lane in flight wanted. A finished point's slot is free again about four
/// rounds later (seen complete, copied, read, the new limit submitted), so a lane whose
/// points take less than a round each needs several rounds' worth or it waits. Measured on
/// lavapipe (2 cores, 128 lanes, 4096 points of 256 periods): 4 slots 11.4 s with the
/// cores 58 % busy, 16 slots 7.7 s, 64 slots 6.6 s; byte-identical summaries.
pub const RING_PER_LANE: u32 = 64;
/// Fresh tiles one queue holds at most ([`Queue::run_tiles`], where they may join). More
/// would hold more tiles' runs in host memory while the first one's longest points run.
/// Emulated (`schedule::tests::overlapping_tiles_remove_all_but_the_last_tiles_tail`: four
/// tiles of 4096 points, Omega the slow axis, 1024 lanes): 126 dispatches joined, 155 one
/// at a time.
pub const TILES_IN_FLIGHT: usize = 4;
/// Per-lane state bytes as `rk4.wgsl` lays them out (state, early exit's reference and span
/// hits and its span's two trend sums).
const LANE_STATE_BYTES: u64 = 5 * STATE_BYTES;
/// Target seconds of one round: the latency of the stop check and of a point's hits.
const ROUND_S: f64 = 0.5;
/// Rounds of points the ring must hold. A slot is free again about four rounds after its
/// point ends (above), and its point was claimed a round or more before that; with fewer
/// slots lanes wait for theirs while the dispatches are counted in full, and a round of
/// waiting lanes is quick, so the time rule grew such rounds further. Measured on lavapipe
/// (128 lanes, ring 8192, 65,536 points of 32 periods, 455 dispatches at 99.5 % lane
/// utilisation with a ring of every point): uncapped 699 dispatches at 64.7 %; a cap of
/// 1/4 of the ring 487 at 92.9 %; 1/6, 1/8 and 1/12 455 at 99.5 %; same wall time within
/// noise, byte-identical summaries.
const RING_ROUNDS: f64 = 6.0;
/// Words per ring slot in `done`.
const DONE_WORDS: u64 = 4;
/// Words of `queue`: the two counters (chains, sequence numbers) and two unused, then four
/// per lane in flight.
const QUEUE_HEAD_WORDS: u64 = 4;
const QUEUE_LANE_WORDS: u64 = 4;

struct Buffers {
    lanes: u32,
    /// Ring slots the done words hold, and bytes of the hits ring.
    ring: u32,
    hits_bytes: u64,
    jobs_cap: u64,
    forcing_cap: u64,
    uniform: wgpu::Buffer,
    jobs: wgpu::Buffer,
    forcing: wgpu::Texture,
    hits: wgpu::Buffer,
    queue: wgpu::Buffer,
    done: wgpu::Buffer,
    /// `--lyapunov`'s: the start vector then each lane's tangent
    /// (`shaders/queue_tangent.wgsl`; the lanes' sums of ln |v| only in the bind group).
    tangent: wgpu::Buffer,
    /// Per round in turn: the done words, then the copied slots.
    staging: [wgpu::Buffer; 2],
    bind_group: wgpu::BindGroup,
}

impl Buffers {
    /// Do these buffers hold a queue of (lanes, ring slots, hits bytes, jobs, forcing
    /// entries)?
    fn hold(&self, (lanes, ring, hits_bytes, jobs, forcing): (u32, u32, u64, u64, u64)) -> bool {
        self.lanes >= lanes
            && self.ring >= ring
            && self.hits_bytes >= hits_bytes
            && self.jobs_cap >= jobs
            && self.forcing_cap >= forcing
    }
}

/// One submitted round: which staging buffer it copies into and the points whose slots it
/// copies.
struct Round {
    idx: wgpu::SubmissionIndex,
    dispatches: u64,
    staging: usize,
    copied: std::ops::Range<u32>,
}

/// What the host knows of a queue's points while it runs. Slots are indexed by sequence
/// number (the order points started in), runs by job.
struct Drain {
    points: u32,
    /// A `--lyapunov` queue: the tangent kernel, and slots ending in the sum of ln |v|.
    tangent: bool,
    /// Ring slots of this queue, and bytes per slot.
    ring: u32,
    slot_bytes: u64,
    /// Per sequence number: (1 + diverged period, 1 + settled period, job) once its slot
    /// was seen complete.
    done: Vec<Option<(u32, u32, u32)>>,
    /// Every sequence number before this one is known complete.
    known: u32,
    /// Points scheduled for a copy (all before this one).
    copied: u32,
    /// Points whose outputs were read: their ring slots are free again.
    drained: u32,
    /// Upper bounds on the lane-steps left: every point not seen complete running its whole
    /// transient, and all the points' work less the slots issued (a bound while no slot
    /// idled).
    unseen_work: u64,
    unissued_work: u64,
    runs: Vec<Option<PointRun>>,
    groups: Groups,
}

/// The groups of a queue's jobs (tiles) handed over as each completes: consecutive job
/// ranges ending at `bounds`, with the runs each still waits for.
struct Groups {
    bounds: Vec<usize>,
    left: Vec<usize>,
    /// Groups handed over (all before this one).
    handed: usize,
}

impl Groups {
    fn new(bounds: &[usize]) -> Self {
        let left = bounds
            .iter()
            .scan(0, |lo, &b| Some(b - std::mem::replace(lo, b)))
            .collect();
        Groups {
            bounds: bounds.to_vec(),
            left,
            handed: 0,
        }
    }

    /// Job `job`'s run was read.
    fn read(&mut self, job: usize) {
        self.left[self.bounds.partition_point(|&b| b <= job)] -= 1;
    }

    /// Hand every complete group not handed yet to `hand`, in order, taking its runs out
    /// of `runs` (the host keeps only the groups still running).
    fn hand_complete(
        &mut self,
        runs: &mut [Option<PointRun>],
        hand: &mut dyn FnMut(usize, Vec<PointRun>) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        while self.handed < self.bounds.len() && self.left[self.handed] == 0 {
            let lo = self.handed.checked_sub(1).map_or(0, |i| self.bounds[i]);
            let group = runs[lo..self.bounds[self.handed]]
                .iter_mut()
                .map(|r| r.take().expect("every point of a complete group read"))
                .collect();
            hand(self.handed, group)?;
            self.handed += 1;
        }
        Ok(())
    }
}

/// Dispatches a round. Sized by time: doubled while a round takes under [`ROUND_S`] / 2,
/// halved over 2 [`ROUND_S`], so the stop flag is seen within seconds on any device. Capped
/// so that the points a round completes fill at most 1 / [`RING_ROUNDS`] of the ring.
#[derive(Debug)]
struct RoundSizer {
    size: u64,
    /// A submission's worth of dispatches ([`SUBMISSION_LANE_STEPS`]).
    budget: u64,
    ring: u64,
    /// Points a dispatch completes: at first every point running its whole transient, then
    /// the latest round's count where that is higher (early exit, short points).
    per_dispatch: f64,
    whole: f64,
    last: std::time::Instant,
}

impl RoundSizer {
    /// For dispatches of `slots` lane-step slots, a ring of `ring` slots, and a queue of
    /// `points` points of `work` lane-steps in all when none exits early.
    fn new(slots: u64, ring: u32, (points, work): (u32, u64)) -> Self {
        let whole = slots as f64 * points as f64 / work.max(1) as f64;
        RoundSizer {
            size: 1,
            budget: (SUBMISSION_LANE_STEPS / slots).max(1),
            ring: ring as u64,
            per_dispatch: whole,
            whole,
            last: std::time::Instant::now(),
        }
    }

    /// Dispatches the next round may issue.
    fn size(&self) -> u64 {
        let cap = (self.ring as f64 / (RING_ROUNDS * self.per_dispatch)).floor() as u64;
        self.size.min(cap).max(1)
    }

    /// After reading a round of `dispatches` dispatches in which `completed` more points
    /// became known complete.
    fn read(&mut self, dispatches: u64, completed: u32) {
        let took = self.last.elapsed().as_secs_f64();
        self.last = std::time::Instant::now();
        if took < ROUND_S / 2.0 {
            self.size = (self.size * 2).min(self.budget);
        } else if took > 2.0 * ROUND_S {
            self.size = (self.size / 2).max(1);
        }
        if dispatches > 0 {
            self.per_dispatch = self.whole.max(completed as f64 / dispatches as f64);
        }
    }
}

/// Turns a queue that stops making progress into an error instead of a hang. The lowest
/// sequence number not known complete has started (numbers are taken at a point's start),
/// and a started point never waits, so it ends within its own steps: at most `longest`
/// dispatches of [`MAX_STEPS_PER_DISPATCH`]. Once every started point is complete the host
/// copies and drains within two rounds. So rounds read with neither `known` nor `drained`
/// moving, more than twice `longest` dispatches and more than four rounds in all, mean the
/// kernel or the driver lost a point (a slot overwritten, a done word never written).
#[derive(Debug)]
struct Watchdog {
    longest: u64,
    seen: (u32, u32),
    dispatches: u64,
    rounds: u32,
}

impl Watchdog {
    /// For a queue whose longest point runs `max_steps` steps.
    fn new(max_steps: u64) -> Self {
        Watchdog {
            longest: max_steps.div_ceil(MAX_STEPS_PER_DISPATCH as u64) + 1,
            seen: (0, 0),
            dispatches: 0,
            rounds: 0,
        }
    }

    /// After reading a round of `dispatches` dispatches: `known` and `drained` as they now
    /// stand, of `points`.
    fn read(
        &mut self,
        dispatches: u64,
        (known, drained): (u32, u32),
        points: u32,
    ) -> anyhow::Result<()> {
        if (known, drained) != self.seen {
            (self.seen, self.dispatches, self.rounds) = ((known, drained), 0, 0);
            return Ok(());
        }
        self.dispatches += dispatches;
        self.rounds += 1;
        match self.rounds > 4 && self.dispatches > 2 * self.longest {
            true => anyhow::bail!(
                "the GPU queue made no progress in {} dispatches over {} rounds \
                 (points complete {known} of {points}, drained {drained}; a point needs at most \
                 {} dispatches): the kernel or the driver lost a point",
                self.dispatches,
                self.rounds,
                self.longest
            ),
            false => Ok(()),
        }
    }
}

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
    /// Ring slots wanted per lane in flight ([`RING_PER_LANE`]; tests lower it to make the
    /// ring wrap and lanes wait for their slots).
    pub ring_per_lane: u32,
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
        let pipeline = compute_pipeline(&ctx.device, &pl, QUEUE_SHADER_SOURCE, constants);
        Queue {
            layout,
            pipeline_layout: pl,
            shape,
            pipeline,
            tangent_pipeline: None,
            bufs: None,
            lane_steps: 0,
            stats: DispatchStats::default(),
            ring_per_lane: RING_PER_LANE,
        }
    }

    /// Fresh tiles of `tile_runs` runs one queue should hold ([`Queue::run_tiles`]): up to
    /// [`TILES_IN_FLIGHT`], as many as one binding holds the jobs of.
    pub fn tiles_in_flight(&self, ctx: &GpuContext, tile_runs: u64) -> usize {
        let per_tile = tile_runs.max(1) * std::mem::size_of::<Job>() as u64;
        ((Self::max_binding(ctx) / per_tile) as usize).clamp(1, TILES_IN_FLIGHT)
    }

    /// Largest binding the device allows, in bytes.
    fn max_binding(ctx: &GpuContext) -> u64 {
        ctx.limits
            .max_storage_buffer_binding_size
            .min(ctx.limits.max_buffer_size)
    }

    /// Lanes in flight on this device for a queue of `chains` chains and `points` points
    /// of `numerics` (its hits and Lyapunov sums in the ring), and the ring's slots: the adapter's kind sets the target, its
    /// limits (workgroups per dispatch, binding sizes) cap it, a chain is one lane's, and
    /// the ring must hold [`RING_PER_LANE_MIN`] slots per lane (fewer lanes where it cannot)
    /// and holds up to [`Queue::ring_per_lane`] where the binding allows.
    pub fn lanes_in_flight(
        &self,
        ctx: &GpuContext,
        (chains, points): (u32, u32),
        numerics: &Numerics,
    ) -> (u32, u32) {
        let target = match ctx.adapter.is_software() {
            true => software_lanes(),
            false => LANES_DISCRETE,
        };
        let max = Self::max_binding(ctx);
        let by_dispatch = ctx.limits.max_compute_workgroups_per_dimension as u64 * WORKGROUP as u64;
        let by_state = max / LANE_STATE_BYTES;
        let slot_bytes = slot_bytes(numerics);
        let ring_max = (max / slot_bytes).min(max / (DONE_WORDS * 4)).max(1);
        let lanes = (target as u64)
            .min(by_dispatch)
            .min(by_state)
            .min(chains as u64)
            .min((ring_max / RING_PER_LANE_MIN as u64).max(1))
            .max(1);
        let ring = (lanes * self.ring_per_lane as u64)
            .min(ring_max)
            .min(points as u64);
        (lanes as u32, ring.max(1) as u32)
    }

    fn ensure_buffers(
        &mut self,
        ctx: &GpuContext,
        (lanes, ring): (u32, u32),
        numerics: &Numerics,
        jobs: u64,
        forcing: u64,
    ) {
        let hits_bytes = ring as u64 * slot_bytes(numerics);
        let want = (lanes, ring, hits_bytes, jobs, forcing);
        if self.bufs.as_ref().is_some_and(|b| b.hold(want)) {
            return;
        }
        let old = self.bufs.as_ref();
        let lanes = lanes.max(old.map_or(0, |b| b.lanes));
        let ring = ring.max(old.map_or(0, |b| b.ring));
        let jobs_cap = jobs.max(old.map_or(0, |b| b.jobs_cap));
        let forcing_cap = forcing.max(old.map_or(0, |b| b.forcing_cap));
        let ring_bytes = hits_bytes.max(old.map_or(0, |b| b.hits_bytes));
        let dev = &ctx.device;
        let storage = |label, size: u64| storage_buffer(dev, label, size);
        let l = lanes as u64;
        let uniform = plain_buffer(
            dev,
            "queue params",
            std::mem::size_of::<DispatchParams>() as u64,
            wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        );
        let jobs_buf = storage("jobs", jobs_cap * std::mem::size_of::<Job>() as u64);
        let forcing_tex = forcing_texture(dev, (forcing_cap / FORCING_WIDTH as u64) as u32);
        let forcing_view = forcing_tex.create_view(&Default::default());
        // The lanes' states and clocks live on the device only (the bind group holds them).
        let state = storage("lane states", l * LANE_STATE_BYTES);
        let clock = storage("lane clocks", l * CLOCK_BYTES);
        let hits = storage("hits ring", ring_bytes);
        let queue = storage("queue words", (QUEUE_HEAD_WORDS + QUEUE_LANE_WORDS * l) * 4);
        let done = storage("done words", ring as u64 * DONE_WORDS * 4);
        // The start vector, then one tangent per lane; one (sum, count) per lane.
        let tangent = storage("lane tangents", (l + 1) * STATE_BYTES);
        let lnsum = storage("lane ln |v| sums", l * LNSUM_BYTES);
        // A round copies at most one ring's worth of slots after the done words.
        let staging_bytes = ring as u64 * DONE_WORDS * 4 + ring_bytes;
        let staging = [(); 2].map(|()| {
            let usage = wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST;
            plain_buffer(dev, "queue staging", staging_bytes, usage)
        });
        let bind_group = bind_buffers(
            dev,
            &self.layout,
            "queue bind group",
            &[
                (0, &uniform),
                (3, &state),
                (4, &clock),
                (6, &hits),
                (7, &tangent),
                (8, &lnsum),
                (9, &jobs_buf),
                (10, &queue),
                (11, &done),
            ],
            &forcing_view,
        );
        self.bufs = Some(Buffers {
            lanes,
            ring,
            hits_bytes: ring_bytes,
            jobs_cap,
            forcing_cap,
            uniform,
            jobs: jobs_buf,
            forcing: forcing_tex,
            hits,
            queue,
            done,
            tangent,
            staging,
            bind_group,
        });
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
        for r in split_by_forcing(sorted, len, Self::max_texels(ctx)) {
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
            let limits = (Self::max_texels(ctx), self.shape);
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
            self.tangent_pipeline = Some(compute_pipeline(&ctx.device, pl, src, constants));
        }
    }

    /// Texels of the largest forcing texture.
    fn max_texels(ctx: &GpuContext) -> u64 {
        FORCING_WIDTH as u64 * ctx.limits.max_texture_dimension_2d as u64
    }

    /// Upload one queue: job records, forcing tables, zeroed queue and done words.
    fn upload(
        &mut self,
        ctx: &GpuContext,
        numerics: &Numerics,
        jobs: &[PositionJob],
        chain_len: u32,
    ) -> (u32, u32) {
        let chains = jobs.len() as u32 / chain_len;
        let (lanes, ring) = self.lanes_in_flight(ctx, (chains, jobs.len() as u32), numerics);
        let (records, forcing) = lane_records(jobs);
        let data: Vec<Job> = records
            .into_iter()
            .zip(jobs)
            .map(|(lane, j)| Job {
                lane,
                start: j.start.map(|x| x as f32),
            })
            .collect();
        self.ensure_buffers(
            ctx,
            (lanes, ring),
            numerics,
            jobs.len() as u64,
            forcing.len() as u64,
        );
        let b = self.bufs.as_ref().unwrap();
        let q = &ctx.queue;
        q.write_buffer(&b.jobs, 0, bytemuck::cast_slice(&data));
        write_forcing(q, &b.forcing, &forcing);
        let words = QUEUE_HEAD_WORDS + QUEUE_LANE_WORDS * lanes as u64;
        q.write_buffer(&b.queue, 0, &vec![0u8; words as usize * 4]);
        q.write_buffer(
            &b.done,
            0,
            &vec![0u8; (ring as u64 * DONE_WORDS * 4) as usize],
        );
        if numerics.lyapunov {
            // Each point's tangent starts from this (`point_started`), as on the CPU.
            let v0 = crate::integrate::tangent::start_vector::<DIM>().map(|x| x as f32);
            q.write_buffer(&b.tangent, 0, bytemuck::cast_slice(&v0));
        }
        (lanes, ring)
    }

    /// The uniform of a queue's rounds (`limit` set per round).
    fn params(
        numerics: &Numerics,
        (lanes, ring): (u32, u32),
        (points, chain_len): (u32, u32),
        group_lanes: u32,
    ) -> DispatchParams {
        let rule = SettleRule::of(numerics, true);
        DispatchParams {
            lanes,
            steps: MAX_STEPS_PER_DISPATCH,
            period_end: numerics.transient + numerics.record,
            record_from: numerics.transient,
            hit_slots: ring,
            settle_eps: rule.map_or(0.0, |r| r.eps_f32()),
            settle_max_period: if numerics.settles() {
                numerics.max_period
            } else {
                0
            },
            settle_band: rule.map_or(0.0, |r| r.band_f32()),
            points,
            limit: 0,
            chain_len,
            group_lanes,
            _pad: [0; 4],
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
        let points = jobs.len() as u32;
        let (lanes, ring) = self.upload(ctx, numerics, jobs, chain_len);
        let software = ctx.adapter.is_software();
        let mut params = Self::params(
            numerics,
            (lanes, ring),
            (points, chain_len),
            group_lanes(software, lanes),
        );
        let per_dispatch = per_dispatch_slots(lanes);
        let periods = (numerics.transient + numerics.record) as u64;
        let work: u64 = jobs.iter().map(|j| j.n as u64 * periods).sum();
        let mut sizer = RoundSizer::new(per_dispatch, ring, (points, work));
        let mut d = Drain {
            points,
            ring,
            tangent: numerics.lyapunov,
            slot_bytes: slot_bytes(numerics),
            done: vec![None; points as usize],
            known: 0,
            copied: 0,
            drained: 0,
            unseen_work: work,
            unissued_work: work,
            runs: (0..points).map(|_| None).collect(),
            groups: Groups::new(bounds),
        };
        let longest = jobs.iter().map(|j| j.n as u64).max().unwrap_or(0) * periods;
        let mut watchdog = Watchdog::new(longest);
        let mut pending: Option<Round> = None;
        let mut k = 0;
        while d.drained < points {
            stop.check()?;
            params.limit = (d.drained as u64 + ring as u64).min(points as u64) as u32;
            // As many dispatches as the work left can use, within a submission's budget: a
            // round ahead of the reads never issues much more than the work there is.
            let left = d.unseen_work.min(d.unissued_work);
            let work = match d.known < points {
                true => left.div_ceil(per_dispatch).clamp(1, sizer.size()) as u32,
                false => 0,
            };
            d.unissued_work = d.unissued_work.saturating_sub(work as u64 * per_dispatch);
            let round = self.submit_round(ctx, &params, work, k % 2, &mut d);
            if let Some(prev) = pending.replace(round) {
                let (dispatches, known) = (prev.dispatches, d.known);
                self.read_round(ctx, numerics, jobs, prev, &mut d)?;
                d.groups.hand_complete(&mut d.runs, hand)?;
                watchdog.read(dispatches, (d.known, d.drained), points)?;
                sizer.read(dispatches, d.known - known);
            }
            k += 1;
        }
        if let Some(last) = pending {
            self.read_round(ctx, numerics, jobs, last, &mut d)?;
        }
        d.groups.hand_complete(&mut d.runs, hand)
    }

    /// Submit one round: `work` dispatches, the copy of the done words, and the copy of the
    /// slots of the points known complete and not yet copied.
    fn submit_round(
        &mut self,
        ctx: &GpuContext,
        params: &DispatchParams,
        work: u32,
        staging: usize,
        d: &mut Drain,
    ) -> Round {
        let b = self.bufs.as_ref().unwrap();
        ctx.queue
            .write_buffer(&b.uniform, 0, bytemuck::bytes_of(params));
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        if work > 0 {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("rk4 queue"),
                timestamp_writes: None,
            });
            pass.set_pipeline(match d.tangent {
                true => self.tangent_pipeline.as_ref().expect("compiled by `run`"),
                false => &self.pipeline,
            });
            pass.set_bind_group(0, &b.bind_group, &[]);
            for _ in 0..work {
                pass.dispatch_workgroups(params.lanes.div_ceil(params.group_lanes), 1, 1);
            }
        }
        let ring = d.ring;
        let done_bytes = ring as u64 * DONE_WORDS * 4;
        let out = &b.staging[staging];
        enc.copy_buffer_to_buffer(&b.done, 0, out, 0, done_bytes);
        // At most one ring's worth (the slots of points not drained yet), in point order:
        // two pieces where the run wraps.
        let copied = d.copied..d.known.min(d.drained + ring);
        let mut at = done_bytes;
        let mut p = copied.start;
        while p < copied.end {
            let slot = p % ring;
            let n = (copied.end - p).min(ring - slot);
            let bytes = n as u64 * d.slot_bytes;
            enc.copy_buffer_to_buffer(&b.hits, slot as u64 * d.slot_bytes, out, at, bytes);
            (at, p) = (at + bytes, p + n);
        }
        d.copied = copied.end;
        let w = work as u64;
        self.stats.dispatches += w;
        self.stats.lanes += w * params.lanes as u64;
        self.stats.lane_slots += w * per_dispatch_slots(params.lanes);
        self.stats.readback_bytes += at;
        Round {
            idx: ctx.queue.submit([enc.finish()]),
            dispatches: w,
            staging,
            copied,
        }
    }

    /// Read a round's copies: which slots are complete, and the runs of the points it copied
    /// (their slots are then free).
    fn read_round(
        &mut self,
        ctx: &GpuContext,
        numerics: &Numerics,
        jobs: &[PositionJob],
        round: Round,
        d: &mut Drain,
    ) -> anyhow::Result<()> {
        let b = self.bufs.as_ref().unwrap();
        let done_bytes = d.ring as u64 * DONE_WORDS * 4;
        let copied = (round.copied.end - round.copied.start) as u64;
        let total = done_bytes + copied * d.slot_bytes;
        let data = read_mapped(ctx, &b.staging[round.staging], total, Some(round.idx))?;
        let words: &[u32] = bytemuck::cast_slice(&data[range(&(0..done_bytes))]);
        let periods = (numerics.transient + numerics.record) as u64;
        for w in words.chunks_exact(DONE_WORDS as usize) {
            let p = w[0].wrapping_sub(1) as usize;
            if w[0] != 0 && p < d.points as usize && d.done[p].is_none() {
                d.done[p] = Some((w[1], w[2], w[3]));
                d.unseen_work -= jobs[w[3] as usize].n as u64 * periods;
            }
        }
        while d.known < d.points && d.done[d.known as usize].is_some() {
            d.known += 1;
        }
        let slots: &[f32] = bytemuck::cast_slice(&data[range(&(done_bytes..total))]);
        let per = (d.slot_bytes / 4) as usize;
        for (i, p) in round.copied.clone().enumerate() {
            let slot = &slots[i * per..(i + 1) * per];
            let (diverged, settled, job) = d.done[p as usize].expect("copied when complete");
            let j = &jobs[job as usize];
            let run = point_run(numerics, (diverged, settled), slot, j.params.period());
            self.lane_steps += run.periods(numerics) * j.n as u64;
            d.runs[job as usize] = Some(run);
            d.groups.read(job as usize);
        }
        d.drained = d.drained.max(round.copied.end);
        Ok(())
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

/// Bytes of one ring slot: `record` hits and the final state, then with `--lyapunov` the
/// sum of ln |v| and the periods it counts (`SLOT_EXTRA` of the stepping shader).
fn slot_bytes(numerics: &Numerics) -> u64 {
    let extra = if numerics.lyapunov { LNSUM_BYTES } else { 0 };
    (numerics.record as u64 + 1) * STATE_BYTES + extra
}

/// Lane-step slots of one dispatch of `lanes` lanes.
fn per_dispatch_slots(lanes: u32) -> u64 {
    lanes as u64 * MAX_STEPS_PER_DISPATCH as u64
}

/// A point's run from its done words (1 + diverged period, 1 + settled period) and its ring
/// slot (the recorded hits, the final state, then with `--lyapunov` the sum of ln |v| and
/// the periods it counts); `period` is the point's forcing period, for the exponent.
fn point_run(
    numerics: &Numerics,
    (diverged, settled): (u32, u32),
    slot: &[f32],
    period: f64,
) -> PointRun {
    let diverged_at = (diverged != 0).then(|| diverged - 1);
    let recorded = match diverged_at {
        Some(p) => p.saturating_sub(numerics.transient).min(numerics.record),
        None => numerics.record,
    } as usize;
    let state = |i: usize| -> State<f64> { std::array::from_fn(|c| slot[i * DIM + c] as f64) };
    let sums = (numerics.record as usize + 1) * DIM;
    let lyapunov = match slot.get(sums..sums + 2) {
        Some(&[ln, counted]) if numerics.lyapunov && diverged_at.is_none() && counted > 0.0 => {
            Some(ln as f64 / (counted as f64 * period))
        }
        _ => None,
    };
    PointRun {
        hits: (0..recorded).map(state).collect(),
        diverged_at,
        final_state: state(numerics.record as usize),
        lyapunov,
        settled_at: (settled != 0).then(|| settled - 1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_watchdog_waits_out_the_longest_point_and_then_fails() {
        // A point of 3 dispatches' steps: 4 dispatches a point, 8 allowed without progress.
        let mut w = Watchdog::new(3 * MAX_STEPS_PER_DISPATCH as u64);
        assert_eq!(w.longest, 4);
        for _ in 0..8 {
            w.read(1, (0, 0), 10).unwrap();
        }
        // Many dispatches in few rounds are not enough: the reads lag by up to two rounds.
        let mut big = Watchdog::new(3 * MAX_STEPS_PER_DISPATCH as u64);
        for _ in 0..4 {
            big.read(100, (0, 0), 10).unwrap();
        }
        assert!(big.read(100, (0, 0), 10).is_err());
        let err = w.read(1, (0, 0), 10).unwrap_err().to_string();
        assert!(err.contains("no progress in 9 dispatches"), "{err}");
        assert!(err.contains("complete 0 of 10"), "{err}");
    }

    #[test]
    fn progress_resets_the_watchdog() {
        let mut w = Watchdog::new(MAX_STEPS_PER_DISPATCH as u64);
        for i in 0..100 {
            // Every third round a point completes; the count of dispatches never builds up.
            let known = i / 3;
            w.read(1, (known, known), 1000).unwrap();
        }
        // Drained moving alone is progress too.
        for i in 0..10 {
            w.read(5, (50, 40 + i), 1000).unwrap();
        }
    }
}
