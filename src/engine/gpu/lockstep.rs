//! Host side of the lockstep RK4 kernel (`shaders/rk4.wgsl`): buffers, buckets, dispatches
//! and readback.
//!
//! A call to [`Lockstep::run`] covers whole continuation chains. For each position along the
//! chains (one position when starting fresh) the points are sorted by their steps per period
//! N and cut into **buckets** whose N lie within [`BUCKET_SPREAD`] of each other, so a lane
//! never waits for much more work than its own. A bucket runs as:
//!
//! 1. upload per-lane parameters ([`Lane`]), the forcing tables of the bucket's N values,
//!    start states, zeroed clocks and status;
//! 2. the transient: dispatches of at most [`MAX_STEPS_PER_DISPATCH`] steps, all in one
//!    submission with no readback;
//! 3. the recorded periods in chunks of `slots` periods: each chunk's dispatches, then a copy
//!    of the chunk's hits (and the status words) to a staging buffer, one wait, one read
//!    ([`ChunkLayout`]);
//! 4. the final states, clocks, status and Lyapunov sums ([`FinalLayout`]).
//!
//! Only section hits and final states cross to the host, never the trajectory. Buffer sizes
//! come from the device's limits (`max_storage_buffer_binding_size`, `max_buffer_size`,
//! `max_compute_workgroups_per_dimension`), not from assumptions.

use std::sync::mpsc;

use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

use super::device::GpuContext;
use super::schedule::{
    DispatchStats, BUCKET_SPREAD, CLOCK_BYTES, HIT_BYTES, LNSUM_BYTES, MAX_SLOTS,
    MAX_STEPS_PER_DISPATCH, STATE_BYTES, STATUS_BYTES,
};
use crate::engine::run::{group_by_n, run_by_position, PositionJob, Stop};
use crate::engine::settle::SettleRule;
use crate::engine::PointRun;
use crate::integrate::rk4::ForcingTable;
use crate::model::{Coeffs, State, DIM};
use crate::plan::{Numerics, Plan, Tile};

/// The full WGSL source of the stepping kernel (model + kernel).
pub const SHADER_SOURCE: &str = concat!(
    include_str!("../../../shaders/model.wgsl"),
    "\n",
    include_str!("../../../shaders/rk4.wgsl")
);

/// The tangent kernel (`--lyapunov`): model + stepping kernel + `shaders/tangent.wgsl`.
pub const TANGENT_SHADER_SOURCE: &str = concat!(
    include_str!("../../../shaders/model.wgsl"),
    "\n",
    include_str!("../../../shaders/rk4.wgsl"),
    "\n",
    include_str!("../../../shaders/tangent.wgsl")
);

/// Invocations per workgroup of every kernel (`@workgroup_size(64)` in the shaders).
pub(super) const WORKGROUP: u32 = 64;

/// Per-lane parameters. WGSL twin: `Lane` in `shaders/rk4.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct Lane {
    pub c: Coeffs<f32>,
    /// h = T / N.
    pub h: f32,
    /// N, steps per forcing period.
    pub n: u32,
    /// Offset of this lane's forcing table (2N + 1 entries) in the forcing buffer.
    pub table: u32,
    pub _pad: u32,
}

/// Uniform of one dispatch stream. WGSL twin: `DispatchParams` in `shaders/rk4.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct DispatchParams {
    pub lanes: u32,
    pub steps: u32,
    pub period_end: u32,
    pub record_from: u32,
    pub hit_base: u32,
    pub hit_slots: u32,
    /// Early exit's tolerance ([`crate::engine::settle::SettleRule::eps_f32`]).
    pub settle_eps: f32,
    /// Early exit's max period; 0 turns it off.
    pub settle_max_period: u32,
    /// Early exit's rounding floor and bound on the error left.
    pub settle_floor: f32,
    pub settle_rem: f32,
    /// The queue kernel's (`queue.wgsl`): points of the run. Unused by the lockstep one.
    pub points: u32,
    /// The queue kernel's: the first sequence number whose ring slot is not free yet.
    pub limit: u32,
    /// The queue kernel's: positions of a chain (1 when starting fresh), and live lanes per
    /// workgroup.
    pub chain_len: u32,
    pub group_lanes: u32,
    pub _pad: [u32; 2],
}

