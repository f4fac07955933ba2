//! What the GPU kernels share on the host: the shader sources, the structs the WGSL
//! declares ([`Lane`], [`DispatchParams`]), the per-job records and forcing tables, and the
//! wgpu plumbing of layouts, pipelines, buffers and mapped reads. The one kernel that runs
//! is the queue's (`queue/`); this is the part of it that is not about the queue.
//!
//! Buffer sizes come from the device's limits (`max_storage_buffer_binding_size`,
//! `max_buffer_size`, `max_compute_workgroups_per_dimension`, and the forcing texture's
//! rows from `max_texture_dimension_2d`), not from assumptions.

use std::sync::mpsc;

use bytemuck::{Pod, Zeroable};

use super::device::GpuContext;
use crate::engine::run::PositionJob;
use crate::integrate::rk4::ForcingTable;
use crate::model::{Coeffs, DIM};

/// The model and the stepping helpers every kernel is built on (`shaders/model.wgsl` +
/// `shaders/rk4.wgsl`).
pub const SHADER_SOURCE: &str = concat!(
    include_str!("../../../shaders/model.wgsl"),
    "\n",
    include_str!("../../../shaders/rk4.wgsl")
);

/// The same with the tangent helpers of `--lyapunov` (`shaders/tangent.wgsl`).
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
    /// The first texel of this lane's forcing table (N texels) in the forcing texture.
    pub table: u32,
    /// h / 6, divided here in f32 as the `cpu-f32` twin does: a device's division may be
    /// approximate (NVIDIA's allows 2.5 ULP), and this one is in every step.
    pub sixth_h: f32,
}

/// Uniform of a queue's dispatches. WGSL twin: `DispatchParams` in `shaders/rk4.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct DispatchParams {
    /// Lanes in flight, and steps a lane takes per dispatch.
    pub lanes: u32,
    pub steps: u32,
    /// Periods a point runs (transient + record), and the first one recorded.
    pub period_end: u32,
    pub record_from: u32,
    /// Hits one half of the queue's hit list holds.
    pub hit_cap: u32,
    /// Early exit's bound on a span's drift ([`crate::engine::settle::SettleRule::eps_f32`]).
    pub settle_eps: f32,
    /// Early exit's max period; 0 turns it off.
    pub settle_max_period: u32,
    /// Early exit's closeness band ([`crate::engine::settle::SettleRule::band_f32`]).
    pub settle_band: f32,
    /// Points of the queue.
    pub points: u32,
    /// Completion records one half of the queue's list holds.
    pub done_cap: u32,
    /// Positions of a chain (1 when starting fresh), and live lanes per workgroup.
    pub chain_len: u32,
    pub group_lanes: u32,
    /// The half of the lists this round appends to (0 or 1).
    pub half: u32,
    pub _pad: [u32; 3],
}

/// Texels per row of the forcing texture: a power of two (the shader splits a texel index
/// with a mask and a shift, not a division), and within every adapter's
/// `max_texture_dimension_2d` (2048 in wgpu's downlevel limits).
pub const FORCING_WIDTH: u32 = 2048;

/// Cut whole chains of `len` jobs into runs whose distinct forcing tables (N texels each)
/// hold at most `max_texels` texels together (a chain's own tables always fit: `plan`
/// bounds N and the tile's length). Jobs in any order (the queue's are whole chains,
/// longest first).
pub(super) fn split_by_forcing(
    jobs: &[PositionJob],
    len: usize,
    max_texels: u64,
) -> Vec<std::ops::Range<usize>> {
    let texels_of = |n: &u32| *n as u64;
    let mut out = Vec::new();
    let (mut start, mut texels) = (0, 0u64);
    let mut tables = std::collections::HashSet::new();
    for (c, chain) in jobs.chunks(len).enumerate() {
        let ns: std::collections::HashSet<u32> = chain.iter().map(|j| j.n).collect();
        let mut more: u64 = ns.difference(&tables).map(texels_of).sum();
        if texels + more > max_texels && c * len > start {
            out.push(start..c * len);
            (start, texels) = (c * len, 0);
            tables.clear();
            more = ns.iter().map(texels_of).sum();
        }
        texels += more;
        tables.extend(ns);
    }
    if start < jobs.len() {
        out.push(start..jobs.len());
    }
    out
}

