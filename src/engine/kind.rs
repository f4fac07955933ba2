//! Choosing an engine: the `--engine` names and the factory that opens one.

use serde::Serialize;

use super::{cpu, gpu, rk45, Engine};
use crate::names::{display_and_parse, Named};

/// Engine choice (`--engine`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EngineKind {
    /// A hardware GPU adapter for plans of enough chains, else `cpu-f32` where an adapter
    /// exists (a software one is never taken), `cpu` where none does.
    Auto,
    /// WGSL compute shader on a wgpu adapter (f32).
    Gpu,
    /// Fixed-step RK4 on all CPU cores, f64.
    Cpu,
    /// Fixed-step RK4 on all CPU cores, f32: the CPU twin of the shader.
    CpuF32,
    /// Fixed-step RK4, one scalar f64 point per thread: the benchmarks' baseline.
    CpuScalar,
    /// Adaptive Dormand–Prince 5(4), f64: the accuracy reference.
    Rk45,
}

impl Named for EngineKind {
    const ALL: &'static [EngineKind] = &[
        EngineKind::Auto,
        EngineKind::Gpu,
        EngineKind::Cpu,
        EngineKind::CpuF32,
        EngineKind::CpuScalar,
        EngineKind::Rk45,
    ];

    /// The name `--engine` takes (and [`super::EngineInfo::name`] reports, except `auto`).
    fn name(self) -> &'static str {
        match self {
            EngineKind::Auto => "auto",
            EngineKind::Gpu => "gpu",
            EngineKind::Cpu => "cpu",
            EngineKind::CpuF32 => "cpu-f32",
            EngineKind::CpuScalar => "cpu-scalar",
            EngineKind::Rk45 => "rk45",
        }
    }
}

display_and_parse!(EngineKind);

impl EngineKind {
    /// The kind that runs the engine named `name` (as in [`super::EngineInfo::name`]).
    pub fn from_name(name: &str) -> Option<EngineKind> {
        EngineKind::ALL
            .iter()
            .copied()
            .find(|k| *k != EngineKind::Auto && k.name() == name)
    }
}

/// Fewest chains in flight for which `auto` takes a hardware GPU adapter over `cpu-f32`.
/// Not measured (no GPU was lent to this project's
/// sessions): a discrete GPU needs thousands of lanes in flight before it beats a few CPU
/// cores; `results/gpu-engine/run.sh` measures it where a GPU exists.
pub const AUTO_MIN_LANES_HARDWARE: u64 = 4096;

/// Build the engine for a choice. `auto` prefers a GPU adapter and falls back to `cpu` with
/// a notice on stderr; `gpu` without an adapter is an input error (exit 2) that says how to
/// get one.
pub fn make_engine(kind: EngineKind, adapter: Option<&str>) -> anyhow::Result<Box<dyn Engine>> {
    make_engine_for(kind, adapter, u64::MAX)
}

/// [`make_engine`] for a plan of `chains` chains (its parallelism: points when starting
/// fresh, one per continuation chain and start; the whole plan's, so that every shard takes
/// the same engine): `auto` runs fewer chains than [`AUTO_MIN_LANES_HARDWARE`] on `cpu-f32`,
/// the shader's CPU twin, on every machine and without looking for an adapter (unless
/// `--adapter` names one); more on a hardware adapter where there is one (a software one
/// never), else `cpu-f32` where only a software adapter exists and `cpu` where none does.
/// So where a GPU exists `auto` always computes in the shader's f32 arithmetic, whichever
/// device runs it (`cpu-f32` was 1.2x to 2.1x faster than `cpu` on the seed's sweeps). It
/// says why in one notice.
pub fn make_engine_for(
    kind: EngineKind,
    adapter: Option<&str>,
    chains: u64,
) -> anyhow::Result<Box<dyn Engine>> {
    if matches!(kind, EngineKind::Gpu | EngineKind::Auto) {
        // A bad override of the GPU's loop or lanes is an input error even where `auto`
        // then runs on a CPU.
        gpu::queue::LoopShape::from_env()?;
        gpu::queue::lanes_from_env()?;
    }
    if kind == EngineKind::Auto {
        let (min, s) = (AUTO_MIN_LANES_HARDWARE, if chains == 1 { "" } else { "s" });
        // Too few chains for any GPU: decided before looking for an adapter, because the
        // lookup loads every Vulkan driver on the machine (80-100 ms with Mesa's, 12-19 %
        // of the seed's fresh K sweep on `cpu-f32`; docs/performance.md). A named
        // `--adapter` is still looked up, so a wrong name is still an error.
        if chains < min && adapter.is_none() {
            crate::notice(format_args!(
                "--engine auto: {chains} chain{s} in flight; below {min} the CPU is faster \
                 than a GPU (docs/performance.md): using cpu-f32, the shader's f32 arithmetic \
                 on the CPU"
            ));
            return Ok(Box::new(cpu::CpuEngine::<f32>::new()));
        }
        // Decide on the adapter's kind before opening a device: a device and the shaders'
        // compilation cost more than a small scan takes on the CPU.
        if let Ok(a) = gpu::find_adapter(adapter) {
            // Never a software adapter (lavapipe): it runs the shader's f32 arithmetic on
            // the same CPU cores as `cpu-f32`, without its fused multiply-adds, and was 2.5x
            // to 5x slower at every plan size measured on this project's 2-core machine, about
            // 2x since the forcing texture (`docs/performance.md`, "Which engine `auto`
            // takes"). It stays
            // what `--engine gpu` runs there, and what the GPU tests run on.
            if a.is_software() {
                crate::notice(format_args!(
                    "--engine auto: the software GPU adapter {} runs on these CPU cores, slower \
                     than cpu-f32 at every plan size measured (docs/performance.md): using \
                     cpu-f32, the shader's f32 arithmetic on the CPU",
                    a.label()
                ));
                return Ok(Box::new(cpu::CpuEngine::<f32>::new()));
            }
            if chains < min {
                crate::notice(format_args!(
                    "--engine auto: {chains} chain{s} in flight; below {min} the CPU is faster \
                     than a GPU such as {} (docs/performance.md): using cpu-f32, the shader's \
                     f32 arithmetic on the CPU",
                    a.label()
                ));
                return Ok(Box::new(cpu::CpuEngine::<f32>::new()));
            }
        }
    }
    Ok(match kind {
        EngineKind::Cpu => Box::new(cpu::CpuEngine::<f64>::new()),
        EngineKind::CpuF32 => Box::new(cpu::CpuEngine::<f32>::new()),
        EngineKind::CpuScalar => Box::new(cpu::ScalarEngine::default()),
        EngineKind::Rk45 => Box::new(rk45::Rk45Engine::default()),
        EngineKind::Gpu => Box::new(
            gpu::GpuEngine::open(adapter)
                .map_err(|e| crate::InputError::new(format!("--engine gpu: {e}")))?,
        ),
        EngineKind::Auto => match gpu::GpuEngine::open(adapter) {
            Ok(g) => Box::new(g),
            Err(e) => {
                crate::notice(format_args!("no GPU engine ({e}); using the cpu engine"));
                Box::new(cpu::CpuEngine::<f64>::new())
            }
        },
    })
}
