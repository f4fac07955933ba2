//! The queue's device memory: the job records (`Job`, twin of `shaders/queue.wgsl`'s), the
//! forcing texture, the lanes' states, the two halves of the lists the points append to
//! (floats in `hits`, words in `done`), the queue words, the staging buffers the rounds copy
//! into, and the uniform of a queue's rounds.

use bytemuck::{Pod, Zeroable};

use crate::engine::gpu::device::GpuContext;
use crate::engine::gpu::kernel::{
    bind_buffers, forcing_texture, lane_records, plain_buffer, storage_buffer, write_forcing,
    DispatchParams, Lane, FORCING_WIDTH,
};
use crate::engine::gpu::kernel::{CLOCK_BYTES, LNSUM_BYTES, STATE_BYTES};
use crate::engine::gpu::queue::sizing::{Lists, LANE_STATE_BYTES, QUEUE_LANE_WORDS};
use crate::engine::run::PositionJob;
use crate::engine::settle::SettleRule;
use crate::model::DIM;
use crate::plan::Numerics;

/// One point of a queue: its lane record and start state. WGSL twin: `Job` in
/// `shaders/queue.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct Job {
    pub lane: Lane,
    pub start: [f32; DIM],
}

/// Words of `queue` before the lanes' (`QUEUE_HEAD` in `shaders/queue.wgsl`): the chain
/// counter, one unused, each half's two append counters (hits, completion records), two
/// unused.
pub(super) const QUEUE_HEAD_WORDS: u64 = 8;

/// The byte of `queue` where half `half`'s two append counters start.
pub(super) fn counters_at(half: usize) -> u64 {
    (2 + 2 * half as u64) * 4
}

/// What a set of buffers holds: lanes in flight, the bytes of one half of each list (floats,
/// words), jobs, and forcing entries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Capacity {
    pub lanes: u32,
    pub half_floats: u64,
    pub half_words: u64,
    pub jobs: u64,
    pub forcing: u64,
}

impl Capacity {
    /// Does this hold `want`?
    fn holds(&self, want: &Capacity) -> bool {
        self.lanes >= want.lanes
            && self.half_floats >= want.half_floats
            && self.half_words >= want.half_words
            && self.jobs >= want.jobs
            && self.forcing >= want.forcing
    }

    /// Room for both.
    fn max(self, o: Capacity) -> Capacity {
        Capacity {
            lanes: self.lanes.max(o.lanes),
            half_floats: self.half_floats.max(o.half_floats),
            half_words: self.half_words.max(o.half_words),
            jobs: self.jobs.max(o.jobs),
            forcing: self.forcing.max(o.forcing),
        }
    }
}

/// The queue's device buffers, grown to the largest queue run so far and reused.
pub(super) struct Buffers {
    cap: Capacity,
    pub(super) uniform: wgpu::Buffer,
    pub(super) jobs: wgpu::Buffer,
    pub(super) forcing: wgpu::Texture,
    pub(super) hits: wgpu::Buffer,
    pub(super) queue: wgpu::Buffer,
    pub(super) done: wgpu::Buffer,
    /// `--lyapunov`'s: the start vector then each lane's tangent
    /// (`shaders/queue_tangent.wgsl`; the lanes' sums of ln |v| only in the bind group).
    pub(super) tangent: wgpu::Buffer,
    /// Per half: a round's counters, then the used parts of the lists it copies.
    pub(super) staging: [wgpu::Buffer; 2],
    pub(super) bind_group: wgpu::BindGroup,
}