/// Each job's [`Lane`] record, and the forcing tables they index: one per distinct N,
/// concatenated, as the texels of the forcing texture (`FORCING_WIDTH` to a row, the last
/// row padded). Texel `t` of a table holds what step `t` reads, the phase at its middle
/// and at its end (`ForcingTable` entries 2t + 1 and 2t + 2, the same f32 values); its
/// start is the previous step's end, or (1, 0) at step 0.
pub(super) fn lane_records(jobs: &[PositionJob]) -> (Vec<Lane>, Vec<[f32; 4]>) {
    // N -> offset; jobs in any order (the queue's chains run through many N).
    let mut tables: std::collections::HashMap<u32, u32> = std::collections::HashMap::new();
    let mut forcing: Vec<[f32; 4]> = Vec::new();
    let mut lanes = Vec::with_capacity(jobs.len());
    for j in jobs {
        let offset = *tables.entry(j.n).or_insert_with(|| {
            let off = forcing.len() as u32;
            let table = ForcingTable::<f32>::new(j.n);
            forcing.extend(
                table.cos_sin[1..]
                    .chunks_exact(2)
                    .map(|m| [m[0].0, m[0].1, m[1].0, m[1].1]),
            );
            off
        });
        let h = (j.params.period() / j.n as f64) as f32;
        lanes.push(Lane {
            c: Coeffs::<f32>::new(&j.params),
            h,
            n: j.n,
            table: offset,
            sixth_h: h / 6.0,
        });
    }
    let row = FORCING_WIDTH as usize;
    forcing.resize(forcing.len().div_ceil(row).max(1) * row, [0.0; 4]);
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

/// A kernel's bind group: each buffer at its binding, and the forcing texture's view at
/// [`FORCING_BINDING`].
pub(super) fn bind_buffers(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    label: &str,
    buffers: &[(u32, &wgpu::Buffer)],
    forcing: &wgpu::TextureView,
) -> wgpu::BindGroup {
    let mut entries: Vec<wgpu::BindGroupEntry> = buffers
        .iter()
        .map(|&(binding, b)| wgpu::BindGroupEntry {
            binding,
            resource: b.as_entire_binding(),
        })
        .collect();
    entries.push(wgpu::BindGroupEntry {
        binding: FORCING_BINDING,
        resource: wgpu::BindingResource::TextureView(forcing),
    });
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout,
        entries: &entries,
    })
}

/// The forcing texture's binding (`forcing` in `shaders/rk4.wgsl`).
pub(super) const FORCING_BINDING: u32 = 2;

/// The bind group layout of a kernel (its uniform at binding 0, the forcing texture at
/// [`FORCING_BINDING`], then storage buffers given as (binding, read-only)) and the
/// pipeline layout of that one group.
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
    entries.push(wgpu::BindGroupLayoutEntry {
        binding: FORCING_BINDING,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable: false },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    });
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

/// The forcing texture of `rows` rows of [`FORCING_WIDTH`] RGBA f32 texels (a table's
/// phases, read by `textureLoad`: on lavapipe a texel fetch is vector code, where a storage
/// read at a per-lane index is a loop over the lanes, docs/performance.md).
pub(super) fn forcing_texture(device: &wgpu::Device, rows: u32) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some("forcing"),
        size: wgpu::Extent3d {
            width: FORCING_WIDTH,
            height: rows.max(1),
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba32Float,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    })
}

/// Write `texels` (whole rows of [`FORCING_WIDTH`]) to the top of `texture`.
pub(super) fn write_forcing(queue: &wgpu::Queue, texture: &wgpu::Texture, texels: &[[f32; 4]]) {
    let rows = (texels.len() / FORCING_WIDTH as usize) as u32;
    queue.write_texture(
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        bytemuck::cast_slice(texels),
        wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(FORCING_WIDTH * 16),
            rows_per_image: Some(rows),
        },
        wgpu::Extent3d {
            width: FORCING_WIDTH,
            height: rows,
            depth_or_array_layers: 1,
        },
    );
}

/// A storage buffer of at least `size` bytes that copies can fill and read.
pub(super) fn storage_buffer(device: &wgpu::Device, label: &str, size: u64) -> wgpu::Buffer {
    let usage =
        wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC;
    plain_buffer(device, label, size.max(16), usage)
}

/// A buffer of `size` bytes for `usage`, not mapped at creation.
pub(super) fn plain_buffer(
    device: &wgpu::Device,
    label: &str,
    size: u64,
    usage: wgpu::BufferUsages,
) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage,
        mapped_at_creation: false,
    })
}