struct Buffers {
    lanes_cap: u32,
    slots: u32,
    forcing_cap: u64,
    uniform: wgpu::Buffer,
    lanes: wgpu::Buffer,
    forcing: wgpu::Buffer,
    state: wgpu::Buffer,
    clock: wgpu::Buffer,
    status: wgpu::Buffer,
    hits: wgpu::Buffer,
    staging: wgpu::Buffer,
    /// Two small read buffers for the clocks and status after a transient piece, used in
    /// turn so one can be read while the next piece runs.
    probes: [wgpu::Buffer; 2],
    tangent: wgpu::Buffer,
    lnsum: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
}

/// Early exit's per-lane vec4 after the reference hits (x: the last return's distance).
const SETTLE_AUX_BYTES: u64 = 16;
const TANGENT_BYTES: u64 = DIM as u64 * 4; // two vec4<f32>

/// Copies a submission ends with (into the staging buffer, for a read).
type Readback<'a> = dyn Fn(&mut wgpu::CommandEncoder, &Buffers) + 'a;

/// One bucket on the device: its lanes, largest N and hit slots per readback chunk.
struct Bucket {
    lanes: u32,
    n_max: u32,
    slots: u32,
}

/// Where a chunk read's parts lie in the staging buffer: the chunk's hits, then the
/// status words.
struct ChunkLayout {
    hits: std::ops::Range<u64>,
    status: std::ops::Range<u64>,
}

impl ChunkLayout {
    fn new(lanes: u32, periods: u32) -> Self {
        let l = lanes as u64;
        let hits = 0..periods as u64 * l * HIT_BYTES;
        let status = hits.end..hits.end + l * STATUS_BYTES;
        ChunkLayout { hits, status }
    }

    fn total(&self) -> u64 {
        self.status.end
    }

    /// The largest chunk read for `lanes` lanes and `slots` slots.
    fn max_bytes(lanes: u64, slots: u32) -> u64 {
        lanes * slots as u64 * HIT_BYTES + lanes * STATUS_BYTES
    }
}

/// Where the final read's parts lie in the staging buffer: states, clocks, status, then
/// the Lyapunov sums (every offset a multiple of 4, as buffer copies need).
struct FinalLayout {
    state: std::ops::Range<u64>,
    clock: std::ops::Range<u64>,
    status: std::ops::Range<u64>,
    lnsum: std::ops::Range<u64>,
}

impl FinalLayout {
    fn new(lanes: u32) -> Self {
        let l = lanes as u64;
        let state = 0..l * STATE_BYTES;
        let clock = state.end..state.end + l * CLOCK_BYTES;
        let status = clock.end..clock.end + l * STATUS_BYTES;
        let lnsum = status.end..status.end + l * LNSUM_BYTES;
        FinalLayout {
            state,
            clock,
            status,
            lnsum,
        }
    }

    fn total(&self) -> u64 {
        self.lnsum.end
    }
}

/// Cut whole chains of `len` jobs into runs whose distinct forcing tables (2N + 1 entries
/// each) hold at most `max_entries` entries together (a chain's own tables always fit:
/// `plan` bounds N and the tile's length). Jobs in any order: the lockstep engine's are
/// N-sorted points (`len` 1), the queue's whole chains.
pub(super) fn split_by_forcing(
    jobs: &[PositionJob],
    len: usize,
    max_entries: u64,
) -> Vec<std::ops::Range<usize>> {
    let entries_of = |n: &u32| 2 * *n as u64 + 1;
    let mut out = Vec::new();
    let (mut start, mut entries) = (0, 0u64);
    let mut tables = std::collections::HashSet::new();
    for (c, chain) in jobs.chunks(len).enumerate() {
        let ns: std::collections::HashSet<u32> = chain.iter().map(|j| j.n).collect();
        let mut more: u64 = ns.difference(&tables).map(entries_of).sum();
        if entries + more > max_entries && c * len > start {
            out.push(start..c * len);
            (start, entries) = (c * len, 0);
            tables.clear();
            more = ns.iter().map(entries_of).sum();
        }
        entries += more;
        tables.extend(ns);
    }
    if start < jobs.len() {
        out.push(start..jobs.len());
    }
    out
}