impl Buffers {
    /// New buffers of `cap`, bound for the kernel's `layout`.
    fn new(ctx: &GpuContext, layout: &wgpu::BindGroupLayout, cap: Capacity) -> Buffers {
        let dev = &ctx.device;
        let storage = |label, size: u64| storage_buffer(dev, label, size);
        let l = cap.lanes as u64;
        let uniform = plain_buffer(
            dev,
            "queue params",
            std::mem::size_of::<DispatchParams>() as u64,
            wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        );
        let jobs_buf = storage("jobs", cap.jobs * std::mem::size_of::<Job>() as u64);
        let forcing_tex = forcing_texture(dev, (cap.forcing / FORCING_WIDTH as u64) as u32);
        let forcing_view = forcing_tex.create_view(&Default::default());
        // The lanes' states and clocks live on the device only (the bind group holds them).
        let state = storage("lane states", l * LANE_STATE_BYTES);
        let clock = storage("lane clocks", l * CLOCK_BYTES);
        // Both halves of the lists: hits' and completion records' floats, then their words.
        let hits = storage("list floats", 2 * cap.half_floats);
        let queue = storage("queue words", (QUEUE_HEAD_WORDS + QUEUE_LANE_WORDS * l) * 4);
        let done = storage("list words", 2 * cap.half_words);
        // The start vector, then one tangent per lane; one (sum, count) per lane.
        let tangent = storage("lane tangents", (l + 1) * STATE_BYTES);
        let lnsum = storage("lane ln |v| sums", l * LNSUM_BYTES);
        // A round copies its half's two counters (16 bytes kept for the map's alignment),
        // then at most a whole half of each list.
        let staging_bytes = 16 + cap.half_floats + cap.half_words;
        let staging = [(); 2].map(|()| {
            let usage = wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST;
            plain_buffer(dev, "queue staging", staging_bytes, usage)
        });
        let bind_group = bind_buffers(
            dev,
            layout,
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
        Buffers {
            cap,
            uniform,
            jobs: jobs_buf,
            forcing: forcing_tex,
            hits,
            queue,
            done,
            tangent,
            staging,
            bind_group,
        }
    }

    /// `bufs` where they hold `want`, else new ones with room for both.
    fn ensure(
        bufs: &mut Option<Buffers>,
        (ctx, layout): (&GpuContext, &wgpu::BindGroupLayout),
        want: Capacity,
    ) {
        if bufs.as_ref().is_some_and(|b| b.cap.holds(&want)) {
            return;
        }
        let cap = bufs.as_ref().map_or(want, |b| b.cap.max(want));
        *bufs = Some(Buffers::new(ctx, layout, cap));
    }
}

/// Upload one queue of `lanes` lanes and `lists` into `bufs` (grown where they are too
/// small): job records, forcing tables, zeroed queue words (the lists need no clearing:
/// only what a round's counters count is read).
pub(super) fn upload<'a>(
    bufs: &'a mut Option<Buffers>,
    (ctx, layout): (&GpuContext, &wgpu::BindGroupLayout),
    (lanes, lists): (u32, Lists),
    numerics: &Numerics,
    jobs: &[PositionJob],
) -> &'a Buffers {
    let (records, forcing) = lane_records(jobs);
    let data: Vec<Job> = records
        .into_iter()
        .zip(jobs)
        .map(|(lane, j)| Job {
            lane,
            start: j.start.map(|x| x as f32),
        })
        .collect();
    let (half_floats, half_words) = lists.half_bytes(numerics);
    let want = Capacity {
        lanes,
        half_floats,
        half_words,
        jobs: jobs.len() as u64,
        forcing: forcing.len() as u64,
    };
    Buffers::ensure(bufs, (ctx, layout), want);
    let b = bufs.as_ref().expect("ensured");
    let q = &ctx.queue;
    q.write_buffer(&b.jobs, 0, bytemuck::cast_slice(&data));
    write_forcing(q, &b.forcing, &forcing);
    let words = QUEUE_HEAD_WORDS + QUEUE_LANE_WORDS * lanes as u64;
    q.write_buffer(&b.queue, 0, &vec![0u8; words as usize * 4]);
    if numerics.lyapunov {
        // Each point's tangent starts from this (`point_started`), as on the CPU.
        let v0 = crate::integrate::tangent::start_vector::<DIM>().map(|x| x as f32);
        q.write_buffer(&b.tangent, 0, bytemuck::cast_slice(&v0));
    }
    b
}

/// The uniform of a queue's rounds (`half` set per round).
pub(super) fn params(
    numerics: &Numerics,
    (lanes, lists): (u32, Lists),
    (points, chain_len): (u32, u32),
    (group_lanes, steps): (u32, u32),
) -> DispatchParams {
    let rule = SettleRule::of(numerics, true);
    DispatchParams {
        lanes,
        steps,
        period_end: numerics.transient + numerics.record,
        record_from: numerics.transient,
        hit_cap: lists.hits,
        settle_eps: rule.map_or(0.0, |r| r.eps_f32()),
        settle_max_period: if numerics.settles() {
            numerics.max_period
        } else {
            0
        },
        settle_band: rule.map_or(0.0, |r| r.band_f32()),
        points,
        done_cap: lists.done,
        chain_len,
        group_lanes,
        half: 0,
        _pad: [0; 3],
    }
}
