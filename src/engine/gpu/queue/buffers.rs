//! The queue's device memory: the job records (`Job`, twin of `shaders/queue.wgsl`'s), the
//! forcing texture, the lanes' states, the ring of finished points' hits, the queue and done
//! words, the staging buffers the rounds copy into, and the uniform of a queue's rounds.

use bytemuck::{Pod, Zeroable};

use crate::engine::gpu::device::GpuContext;
use crate::engine::gpu::kernel::{
    bind_buffers, forcing_texture, lane_records, plain_buffer, storage_buffer, write_forcing,
    DispatchParams, Lane, FORCING_WIDTH,
};
use crate::engine::gpu::kernel::{CLOCK_BYTES, LNSUM_BYTES, STATE_BYTES};
use crate::engine::gpu::queue::sizing::{slot_bytes, DONE_WORDS, LANE_STATE_BYTES};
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

/// Words of `queue`: the two counters (chains, sequence numbers) and two unused, then four
/// per lane in flight.
pub(super) const QUEUE_HEAD_WORDS: u64 = 4;
pub(super) const QUEUE_LANE_WORDS: u64 = 4;

/// What a set of buffers holds: lanes in flight, ring slots (done words) and bytes of the
/// hits ring, jobs, and forcing entries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Capacity {
    pub lanes: u32,
    pub ring: u32,
    pub hits_bytes: u64,
    pub jobs: u64,
    pub forcing: u64,
}

impl Capacity {
    /// Does this hold `want`?
    fn holds(&self, want: &Capacity) -> bool {
        self.lanes >= want.lanes
            && self.ring >= want.ring
            && self.hits_bytes >= want.hits_bytes
            && self.jobs >= want.jobs
            && self.forcing >= want.forcing
    }

    /// Room for both.
    fn max(self, o: Capacity) -> Capacity {
        Capacity {
            lanes: self.lanes.max(o.lanes),
            ring: self.ring.max(o.ring),
            hits_bytes: self.hits_bytes.max(o.hits_bytes),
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
    /// Per round in turn: the done words, then the copied slots.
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
        let hits = storage("hits ring", cap.hits_bytes);
        let queue = storage("queue words", (QUEUE_HEAD_WORDS + QUEUE_LANE_WORDS * l) * 4);
        let done = storage("done words", cap.ring as u64 * DONE_WORDS * 4);
        // The start vector, then one tangent per lane; one (sum, count) per lane.
        let tangent = storage("lane tangents", (l + 1) * STATE_BYTES);
        let lnsum = storage("lane ln |v| sums", l * LNSUM_BYTES);
        // A round copies at most one ring's worth of slots after the done words.
        let staging_bytes = cap.ring as u64 * DONE_WORDS * 4 + cap.hits_bytes;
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

/// Upload one queue of `(lanes, ring)` into `bufs` (grown where they are too small): job
/// records, forcing tables, zeroed queue and done words.
pub(super) fn upload<'a>(
    bufs: &'a mut Option<Buffers>,
    (ctx, layout): (&GpuContext, &wgpu::BindGroupLayout),
    (lanes, ring): (u32, u32),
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
    let want = Capacity {
        lanes,
        ring,
        hits_bytes: ring as u64 * slot_bytes(numerics),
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
    b
}

/// The uniform of a queue's rounds (`limit` set per round).
pub(super) fn params(
    numerics: &Numerics,
    (lanes, ring): (u32, u32),
    (points, chain_len): (u32, u32),
    (group_lanes, steps): (u32, u32),
) -> DispatchParams {
    let rule = SettleRule::of(numerics, true);
    DispatchParams {
        lanes,
        steps,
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