/// Compile `source` and build the pipeline of its entry point `rk4_queue` on layout
/// `layout`, its override constants set to `constants`.
pub(super) fn compute_pipeline(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    (source, entry): (&str, &str),
    constants: &[(&str, f64)],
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
        compilation_options: wgpu::PipelineCompilationOptions {
            constants,
            ..Default::default()
        },
        cache: None,
    })
}

// What a dispatch and a submission hold, and the bytes per lane of the per-lane buffers, as
// the shaders declare them.

/// Steps a lane takes in one dispatch at most on a software adapter. Mesa's software drivers
/// silently end a shader's loops after 65535 iterations per invocation, so this must stay
/// well below that (`tests/gpu/` runs more than 65535 steps through several dispatches to
/// catch a cap).
pub const MAX_STEPS_PER_DISPATCH: u32 = 8192;
/// Steps a lane takes in one dispatch at most on a hardware adapter, which has no loop cap.
/// A dispatch costs the host a submission's share and a tail dispatch (few lanes live) lasts
/// its steps at one lane's rate, about 2.5e6 steps/s on an H100 (issue 39): 3 ms at 8192
/// steps, less than the 3-6 ms the host spends on each round; 13 ms at this cap, and 55 ms
/// for a full dispatch of an H100's 84,480 resident lanes at 5e10 lane-steps/s. Rounds stay
/// timed (`queue::sizing::ROUND_S`), so the stop check is no slower.
pub const HARDWARE_STEPS_PER_DISPATCH: u32 = 32768;

/// Steps a lane takes in one dispatch on an adapter of this kind.
pub fn steps_per_dispatch(software: bool) -> u32 {
    match software {
        true => MAX_STEPS_PER_DISPATCH,
        false => HARDWARE_STEPS_PER_DISPATCH,
    }
}

/// Lane-step slots one submission covers at most (about a second on lavapipe, milliseconds
/// on a discrete GPU): the granularity of the stop check, and of the waits on the device.
pub const SUBMISSION_LANE_STEPS: u64 = 1 << 27;

// Bytes per lane of the per-lane buffers that cross to the host, as the shaders declare
// them.
/// A lane's state: two vec4<f32> (early exit keeps two more after all lanes' states: its
/// reference hit and the hit its verified span started at).
pub const STATE_BYTES: u64 = DIM as u64 * 4;
/// vec4<u32>: step within the period, period, early exit's two words.
pub const CLOCK_BYTES: u64 = 16;
/// vec2<f32>: sum of ln |v|, periods counted.
pub const LNSUM_BYTES: u64 = 8;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::DIM;

    /// A seed-parameter job of `n` steps per period.
    fn job(n: u32) -> PositionJob {
        PositionJob {
            slot: 0,
            params: crate::model::Params::SEED,
            n,
            start: [0.0; DIM],
        }
    }

    #[test]
    fn forcing_split_keeps_a_queue_within_the_binding() {
        let jobs: Vec<PositionJob> = [10, 10, 20, 30, 30, 40].into_iter().map(job).collect();
        // Tables of 10, 20, 30 and 40 texels.
        assert_eq!(split_by_forcing(&jobs, 1, 1000), vec![0..6]);
        assert_eq!(split_by_forcing(&jobs, 1, 35), vec![0..3, 3..5, 5..6]);
    }

    #[test]
    fn forcing_texels_hold_each_steps_middle_and_end() {
        let jobs: Vec<PositionJob> = [7, 419, 7].into_iter().map(job).collect();
        let (lanes, texels) = lane_records(&jobs);
        // One table per N, in first-seen order, padded to whole rows.
        let tables: Vec<u32> = lanes.iter().map(|l| l.table).collect();
        assert_eq!(tables, [0, 7, 0]);
        assert_eq!(texels.len(), FORCING_WIDTH as usize);
        for (n, off) in [(7u32, 0usize), (419, 7)] {
            let table = ForcingTable::<f32>::new(n);
            // The shader's start of step 0 is (1, 0): the table's entry 0, exactly.
            assert_eq!(table.cos_sin[0], (1.0, 0.0));
            for t in 0..n as usize {
                let (mid, end) = (table.cos_sin[2 * t + 1], table.cos_sin[2 * t + 2]);
                assert_eq!(
                    texels[off + t],
                    [mid.0, mid.1, end.0, end.1],
                    "N {n}, step {t}"
                );
            }
        }
        assert!(texels[7 + 419..].iter().all(|t| *t == [0.0; 4]));
    }
}
