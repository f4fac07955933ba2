//! Choosing an engine: the `--engine` names and the factory that opens one.

use serde::Serialize;

use super::{cpu, gpu, rk45, Engine};
use crate::names::{display_and_parse, Named};

/// Engine choice (`--engine`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EngineKind {
    /// The GPU when an adapter exists (hardware first, then software), else `cpu`.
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

/// Build the engine for a choice. `auto` prefers a GPU adapter and falls back to `cpu` with
/// a notice on stderr; `gpu` without an adapter is an input error (exit 2) that says how to
/// get one.
pub fn make_engine(kind: EngineKind, adapter: Option<&str>) -> anyhow::Result<Box<dyn Engine>> {
    Ok(match kind {
        EngineKind::Cpu => Box::new(cpu::CpuEngine::<f64>::new()),
        EngineKind::CpuF32 => Box::new(cpu::CpuEngine::<f32>::new()),
        EngineKind::CpuScalar => Box::new(cpu::ScalarEngine),
        EngineKind::Rk45 => Box::new(rk45::Rk45Engine),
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
