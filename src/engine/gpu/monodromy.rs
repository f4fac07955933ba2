//! The monodromy of periodic runs on the device (`shaders/monodromy.wgsl`, `--floquet` on
//! the GPU engine): one lane per (point, direction), each integrating the state and one unit
//! tangent direction over the point's p periods from its section state, with no
//! renormalisation, in f32; the eight tangents that come back are the columns of the p-period
//! map's derivative. The host's f64 twin is `floquet::monodromy`, the bound between them is
//! `tests/gpu` (`device_monodromy_is_close_to_the_host_f64_one`).
//!
//! A batch is cut where its forcing tables would overflow the texture and where its lanes
//! would pass a dispatch's workgroups; each batch is dispatched until its longest lane is
//! done ([`steps_per_dispatch`] steps a dispatch, so Mesa's loop cap never ends a lane
//! early), in submissions of about [`SUBMISSION_LANE_STEPS`] with the stop checked between.

use bytemuck::Zeroable;

use crate::engine::gpu::device::GpuContext;
use crate::engine::gpu::kernel::{
    bind_buffers, compute_pipeline, forcing_texture, lane_records, layouts, plain_buffer,
    read_mapped, split_by_forcing, steps_per_dispatch, storage_buffer, write_forcing,
    DispatchParams, CLOCK_BYTES, FORCING_WIDTH, STATE_BYTES, SUBMISSION_LANE_STEPS, WORKGROUP,
};
use crate::engine::run::{PositionJob, Stop};
use crate::engine::{Monodromy, MonodromyJob};
use crate::integrate::rk4::steps_per_period;
use crate::model::DIM;

/// The monodromy kernel: model + stepping kernel + `shaders/tangent.wgsl` +
/// `shaders/monodromy.wgsl`.
pub const MONODROMY_SHADER_SOURCE: &str = concat!(
    include_str!("../../../shaders/model.wgsl"),
    "\n",
    include_str!("../../../shaders/rk4.wgsl"),
    "\n",
    include_str!("../../../shaders/tangent.wgsl"),
    "\n",
    include_str!("../../../shaders/monodromy.wgsl")
);

/// Lanes of one point: one per direction.
const DIRECTIONS: usize = DIM;

/// The compiled monodromy kernel on a device.
pub struct MonodromyKernel {
    layout: wgpu::BindGroupLayout,
    pipeline: wgpu::ComputePipeline,
}

impl MonodromyKernel {
    pub fn new(ctx: &GpuContext) -> Self {
        // state, clock, tangent; the points' lane records read-only.
        let storage = [(3, false), (4, false), (7, false), (9, true)];
        let (layout, pl) = layouts(&ctx.device, "monodromy", &storage);
        let source = (MONODROMY_SHADER_SOURCE, "monodromy");
        let pipeline = compute_pipeline(&ctx.device, &pl, source, &[]);
        MonodromyKernel { layout, pipeline }
    }

    /// Each job's monodromy, `None` where its periods diverge (as the host's twin says).
    pub fn run(
        &self,
        ctx: &GpuContext,
        stop: &Stop,
        max_step: f64,
        jobs: &[MonodromyJob],
    ) -> anyhow::Result<Vec<Option<Monodromy>>> {
        let positions: Vec<PositionJob> = jobs
            .iter()
            .enumerate()
            .map(|(slot, j)| PositionJob {
                slot,
                params: j.params,
                n: steps_per_period(j.params.period(), max_step),
                start: j.start,
            })
            .collect();
        let max_texels = FORCING_WIDTH as u64 * ctx.limits.max_texture_dimension_2d as u64;
        let by_dispatch = ctx.limits.max_compute_workgroups_per_dimension as usize
            * WORKGROUP as usize
            / DIRECTIONS;
        let mut out = Vec::with_capacity(jobs.len());
        for r in split_by_forcing(&positions, 1, max_texels) {
            for lo in r.clone().step_by(by_dispatch) {
                let part = lo..(lo + by_dispatch).min(r.end);
                let periods: Vec<u32> = jobs[part.clone()].iter().map(|j| j.periods).collect();
                out.extend(self.batch(ctx, stop, &positions[part], &periods)?);
            }
        }
        Ok(out)
    }

