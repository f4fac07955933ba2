//! The fixed-step RK4 engine on the CPU, threaded over chains with rayon.
//!
//! Generic over the float type: f64 is the `cpu` engine; f32 is `cpu-f32`, the CPU twin of
//! `shaders/rk4.wgsl` (same coefficients, same forcing table, same stage order), used to
//! check the GPU tightly over short horizons independently of f32-vs-f64 effects.

use std::marker::PhantomData;
use std::ops::Range;

use num_traits::Float;
use rayon::prelude::*;

use super::{next_start, Engine, EngineInfo};
use crate::integrate::rk4::RotorStepper;
use crate::model::State;
use crate::plan::{Plan, Tile};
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

/// Integrate one chain (a single point when starting fresh) from its first point.
pub fn run_chain<T: Float>(plan: &Plan, chain: Range<u64>) -> Vec<PointRun> {
    let len = plan.chain_len();
    let c = chain.start / len;
    let first = (chain.start % len) as u32;
    run_chain_segment::<T>(
        plan,
        c,
        first..first + (chain.end - chain.start) as u32,
        plan.initial,
    )
}

/// Integrate positions `positions` of chain `chain`, the first from `start`.
pub fn run_chain_segment<T: Float>(
    plan: &Plan,
    chain: u64,
    positions: Range<u32>,
    start: State<f64>,
) -> Vec<PointRun> {
    let to_t = |s: &[f64; 8]| -> [T; 8] { std::array::from_fn(|i| T::from(s[i]).unwrap()) };
    let mut out: Vec<PointRun> = Vec::with_capacity((positions.end - positions.start) as usize);
    for pos in positions {
        let params = plan.point_params(plan.point_of(chain, pos));
        let start = match out.last() {
            Some(prev) => next_start(plan, prev),
            None => start,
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

            fn preferred_lanes(&self) -> u64 {
                // Enough chains for every thread several times over; memory is hits only.
                rayon::current_num_threads() as u64 * 64
            }

            fn run_tile(
                &mut self,
                plan: &Plan,
                tile: &Tile,
                starts: &[State<f64>],
            ) -> anyhow::Result<Vec<PointRun>> {
                let chains: Vec<u64> = tile.chains.clone().collect();
                let runs: Vec<Vec<PointRun>> = chains
                    .into_par_iter()
                    .map(|c| {
                        let start = starts[(c - tile.chains.start) as usize];
                        run_chain_segment::<$t>(plan, c, tile.positions.clone(), start)
                    })
                    .collect();
                Ok(runs.into_iter().flatten().collect())
            }
        }
    };
}

cpu_engine_impl!(f64, "cpu", "f64");
cpu_engine_impl!(f32, "cpu-f32", "f32");