/// Each job's [`Lane`] record, and the forcing tables they index: one per distinct N
/// (2N + 1 entries), concatenated.
pub(super) fn lane_records(jobs: &[PositionJob]) -> (Vec<Lane>, Vec<[f32; 2]>) {
    // N -> offset; jobs in any order (the queue's chains run through many N).
    let mut tables: std::collections::HashMap<u32, u32> = std::collections::HashMap::new();
    let mut forcing: Vec<[f32; 2]> = Vec::new();
    let mut lanes = Vec::with_capacity(jobs.len());
    for j in jobs {
        let offset = *tables.entry(j.n).or_insert_with(|| {
            let off = forcing.len() as u32;
            let table = ForcingTable::<f32>::new(j.n);
            forcing.extend(table.cos_sin.iter().map(|&(c, s)| [c, s]));
            off
        });
        lanes.push(Lane {
            c: Coeffs::<f32>::new(&j.params),
            h: (j.params.period() / j.n as f64) as f32,
            n: j.n,
            table: offset,
            _pad: 0,
        });
    }
    (lanes, forcing)
}

/// Map the first `bytes` of a read buffer, copy them out, unmap. Waits for submission
/// `until` (the last one writing the buffer), or with `None` for all work on the device.
pub(super) fn read_mapped(
    ctx: &GpuContext,
    buffer: &wgpu::Buffer,
    bytes: u64,
    until: Option<wgpu::SubmissionIndex>,
) -> anyhow::Result<Vec<u8>> {
    let slice = buffer.slice(..bytes);
    let (tx, rx) = mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    let wait = match until {
        Some(idx) => wgpu::PollType::Wait {
            submission_index: Some(idx),
            timeout: None,
        },
        None => wgpu::PollType::wait_indefinitely(),
    };
    ctx.device
        .poll(wait)
        .map_err(|e| anyhow::anyhow!("waiting for the GPU: {e}"))?;
    rx.recv()?
        .map_err(|e| anyhow::anyhow!("mapping the staging buffer: {e}"))?;
    let data = slice
        .get_mapped_range()
        .map_err(|e| anyhow::anyhow!("reading the staging buffer: {e:?}"))?
        .to_vec();
    buffer.unmap();
    Ok(data)
}

/// A byte range as a slice index.
pub(super) fn range(r: &std::ops::Range<u64>) -> std::ops::Range<usize> {
    r.start as usize..r.end as usize
}

/// The compiled kernel on a device, and reusable buffers.
pub struct Lockstep {
    pub ctx: GpuContext,
    layout: wgpu::BindGroupLayout,
    pipeline: wgpu::ComputePipeline,
    tangent_pipeline: wgpu::ComputePipeline,
    bufs: Option<Buffers>,
    /// Lane-steps executed by the last [`Lockstep::run`].
    pub lane_steps: u64,
    /// Checked before every submission: a set flag gives up the tile.
    pub stop: Stop,
    /// What the last [`Lockstep::run`] issued.
    pub stats: std::cell::Cell<DispatchStats>,
}

fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// A kernel's bind group: each buffer at its binding.
pub(super) fn bind_buffers(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    label: &str,
    buffers: &[(u32, &wgpu::Buffer)],
) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry> = buffers
        .iter()
        .map(|&(binding, b)| wgpu::BindGroupEntry {
            binding,
            resource: b.as_entire_binding(),
        })
        .collect();
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout,
        entries: &entries,
    })
}

/// The bind group layout of a kernel (its uniform at binding 0, then storage buffers given
/// as (binding, read-only)) and the pipeline layout of that one group.
pub(super) fn layouts(
    device: &wgpu::Device,
    label: &str,
    storage: &[(u32, bool)],
) -> (wgpu::BindGroupLayout, wgpu::PipelineLayout) {
    let mut entries = vec![wgpu::BindGroupLayoutEntry {
        binding: 0,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }];
    entries.extend(storage.iter().map(|&(b, ro)| storage_entry(b, ro)));
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries: &entries,
    });
    let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    (layout, pl)
}