    /// One batch: upload, dispatch until done, read the tangents back.
    fn batch(
        &self,
        ctx: &GpuContext,
        stop: &Stop,
        jobs: &[PositionJob],
        periods: &[u32],
    ) -> anyhow::Result<Vec<Option<Monodromy>>> {
        let dev = &ctx.device;
        let lanes = jobs.len() * DIRECTIONS;
        let (records, forcing) = lane_records(jobs);
        let mut state = Vec::with_capacity(lanes * DIM);
        let mut tangent = vec![0f32; lanes * DIM];
        let mut clock = Vec::with_capacity(lanes * 4);
        for (q, (j, &p)) in jobs.iter().zip(periods).enumerate() {
            for d in 0..DIRECTIONS {
                state.extend(j.start.map(|x| x as f32));
                tangent[(q * DIRECTIONS + d) * DIM + d] = 1.0;
                clock.extend([0, p * j.n, 0, 0u32]);
            }
        }
        let longest = jobs.iter().zip(periods).map(|(j, &p)| p * j.n).max();
        let software = ctx.adapter.is_software();
        let steps = steps_per_dispatch(software);
        let params = DispatchParams {
            lanes: lanes as u32,
            steps,
            ..DispatchParams::zeroed()
        };
        let uniform = plain_buffer(
            dev,
            "monodromy params",
            std::mem::size_of::<DispatchParams>() as u64,
            wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        );
        let bytes = |v: &[f32]| std::mem::size_of_val(v) as u64;
        let points = storage_buffer(
            dev,
            "monodromy points",
            std::mem::size_of_val(records.as_slice()) as u64,
        );
        let state_buf = storage_buffer(dev, "monodromy states", lanes as u64 * STATE_BYTES);
        let tangent_buf = storage_buffer(dev, "monodromy tangents", bytes(&tangent));
        let clock_buf = storage_buffer(dev, "monodromy clocks", lanes as u64 * CLOCK_BYTES);
        let texture = forcing_texture(dev, (forcing.len() / FORCING_WIDTH as usize) as u32);
        let q = &ctx.queue;
        q.write_buffer(&uniform, 0, bytemuck::bytes_of(&params));
        q.write_buffer(&points, 0, bytemuck::cast_slice(&records));
        q.write_buffer(&state_buf, 0, bytemuck::cast_slice(&state));
        q.write_buffer(&tangent_buf, 0, bytemuck::cast_slice(&tangent));
        q.write_buffer(&clock_buf, 0, bytemuck::cast_slice(&clock));
        write_forcing(q, &texture, &forcing);
        let view = texture.create_view(&Default::default());
        let bind = [(0, &uniform), (3, &state_buf), (4, &clock_buf)];
        let bind = [bind.as_slice(), &[(7, &tangent_buf), (9, &points)]].concat();
        let group = bind_buffers(dev, &self.layout, "monodromy bind group", &bind, &view);
        let mut left = longest.unwrap_or(0).div_ceil(steps) as u64;
        let per_submission = (SUBMISSION_LANE_STEPS / (lanes as u64 * steps as u64)).max(1);
        let groups = (lanes as u32).div_ceil(WORKGROUP);
        while left > 0 {
            stop.check()?;
            let n = left.min(per_submission);
            let mut enc = dev.create_command_encoder(&Default::default());
            {
                let mut pass = enc.begin_compute_pass(&Default::default());
                pass.set_pipeline(&self.pipeline);
                pass.set_bind_group(0, &group, &[]);
                for _ in 0..n {
                    pass.dispatch_workgroups(groups, 1, 1);
                }
            }
            q.submit([enc.finish()]);
            left -= n;
        }
        let (tb, cb) = (bytes(&tangent), lanes as u64 * CLOCK_BYTES);
        let usage = wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST;
        let staging = plain_buffer(dev, "monodromy staging", tb + cb, usage);
        let mut enc = dev.create_command_encoder(&Default::default());
        enc.copy_buffer_to_buffer(&tangent_buf, 0, &staging, 0, tb);
        enc.copy_buffer_to_buffer(&clock_buf, 0, &staging, tb, cb);
        let idx = q.submit([enc.finish()]);
        let data = read_mapped(ctx, &staging, tb + cb, Some(idx))?;
        let t: &[f32] = bytemuck::cast_slice(&data[..tb as usize]);
        let c: &[u32] = bytemuck::cast_slice(&data[tb as usize..]);
        Ok((0..jobs.len())
            .map(|q| {
                let lanes = q * DIRECTIONS..(q + 1) * DIRECTIONS;
                let diverged = lanes.clone().any(|l| c[4 * l + 2] != 0);
                let col = |d: usize, i: usize| t[(q * DIRECTIONS + d) * DIM + i] as f64;
                (!diverged).then(|| std::array::from_fn(|i| std::array::from_fn(|d| col(d, i))))
            })
            .collect())
    }
}
