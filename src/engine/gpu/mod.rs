//! The GPU engine: lockstep fixed-step RK4 in a WGSL compute shader, f32, on any wgpu adapter.
//!
//! This is the only module that imports wgpu. It is split in two:
//!
//! - here: finding adapters and opening a device ([`GpuContext`]), separate from the work so
//!   tests and benches can open one device and pass it in;
//! - [`lockstep`]: the pipeline, buffers and the host-side schedule of dispatches.
//!
//! The shader is `shaders/model.wgsl` (the twin of `src/model.rs`) followed by
//! `shaders/rk4.wgsl` (the twin of `src/integrate/rk4.rs`); the CPU engine `cpu-f32` runs the
//! same arithmetic in the same order.

use serde::Serialize;

use super::{Engine, EngineInfo};
use crate::engine::PointRun;
use crate::model::State;
use crate::plan::{Plan, Tile};

pub mod lockstep;

pub use lockstep::{DispatchParams, Lane, BUCKET_SPREAD, MAX_STEPS_PER_DISPATCH};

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

/// What `rotorsweep adapters` prints about one adapter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AdapterSummary {
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
}

impl AdapterSummary {
    fn from_info(i: &wgpu::AdapterInfo) -> Self {
        AdapterSummary {
            name: i.name.clone(),
            backend: format!("{:?}", i.backend),
            device_type: format!("{:?}", i.device_type),
            driver: format!("{} {}", i.driver, i.driver_info).trim().to_string(),
        }
    }

    /// `name (backend, type)`.
    pub fn label(&self) -> String {
        format!("{} ({}, {})", self.name, self.backend, self.device_type)
    }

    /// A CPU (software) adapter such as lavapipe or llvmpipe.
    pub fn is_software(&self) -> bool {
        self.device_type == "Cpu"
    }
}

/// Why no GPU device could be opened.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpuError {
    #[error(
        "no GPU adapter found. Install a GPU driver with Vulkan, Metal or DX12 support, or \
         the software adapter (Debian/Ubuntu: apt-get install mesa-vulkan-drivers libvulkan1); \
         'rotorsweep adapters' lists what wgpu sees"
    )]
    NoAdapter,
    #[error("--adapter '{filter}': no adapter name contains it (found: {found})")]
    NoMatch { filter: String, found: String },
    #[error("opening a device on {adapter}: {msg}")]
    Device { adapter: String, msg: String },
}

/// An open device with what the engine needs to know about it.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter: AdapterSummary,
    pub limits: wgpu::Limits,
}

fn instance() -> wgpu::Instance {
    // WGPU_BACKEND etc. are honoured, so a user can force a backend.
    wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env())
}

fn rank(a: &wgpu::AdapterInfo) -> (u8, u8) {
    let kind = match a.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    };
    // Native compute backends before GL (which has no f64 and weaker compute).
    let backend = match a.backend {
        wgpu::Backend::Vulkan | wgpu::Backend::Metal | wgpu::Backend::Dx12 => 0,
        _ => 1,
    };
    (kind, backend)
}

fn enumerate() -> Vec<wgpu::Adapter> {
    let inst = instance();
    // Native backends first; GL only when there is none (initialising GL/EGL on a headless
    // machine is slow and noisy, and GL is the weaker compute path).
    let mut adapters = pollster::block_on(inst.enumerate_adapters(wgpu::Backends::PRIMARY));
    if adapters.is_empty() {
        adapters = pollster::block_on(inst.enumerate_adapters(wgpu::Backends::GL));
    }
    adapters.sort_by_key(|a| rank(&a.get_info()));
    adapters
}

/// Every adapter wgpu sees, best first (hardware, then software; native backends before GL).
pub fn list_adapters() -> Vec<AdapterSummary> {
    enumerate()
        .iter()
        .map(|a| AdapterSummary::from_info(&a.get_info()))
        .collect()
}

impl GpuContext {
    /// Open the `index`-th adapter of [`list_adapters`].
    pub fn open_index(index: usize) -> Result<GpuContext, GpuError> {
        let adapter = enumerate()
            .into_iter()
            .nth(index)
            .ok_or(GpuError::NoAdapter)?;
        Self::open_adapter(adapter)
    }

    /// Open the best adapter, or the first whose name contains `filter` (case-insensitive).
    pub fn open(filter: Option<&str>) -> Result<GpuContext, GpuError> {
        let adapters = enumerate();
        if adapters.is_empty() {
            return Err(GpuError::NoAdapter);
        }
        let chosen = match filter {
            None => adapters.into_iter().next().unwrap(),
            Some(f) => {
                let fl = f.to_lowercase();
                let found: Vec<String> = adapters
                    .iter()
                    .map(|a| AdapterSummary::from_info(&a.get_info()).label())
                    .collect();
                adapters
                    .into_iter()
                    .find(|a| a.get_info().name.to_lowercase().contains(&fl))
                    .ok_or_else(|| GpuError::NoMatch {
                        filter: f.to_string(),
                        found: found.join("; "),
                    })?
            }
        };
        Self::open_adapter(chosen)
    }

    fn open_adapter(chosen: wgpu::Adapter) -> Result<GpuContext, GpuError> {
        let summary = AdapterSummary::from_info(&chosen.get_info());
        // Ask for everything the adapter offers: batch sizes are derived from these limits.
        let limits = chosen.limits();
        let (device, queue) = pollster::block_on(chosen.request_device(&wgpu::DeviceDescriptor {
            label: Some("rotorsweep"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| GpuError::Device {
            adapter: summary.label(),
            msg: e.to_string(),
        })?;
        Ok(GpuContext {
            device,
            queue,
            adapter: summary,
            limits,
        })
    }
}

/// The GPU engine: a device plus the compiled pipeline.
pub struct GpuEngine {
    runner: lockstep::Lockstep,
}

impl GpuEngine {
    /// Build the pipeline on an open device.
    pub fn new(ctx: GpuContext) -> Self {
        GpuEngine {
            runner: lockstep::Lockstep::new(ctx),
        }
    }

    /// Open the best adapter (or the one matching `filter`) and build the engine.
    pub fn open(filter: Option<&str>) -> Result<Self, GpuError> {
        Ok(Self::new(GpuContext::open(filter)?))
    }

    pub fn adapter(&self) -> &AdapterSummary {
        &self.runner.ctx.adapter
    }

    /// The device the engine runs on (tests run probe kernels of their own on it).
    pub fn context(&self) -> &GpuContext {
        &self.runner.ctx
    }

    /// Lane-steps the last [`Engine::run`] executed (for throughput figures).
    pub fn lane_steps(&self) -> u64 {
        self.runner.lane_steps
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
        if self.adapter().is_software() {
            1 << 16
        } else {
            1 << 18
        }
    }

    fn run_tile(
        &mut self,
        plan: &Plan,
        tile: &Tile,
        starts: &[State<f64>],
    ) -> anyhow::Result<Vec<PointRun>> {
        self.runner.run(plan, tile, starts)
    }
}
