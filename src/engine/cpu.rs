//! The fixed-step RK4 engines on the CPU.
//!
//! - `cpu` (f64) and `cpu-f32`: SIMD lane groups ([`super::simd`]) threaded with rayon. The
//!   f32 one is the CPU twin of `shaders/rk4.wgsl` (same coefficients, forcing table and
//!   stage order), used to check the GPU tightly, independently of f32-vs-f64 effects.
//! - `cpu-scalar` ([`ScalarEngine`]): one point at a time, f64; the baseline of the
//!   benchmarks and the reference the SIMD engines match bit for bit.

use std::marker::PhantomData;
use std::ops::Range;

use num_traits::Float;
use rayon::prelude::*;

use super::simd::{run_group, LaneFloat, LaneJob};
use super::{group_by_n, next_start, par_chains, run_by_position, Engine, EngineInfo};
use crate::integrate::rk4::RotorStepper;
use crate::model::{Real, State};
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
pub fn run_chain<T: Float + Real>(plan: &Plan, chain: Range<u64>) -> Vec<PointRun> {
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

/// One point with the tangent equations (dual numbers): the same hits, bit for bit, as the
/// plain run, plus the largest Lyapunov exponent over the recorded periods.
pub fn run_point_tangent(
    plan: &Plan,
    params: &crate::model::Params,
    start: State<f64>,
) -> PointRun {
    use crate::integrate::rk4::step;
    use crate::integrate::tangent::{start_vector, Benettin, Dual};
    let st = RotorStepper::<f64>::new(params, plan.numerics.max_step);
    let c = st.coeffs;
    let dc = |x: f64| Dual::new(x, 0.0);
    let cd = c.map(dc);
    let v0 = start_vector::<8>();
    let mut s: [Dual<f64>; 8] = std::array::from_fn(|i| Dual::new(start[i], v0[i]));
    let values = |s: &[Dual<f64>; 8]| -> State<f64> { s.map(|x| x.v) };
    let n = &plan.numerics;
    let mut b = Benettin::default();
    let mut hits = Vec::with_capacity(n.record as usize);
    for period in 0..n.transient + n.record {
        let before = values(&s);
        for j in 0..st.n() {
            s = step(
                |stage, y| {
                    let (cs, sn) = st.table.at(j, stage);
                    crate::model::rhs(&cd, dc(cs), dc(sn), y)
                },
                &s,
                dc(st.h),
            );
            if crate::model::is_diverged(&values(&s)) {
                return PointRun {
                    hits,
                    diverged_at: Some(period),
                    final_state: before,
                    lyapunov: None,
                };
            }
        }
        b.renormalise(&mut s, period >= n.transient);
        if period >= n.transient {
            hits.push(values(&s));
        }
    }
    PointRun {
        hits,
        diverged_at: None,
        final_state: values(&s),
        lyapunov: b.exponent(params.period()),
    }
}

/// Integrate positions `positions` of chain `chain`, the first from `start`.
pub fn run_chain_segment<T: Float + Real>(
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
        if plan.numerics.lyapunov {
            // Tangent runs are f64 and scalar: their hits are the f64 plain run's.
            out.push(run_point_tangent(plan, &params, start));
            continue;
        }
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

/// Integrate a tile with SIMD lane groups: at each position along the chains, the points
/// are sorted by N and cut into groups of `L` equal-N points, groups run in parallel.
fn run_tile_simd<T: LaneFloat, const L: usize>(
    plan: &Plan,
    tile: &Tile,
    starts: &[State<f64>],
) -> anyhow::Result<Vec<PointRun>> {
    let len = (tile.positions.end - tile.positions.start) as usize;
    run_by_position(plan, tile, starts, |jobs| {
        let groups = group_by_n(jobs, L, |a, b| a == b);
        let runs: Vec<Vec<PointRun>> = groups
            .par_iter()
            .map(|r| {
                let g = &jobs[r.clone()];
                if g.len() * 3 < L || plan.numerics.lyapunov {
                    // Too few points to fill the lanes (a lone continuation chain), or a
                    // tangent run: the scalar path, which gives the same bits.
                    g.iter()
                        .flat_map(|j| {
                            let c = (j.slot / len) as u64 + tile.chains.start;
                            let pos = tile.positions.start + (j.slot % len) as u32;
                            run_chain_segment::<T>(plan, c, pos..pos + 1, j.start)
                        })
                        .collect()
                } else {
                    let lj: Vec<LaneJob> = g
                        .iter()
                        .map(|j| LaneJob {
                            params: j.params,
                            start: j.start,
                        })
                        .collect();
                    run_group::<T, L>(&plan.numerics, g[0].n, &lj)
                }
            })
            .collect();
        Ok(runs.into_iter().flatten().collect())
    })
}

/// SIMD lanes per group: one AVX2 register of f32, two of f64 (more work in flight per
/// step than one register; measured in `results/bench`).
pub const LANES_F32: usize = 8;
pub const LANES_F64: usize = 8;

macro_rules! simd_engine {
    ($t:ty, $name:literal, $prec:literal, $lanes:ident) => {
        impl Engine for CpuEngine<$t> {
            fn info(&self) -> EngineInfo {
                EngineInfo::cpu($name, $prec)
            }
            fn preferred_lanes(&self) -> u64 {
                (rayon::current_num_threads() * $lanes * 256) as u64
            }
            fn run_tile(
                &mut self,
                plan: &Plan,
                tile: &Tile,
                starts: &[State<f64>],
            ) -> anyhow::Result<Vec<PointRun>> {
                run_tile_simd::<$t, $lanes>(plan, tile, starts)
            }
        }
    };
}

simd_engine!(f64, "cpu", "f64", LANES_F64);
simd_engine!(f32, "cpu-f32", "f32", LANES_F32);

/// The straightforward engine: one point at a time per thread, scalar f64 (`cpu-scalar`).
/// The baseline the SIMD engines are measured against, and their bit-for-bit reference.
#[derive(Debug, Default)]
pub struct ScalarEngine;

impl Engine for ScalarEngine {
    fn info(&self) -> EngineInfo {
        EngineInfo::cpu("cpu-scalar", "f64")
    }
    fn preferred_lanes(&self) -> u64 {
        rayon::current_num_threads() as u64 * 64
    }
    fn run_tile(
        &mut self,
        plan: &Plan,
        tile: &Tile,
        starts: &[State<f64>],
    ) -> anyhow::Result<Vec<PointRun>> {
        Ok(par_chains(tile, starts, |c, positions, start| {
            run_chain_segment::<f64>(plan, c, positions, start)
        }))
    }
}