/// A storage buffer of at least `size` bytes that copies can fill and read.
pub(super) fn storage_buffer(device: &wgpu::Device, label: &str, size: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size.max(16),
        usage: wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_DST
            | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    })
}

/// Compile `source` and build the pipeline of its entry point `entry` on layout `layout`.
pub(super) fn compute_pipeline(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    source: &str,
    entry: &str,
) -> wgpu::ComputePipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(entry),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(entry),
        layout: Some(layout),
        module: &module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    })
}

impl Lockstep {
    /// Compile the shaders and build the pipelines (once per engine).
    pub fn new(ctx: GpuContext) -> Self {
        let storage: Vec<(u32, bool)> = (1..=8).map(|b| (b, b <= 2)).collect();
        let (layout, pl) = layouts(&ctx.device, "rk4", &storage);
        let pipeline = compute_pipeline(&ctx.device, &pl, SHADER_SOURCE, "rk4_lockstep");
        let tangent_pipeline =
            compute_pipeline(&ctx.device, &pl, TANGENT_SHADER_SOURCE, "rk4_tangent");
        Lockstep {
            ctx,
            layout,
            pipeline,
            tangent_pipeline,
            bufs: None,
            lane_steps: 0,
            stop: Stop::default(),
            stats: Default::default(),
        }
    }

    /// Largest binding the device allows, in bytes.
    fn max_binding(&self) -> u64 {
        self.ctx
            .limits
            .max_storage_buffer_binding_size
            .min(self.ctx.limits.max_buffer_size)
    }

    /// Most lanes one bucket may hold on this device.
    pub fn max_lanes(&self) -> u32 {
        let by_dispatch =
            self.ctx.limits.max_compute_workgroups_per_dimension as u64 * WORKGROUP as u64;
        let by_memory = self.max_binding() / std::mem::size_of::<Lane>() as u64;
        by_dispatch.min(by_memory).min(u32::MAX as u64) as u32
    }

