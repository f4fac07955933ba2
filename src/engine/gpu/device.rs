//! Finding wgpu adapters and opening a device, kept apart from the work (as wgpu's
//! hello_compute example does) so tests and benches can open one device and pass it in.

use serde::Serialize;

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
    /// A setting of the engine's environment is not one it knows (`queue::LoopShape::ENV`).
    #[error("{0}")]
    Setting(String),
}

/// An open device with what the engine needs to know about it.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter: AdapterSummary,
    pub limits: wgpu::Limits,
}

/// An instance of `backends` only: an instance initialises every backend it names, and
/// GL's (EGL on a headless machine) doubled the time `auto` took to look for an adapter.
/// WGPU_BACKEND etc. are honoured, so a user can force a backend.
fn instance(backends: wgpu::Backends) -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = backends;
    wgpu::Instance::new(desc.with_env())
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
    // Native backends first; GL only when there is none (initialising GL/EGL on a headless
    // machine is slow and noisy, and GL is the weaker compute path).
    let of = |b: wgpu::Backends| pollster::block_on(instance(b).enumerate_adapters(b));
    let mut adapters = of(wgpu::Backends::PRIMARY);
    if adapters.is_empty() {
        adapters = of(wgpu::Backends::GL);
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

/// The best adapter, or the first whose name contains `filter` (case-insensitive).
fn choose(filter: Option<&str>) -> Result<wgpu::Adapter, GpuError> {
    let adapters = enumerate();
    if adapters.is_empty() {
        return Err(GpuError::NoAdapter);
    }
    let Some(f) = filter else {
        return Ok(adapters.into_iter().next().unwrap());
    };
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
        })
}

/// The adapter [`GpuContext::open`] would open, without opening a device: what `auto`
/// decides on before it pays for a device and the shaders' compilation.
pub fn find_adapter(filter: Option<&str>) -> Result<AdapterSummary, GpuError> {
    choose(filter).map(|a| AdapterSummary::from_info(&a.get_info()))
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
        Self::open_adapter(choose(filter)?)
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
