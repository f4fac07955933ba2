//! The fixed-step RK4 engine on the CPU, threaded over chains with rayon.
//!
//! Generic over the float type: f64 is the `cpu` engine; f32 is `cpu-f32`, the CPU twin of
//! `shaders/rk4.wgsl` (same coefficients, same forcing table, same stage order), used to
//! check the GPU tightly over short horizons independently of f32-vs-f64 effects.

use std::marker::PhantomData;
use std::ops::Range;

use num_traits::Float;
use rayon::prelude::*;

use super::{Engine, EngineInfo};
use crate::integrate::rk4::RotorStepper;
use crate::plan::{Plan, StartMode};
use crate::section::{run_point, PointRun};

/// Fixed-step RK4 over all cores in precision `T`.
#[derive(Debug, Default)]
pub struct CpuEngine<T> {
    _t: PhantomData<T>,
}

impl<T> CpuEngine<T> {
    pub fn new() -> Self {
        CpuEngine { _t: PhantomData }
    }
}

/// Integrate one chain (a single point when starting fresh).
pub fn run_chain<T: Float>(plan: &Plan, chain: Range<u64>) -> Vec<PointRun> {
    let to_t = |s: &[f64; 8]| -> [T; 8] { std::array::from_fn(|i| T::from(s[i]).unwrap()) };
    let mut out: Vec<PointRun> = Vec::with_capacity((chain.end - chain.start) as usize);
    for idx in chain {
        let params = plan.point_params(idx);
        let start = match (plan.start, out.last()) {
            (StartMode::Continuation, Some(prev)) if prev.diverged_at.is_none() => prev.final_state,
            _ => plan.initial,
        };
        let stepper = RotorStepper::<T>::new(&params, plan.numerics.max_step);
        out.push(run_point(
            &plan.numerics,
            to_t(&start),
            |x: T| x.to_f64().unwrap(),
            |s| stepper.period(s),
        ));
    }
    out
}

macro_rules! cpu_engine_impl {
    ($t:ty, $name:expr, $prec:expr) => {
        impl Engine for CpuEngine<$t> {
            fn info(&self) -> EngineInfo {
                EngineInfo {
                    name: $name.into(),
                    precision: $prec.into(),
                    adapter: None,
                    threads: Some(rayon::current_num_threads()),
                }
            }

            fn preferred_tile(&self, plan: &Plan) -> u64 {
                // Enough chains for every thread several times over; memory is hits only.
                (rayon::current_num_threads() as u64 * 64).max(plan.chain_len())
            }

            fn run(&mut self, plan: &Plan, points: Range<u64>) -> anyhow::Result<Vec<PointRun>> {
                let chains: Vec<Range<u64>> = plan.chains(points).collect();
                let runs: Vec<Vec<PointRun>> = chains
                    .into_par_iter()
                    .map(|c| run_chain::<$t>(plan, c))
                    .collect();
                Ok(runs.into_iter().flatten().collect())
            }
        }
    };
}

cpu_engine_impl!(f64, "cpu", "f64");
cpu_engine_impl!(f32, "cpu-f32", "f32");