    fn ensure_buffers(&mut self, lanes: u32, record: u32, forcing_entries: u64) {
        let hit_bytes_per_slot = lanes as u64 * HIT_BYTES;
        let slots = (self.max_binding() / hit_bytes_per_slot)
            .min(MAX_SLOTS as u64)
            .min(record as u64)
            .max(1) as u32;
        if let Some(b) = &self.bufs {
            if b.lanes_cap >= lanes && b.slots >= slots && b.forcing_cap >= forcing_entries {
                return;
            }
        }
        let dev = &self.ctx.device;
        let lanes_cap = lanes.max(self.bufs.as_ref().map_or(0, |b| b.lanes_cap));
        let forcing_cap = forcing_entries.max(self.bufs.as_ref().map_or(0, |b| b.forcing_cap));
        let slots = (self.max_binding() / (lanes_cap as u64 * HIT_BYTES))
            .min(MAX_SLOTS as u64)
            .min(record.max(slots) as u64)
            .max(1) as u32;
        let storage = |label, size: u64| storage_buffer(dev, label, size);
        let l = lanes_cap as u64;
        let uniform = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("dispatch params"),
            contents: bytemuck::bytes_of(&DispatchParams::zeroed()),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let lanes_buf = storage("lanes", l * std::mem::size_of::<Lane>() as u64);
        let forcing = storage("forcing", forcing_cap * 8); // vec2<f32> per entry
        let state = storage("state", 3 * l * STATE_BYTES + l * SETTLE_AUX_BYTES);
        let clock = storage("clock", l * CLOCK_BYTES);
        let status = storage("status", l * STATUS_BYTES);
        let hits = storage("hits", l * slots as u64 * HIT_BYTES);
        let tangent = storage("tangent", l * TANGENT_BYTES);
        let lnsum = storage("lnsum", l * LNSUM_BYTES);
        // Staging holds either a chunk read or the final read.
        let staging_size =
            ChunkLayout::max_bytes(l, slots).max(FinalLayout::new(lanes_cap).total());
        let staging = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("staging"),
            size: staging_size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let probe = || {
            dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some("probe"),
                size: l * (CLOCK_BYTES + STATUS_BYTES),
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let probes = [probe(), probe()];
        // In the order the shaders declare them: rk4.wgsl's bindings 0..=6, tangent.wgsl's 7
        // and 8.
        let all = [
            &uniform, &lanes_buf, &forcing, &state, &clock, &status, &hits, &tangent, &lnsum,
        ];
        let numbered: Vec<(u32, &wgpu::Buffer)> = (0..).zip(all).collect();
        let bind_group = bind_buffers(dev, &self.layout, "rk4 bind group", &numbered);
        self.bufs = Some(Buffers {
            lanes_cap,
            slots,
            forcing_cap,
            uniform,
            lanes: lanes_buf,
            forcing,
            state,
            clock,
            status,
            hits,
            staging,
            probes,
            tangent,
            lnsum,
            bind_group,
        });
    }

    /// Encode `dispatches` dispatches of the kernel (the tangent one with `--lyapunov`).
    fn encode_steps(
        &self,
        enc: &mut wgpu::CommandEncoder,
        lanes: u32,
        dispatches: u32,
        tangent: bool,
    ) {
        let b = self.bufs.as_ref().unwrap();
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("rk4 steps"),
            timestamp_writes: None,
        });
        pass.set_pipeline(if tangent {
            &self.tangent_pipeline
        } else {
            &self.pipeline
        });
        pass.set_bind_group(0, &b.bind_group, &[]);
        for _ in 0..dispatches {
            pass.dispatch_workgroups(lanes.div_ceil(WORKGROUP), 1, 1);
        }
    }

    /// Map the first `bytes` of the staging buffer, copy them out, unmap.
    fn read_staging(&self, bytes: u64) -> anyhow::Result<Vec<u8>> {
        self.read_buffer(&self.bufs.as_ref().unwrap().staging, bytes)
    }

    /// Map the first `bytes` of a read buffer, copy them out, unmap.
    fn read_buffer(&self, buffer: &wgpu::Buffer, bytes: u64) -> anyhow::Result<Vec<u8>> {
        let mut st = self.stats.get();
        st.readback_bytes += bytes;
        self.stats.set(st);
        read_mapped(&self.ctx, buffer, bytes, None)
    }

    /// Integrate one bucket of jobs (N values within [`BUCKET_SPREAD`]): upload, the
    /// transient, the recorded periods chunk by chunk, the final read.
    fn run_bucket(
        &mut self,
        numerics: &Numerics,
        jobs: &[PositionJob],
    ) -> anyhow::Result<Vec<PointRun>> {
        let bucket = self.upload(numerics, jobs);
        let piece = self.piece_periods(&bucket);
        // The transient in pieces, one queued ahead of the one waited for: the device always
        // has work, and the stop flag is seen within two pieces. With early exit each piece
        // ends with a copy of the clocks; once every lane has settled (or diverged) the rest
        // of the transient is not submitted.
        let early = numerics.settles();
        let mut pending: Option<(wgpu::SubmissionIndex, usize)> = None;
        let (mut p, mut k) = (0, 0);
        while p < numerics.transient {
            self.stop.check()?;
            let e = (p + piece).min(numerics.transient);
            let probe = k % 2;
            let copy = |enc: &mut wgpu::CommandEncoder, b: &Buffers| {
                let l = bucket.lanes as u64;
                let probe = &b.probes[probe];
                enc.copy_buffer_to_buffer(&b.clock, 0, probe, 0, l * CLOCK_BYTES);
                enc.copy_buffer_to_buffer(&b.status, 0, probe, l * CLOCK_BYTES, l * STATUS_BYTES);
            };
            let copy: Option<&Readback<'_>> = if early { Some(&copy) } else { None };
            let idx = self.submit_steps(&bucket, numerics, p, e, 0, copy);
            if let Some((prev, probe)) = pending.replace((idx, probe)) {
                self.wait(prev)?;
                if early && self.transient_done(probe, bucket.lanes, numerics.transient)? {
                    break;
                }
            }
            (p, k) = (e, k + 1);
        }
        let total = numerics.transient + numerics.record;
        let mut hits: Vec<Vec<State<f64>>> = (0..jobs.len())
            .map(|_| Vec::with_capacity(numerics.record as usize))
            .collect();
        let mut p0 = numerics.transient;
        while p0 < total {
            self.stop.check()?;
            let p1 = (p0 + bucket.slots.min(piece)).min(total);
            self.run_chunk(&bucket, numerics, p0, p1, &mut hits)?;
            p0 = p1;
        }
        self.read_final(&bucket, numerics, jobs, hits)
    }

    /// Periods of one submission ([`super::schedule::piece_periods`]).
    fn piece_periods(&self, bucket: &Bucket) -> u32 {
        super::schedule::piece_periods(bucket.lanes, bucket.n_max)
    }

    /// Has every lane of the bucket finished its transient (settled) or diverged, by the
    /// clocks in probe buffer `probe`?
    fn transient_done(&self, probe: usize, lanes: u32, transient: u32) -> anyhow::Result<bool> {
        let l = lanes as u64;
        let bytes = l * (CLOCK_BYTES + STATUS_BYTES);
        let data = self.read_buffer(&self.bufs.as_ref().unwrap().probes[probe], bytes)?;
        let clock: &[u32] = bytemuck::cast_slice(&data[..(l * CLOCK_BYTES) as usize]);
        let status: &[u32] = bytemuck::cast_slice(&data[(l * CLOCK_BYTES) as usize..]);
        Ok((0..lanes as usize).all(|i| status[i] != 0 || clock[4 * i + 1] >= transient))
    }

    /// Block until submission `idx` has run.
    fn wait(&self, idx: wgpu::SubmissionIndex) -> anyhow::Result<()> {
        self.ctx
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(idx),
                timeout: None,
            })
            .map_err(|e| anyhow::anyhow!("waiting for the GPU: {e}"))?;
        Ok(())
    }

    /// Upload a bucket: per-lane parameters, one forcing table per distinct N (concatenated),
    /// start states, zeroed clocks and status, and the tangents with `--lyapunov`.
    fn upload(&mut self, numerics: &Numerics, jobs: &[PositionJob]) -> Bucket {
        let lanes = jobs.len() as u32;
        let (lane_data, forcing) = lane_records(jobs);
        let n_max = jobs.iter().map(|j| j.n).max().unwrap_or(1);
        self.ensure_buffers(lanes, numerics.record, forcing.len() as u64);
        let b = self.bufs.as_ref().unwrap();
        let q = &self.ctx.queue;
        let l = lanes as u64;
        q.write_buffer(&b.lanes, 0, bytemuck::cast_slice(&lane_data));
        q.write_buffer(&b.forcing, 0, bytemuck::cast_slice(&forcing));
        let states: Vec<f32> = jobs
            .iter()
            .flat_map(|j| j.start.iter().map(|&x| x as f32))
            .collect();
        q.write_buffer(&b.state, 0, bytemuck::cast_slice(&states));
        // Early exit's first reference hits are the start states; no return distance yet.
        q.write_buffer(&b.state, l * STATE_BYTES, bytemuck::cast_slice(&states));
        let aux = vec![0u8; (l * SETTLE_AUX_BYTES) as usize];
        q.write_buffer(&b.state, 2 * l * STATE_BYTES, &aux);
        // The drift test's span start (set before it is read; the start states for
        // determinism).
        let spans = 2 * l * STATE_BYTES + l * SETTLE_AUX_BYTES;
        q.write_buffer(&b.state, spans, bytemuck::cast_slice(&states));
        q.write_buffer(&b.clock, 0, &vec![0u8; (l * CLOCK_BYTES) as usize]);
        q.write_buffer(&b.status, 0, &vec![0u8; (l * STATUS_BYTES) as usize]);
        if numerics.lyapunov {
            let v0 = crate::integrate::tangent::start_vector::<DIM>();
            let t: Vec<f32> = (0..lanes).flat_map(|_| v0.map(|x| x as f32)).collect();
            q.write_buffer(&b.tangent, 0, bytemuck::cast_slice(&t));
            q.write_buffer(&b.lnsum, 0, &vec![0u8; (l * LNSUM_BYTES) as usize]);
        }
        Bucket {
            lanes,
            n_max,
            slots: b.slots,
        }
    }

    /// Submit the dispatches that take every lane of the bucket from period `from` to
    /// `period_end`, hits from `hit_base` on; then `readback`'s copies, if any.
    fn submit_steps(
        &self,
        bucket: &Bucket,
        numerics: &Numerics,
        from: u32,
        period_end: u32,
        hit_base: u32,
        readback: Option<&Readback<'_>>,
    ) -> wgpu::SubmissionIndex {
        let b = self.bufs.as_ref().unwrap();
        let rule = SettleRule::of(numerics, true);
        let params = DispatchParams {
            lanes: bucket.lanes,
            steps: MAX_STEPS_PER_DISPATCH,
            period_end,
            record_from: numerics.transient,
            hit_base,
            hit_slots: if readback.is_some() && from >= numerics.transient {
                bucket.slots
            } else {
                0
            },
            settle_eps: rule.map_or(0.0, |r| r.eps_f32()),
            settle_floor: rule.map_or(0.0, |r| r.floor as f32),
            settle_rem: rule.map_or(0.0, |r| r.rem as f32),
            points: 0,
            limit: 0,
            chain_len: 1,
            group_lanes: WORKGROUP,
            _pad: [0; 2],
            settle_max_period: if numerics.settles() {
                numerics.max_period
            } else {
                0
            },
        };
        let q = &self.ctx.queue;
        q.write_buffer(&b.uniform, 0, bytemuck::bytes_of(&params));
        let sub = super::schedule::submission(bucket.lanes, bucket.n_max, period_end - from);
        let dispatches = sub.dispatches as u32;
        let mut st = self.stats.get();
        st.dispatches += sub.dispatches;
        st.lanes += sub.lanes;
        st.lane_slots += sub.lane_slots;
        self.stats.set(st);
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        self.encode_steps(&mut enc, bucket.lanes, dispatches, numerics.lyapunov);
        if let Some(copy) = readback {
            copy(&mut enc, b);
        }
        q.submit([enc.finish()])
    }

    /// Run recorded periods `p0..p1` (one readback chunk) and append each lane's hits.
    fn run_chunk(
        &self,
        bucket: &Bucket,
        numerics: &Numerics,
        p0: u32,
        p1: u32,
        hits: &mut [Vec<State<f64>>],
    ) -> anyhow::Result<()> {
        let layout = ChunkLayout::new(bucket.lanes, p1 - p0);
        let copy = |enc: &mut wgpu::CommandEncoder, b: &Buffers| {
            enc.copy_buffer_to_buffer(&b.hits, 0, &b.staging, 0, layout.hits.end);
            let st = &layout.status;
            enc.copy_buffer_to_buffer(&b.status, 0, &b.staging, st.start, st.end - st.start);
        };
        self.submit_steps(bucket, numerics, p0, p1, p0, Some(&copy));
        let data = self.read_staging(layout.total())?;
        let h: &[f32] = bytemuck::cast_slice(&data[range(&layout.hits)]);
        let status: &[u32] = bytemuck::cast_slice(&data[range(&layout.status)]);
        let l = bucket.lanes as usize;
        for (lane, lane_hits) in hits.iter_mut().enumerate() {
            // status = 1 + the period that failed; periods before it completed.
            let good_until = if status[lane] == 0 {
                p1
            } else {
                (status[lane] - 1).min(p1)
            };
            for period in p0..good_until {
                let base = (period - p0) as usize * DIM * l + lane;
                lane_hits.push(std::array::from_fn(|c| h[base + c * l] as f64));
            }
        }
        Ok(())
    }

    /// Read the final states, clocks, status and Lyapunov sums; make the runs.
    fn read_final(
        &mut self,
        bucket: &Bucket,
        numerics: &Numerics,
        jobs: &[PositionJob],
        hits: Vec<Vec<State<f64>>>,
    ) -> anyhow::Result<Vec<PointRun>> {
        let b = self.bufs.as_ref().unwrap();
        let layout = FinalLayout::new(bucket.lanes);
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        for (buf, r) in [
            (&b.state, &layout.state),
            (&b.clock, &layout.clock),
            (&b.status, &layout.status),
            (&b.lnsum, &layout.lnsum),
        ] {
            enc.copy_buffer_to_buffer(buf, 0, &b.staging, r.start, r.end - r.start);
        }
        self.ctx.queue.submit([enc.finish()]);
        let data = self.read_staging(layout.total())?;
        let st: &[f32] = bytemuck::cast_slice(&data[range(&layout.state)]);
        let clock: &[u32] = bytemuck::cast_slice(&data[range(&layout.clock)]);
        let status: &[u32] = bytemuck::cast_slice(&data[range(&layout.status)]);
        let lnsum: &[f32] = bytemuck::cast_slice(&data[range(&layout.lnsum)]);
        let total = numerics.transient + numerics.record;
        let mut out = Vec::with_capacity(jobs.len());
        for (lane, (job, lane_hits)) in jobs.iter().zip(hits).enumerate() {
            let diverged_at = (status[lane] != 0).then(|| status[lane] - 1);
            let c = &clock[4 * lane..4 * lane + 4];
            // Settled: bit 31 of clock.w, and clock.z the period it settled at (`settle_jump`).
            let settled_at = (c[3] >> 31 == 1).then_some(c[2]);
            let skipped = settled_at.map_or(0, |s| numerics.transient - s) as u64;
            let periods_done = c[1] as u64;
            self.lane_steps += (periods_done - skipped) * job.n as u64 + c[0] as u64;
            debug_assert!(diverged_at.is_some() || periods_done == total as u64);
            let (ln, counted) = (lnsum[2 * lane] as f64, lnsum[2 * lane + 1] as f64);
            out.push(PointRun {
                hits: lane_hits,
                diverged_at,
                final_state: std::array::from_fn(|c| st[lane * DIM + c] as f64),
                lyapunov: (numerics.lyapunov && diverged_at.is_none() && counted > 0.0)
                    .then(|| ln / (counted * job.params.period())),
                settled_at,
            });
        }
        Ok(out)
    }

    /// Integrate a tile: lanes are its chains, stepping along its positions with the state
    /// carried ([`crate::engine::Engine::run_tile`]).
    pub fn run(
        &mut self,
        plan: &Plan,
        tile: &Tile,
        starts: &[State<f64>],
    ) -> anyhow::Result<Vec<PointRun>> {
        self.lane_steps = 0;
        self.stats.set(DispatchStats::default());
        let max_lanes = self.max_lanes() as usize;
        // Forcing tables of a bucket (2N + 1 entries of 8 bytes per distinct N) share one
        // binding: a bucket is cut where they would overflow it.
        let max_entries = self.max_binding() / 8;
        run_by_position(plan, tile, starts, |jobs| {
            let mut out = Vec::with_capacity(jobs.len());
            for r in group_by_n(jobs, max_lanes, |first, n| {
                n as f64 <= first as f64 * BUCKET_SPREAD
            }) {
                for b in split_by_forcing(&jobs[r.clone()], 1, max_entries) {
                    let b = r.start + b.start..r.start + b.end;
                    out.extend(self.run_bucket(&plan.numerics, &jobs[b])?);
                }
            }
            Ok(out)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forcing_split_keeps_a_bucket_within_the_binding() {
        let job = |n| PositionJob {
            slot: 0,
            params: crate::model::Params::SEED,
            n,
            start: [0.0; DIM],
        };
        let jobs: Vec<PositionJob> = [10, 10, 20, 30, 30, 40].into_iter().map(job).collect();
        // Tables of 21, 41, 61 and 81 entries.
        assert_eq!(split_by_forcing(&jobs, 1, 1000), vec![0..6]);
        assert_eq!(split_by_forcing(&jobs, 1, 70), vec![0..3, 3..5, 5..6]);
    }
}
