//! The fixed-step RK4 engines on the CPU.
//!
//! - `cpu` (f64) and `cpu-f32`: SIMD lane queues ([`super::simd`]) threaded with rayon. The
//!   f32 one is the CPU twin of `shaders/rk4.wgsl` (same coefficients, forcing table and
//!   stage order), used to check the GPU tightly, independently of f32-vs-f64 effects.
//! - `cpu-scalar` ([`ScalarEngine`]): one point at a time, f64; the baseline of the
//!   benchmarks and the reference the SIMD engines match bit for bit.

use std::marker::PhantomData;
use std::ops::Range;
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;

use super::metrics::{Metrics, Recorder};
use super::run::{
    drive_one, group_by_n, run_by_position, run_chain_with, PeriodStepper, PointRun, PositionJob,
    StepObserver, Stoppable,
};
use super::simd::{run_group, LaneFloat, PointQueue};
use super::{Engine, EngineInfo, PointEngine, Runs, Stop};
use crate::integrate::rk4::{period_steps, RotorStepper, Stage};
use crate::integrate::tangent::{start_vector, Benettin, Dual};
use crate::model::{self, Coeffs, Params, State};
use crate::plan::{Plan, Tile};

/// Fixed-step RK4 over all cores in precision `T`.
#[derive(Debug, Default)]
pub struct CpuEngine<T> {
    stop: Stop,
    _t: PhantomData<T>,
}

impl<T> CpuEngine<T> {
    pub fn new() -> Self {
        CpuEngine {
            stop: Stop::default(),
            _t: PhantomData,
        }
    }
}

/// One point's fixed-step RK4 in precision `T`: the scalar [`PeriodStepper`].
pub struct ScalarRk4<T> {
    rotor: RotorStepper<T>,
    s: State<T>,
    params: Params,
    recorder: Recorder<T>,
}

impl<T: LaneFloat> ScalarRk4<T> {
    pub fn new(params: &Params, max_step: f64, start: State<f64>) -> Self {
        ScalarRk4 {
            rotor: RotorStepper::new(params, max_step),
            s: start.map(|x| T::from(x).expect("f64 converts")),
            params: *params,
            recorder: Recorder::new(params),
        }
    }

    /// Steps per forcing period.
    pub fn n(&self) -> u32 {
        self.rotor.n()
    }

    /// The step size.
    pub fn h(&self) -> f64 {
        self.rotor.h.to_f64().expect("converts")
    }
}

impl<T: LaneFloat> PeriodStepper for ScalarRk4<T> {
    fn lanes(&self) -> usize {
        1
    }
    #[inline]
    fn advance<O: StepObserver>(&mut self, alive: &mut [bool], observer: &mut O) {
        let to_f64 = |s: &State<T>| s.map(|x| x.to_f64().expect("converts"));
        let (rotor, state, rec) = (&self.rotor, &mut self.s, &mut self.recorder);
        alive[0] = model::with_fma(
            #[inline(always)]
            || {
                rotor.period_observed(state, |phase, s| {
                    rec.step(phase, s);
                    if O::ACTIVE {
                        observer.step(0, &to_f64(s));
                    }
                })
            },
        );
        rec.end_period();
    }
    fn state(&self, _lane: usize) -> State<f64> {
        self.s.map(|x| x.to_f64().expect("converts"))
    }
    const F32: bool = T::F32;
    fn record_start(&mut self, _lane: usize, s: &State<f64>) {
        self.recorder.start(s);
    }
    fn metrics(&self, _lane: usize, record: u32) -> Option<Metrics> {
        let steps = record as u64 * self.rotor.n() as u64;
        self.recorder.finish(steps, &self.params)
    }
}

/// One point's fixed-step RK4 of the state and its tangent (dual numbers, f64), with
/// Benettin's renormalisation every period: the same hits, bit for bit, as [`ScalarRk4`]
/// in f64, plus the largest Lyapunov exponent over the recorded periods.
pub struct TangentRk4 {
    rotor: RotorStepper<f64>,
    coeffs: Coeffs<Dual<f64>>,
    s: [Dual<f64>; 8],
    benettin: Benettin,
    params: Params,
    recorder: Recorder<f64>,
}

impl TangentRk4 {
    pub fn new(params: &Params, max_step: f64, start: State<f64>) -> Self {
        let rotor = RotorStepper::<f64>::new(params, max_step);
        let v0 = start_vector::<8>();
        TangentRk4 {
            coeffs: rotor.coeffs.map(constant),
            rotor,
            s: std::array::from_fn(|i| Dual::new(start[i], v0[i])),
            benettin: Benettin::default(),
            params: *params,
            recorder: Recorder::new(params),
        }
    }
}

/// A dual number with zero derivative.
fn constant(x: f64) -> Dual<f64> {
    Dual::new(x, 0.0)
}

impl PeriodStepper for TangentRk4 {
    fn lanes(&self) -> usize {
        1
    }
    fn advance<O: StepObserver>(&mut self, alive: &mut [bool], observer: &mut O) {
        let h = constant(self.rotor.h);
        let (table, coeffs, state) = (&self.rotor.table, &self.coeffs, &mut self.s);
        let rec = &mut self.recorder;
        alive[0] = model::with_fma(
            #[inline(always)]
            || {
                period_steps(table, coeffs, h, constant, state, |j, s| {
                    let v = s.map(|x| x.v);
                    if model::is_diverged(&v) {
                        return false;
                    }
                    rec.step(table.at(j, Stage::End), &v);
                    if O::ACTIVE {
                        observer.step(0, &v);
                    }
                    true
                })
            },
        );
        rec.end_period();
    }
    fn state(&self, _lane: usize) -> State<f64> {
        self.s.map(|x| x.v)
    }
    fn end_period(&mut self, recorded: &[bool]) {
        let recorded = recorded[0]; // one lane
        self.benettin.renormalise(&mut self.s, recorded);
    }
    fn exponent(&self, _lane: usize) -> Option<f64> {
        self.benettin.exponent(self.params.period())
    }
    fn record_start(&mut self, _lane: usize, s: &State<f64>) {
        self.recorder.start(s);
    }
    fn metrics(&self, _lane: usize, record: u32) -> Option<Metrics> {
        let steps = record as u64 * self.rotor.n() as u64;
        self.recorder.finish(steps, &self.params)
    }
}

/// Integrate the points `chain` of one chain (a single point when starting fresh) on the
/// scalar path, from the chain's initial state.
pub fn run_chain<T: LaneFloat>(plan: &Plan, chain: Range<u64>) -> Vec<PointRun> {
    let len = plan.chain_len();
    let c = chain.start / len;
    let first = (chain.start % len) as u32;
    let positions = first..first + (chain.end - chain.start) as u32;
    run_chain_with(
        plan,
        c,
        positions,
        plan.chain_initial(c),
        |params, start| scalar_point::<T>(plan, params, start, &Stop::default()),
    )
}

/// One point with the tangent equations ([`TangentRk4`]).
pub fn run_point_tangent(plan: &Plan, params: &Params, start: State<f64>, stop: &Stop) -> PointRun {
    let t = TangentRk4::new(params, plan.numerics.max_step, start);
    drive_one(&plan.numerics, &mut Stoppable::new(t, stop))
}

/// One point with plain RK4 in precision `T` ([`ScalarRk4`]).
pub fn run_point<T: LaneFloat>(
    plan: &Plan,
    params: &Params,
    start: State<f64>,
    stop: &Stop,
) -> PointRun {
    let s = ScalarRk4::<T>::new(params, plan.numerics.max_step, start);
    drive_one(&plan.numerics, &mut Stoppable::new(s, stop))
}

/// One point on the scalar path: the tangent run with `--lyapunov` (f64 whatever `T`: its
/// hits are the f64 plain run's), else plain RK4 in `T`.
pub fn scalar_point<T: LaneFloat>(
    plan: &Plan,
    params: &Params,
    start: State<f64>,
    stop: &Stop,
) -> PointRun {
    if plan.numerics.lyapunov {
        run_point_tangent(plan, params, start, stop)
    } else {
        run_point::<T>(plan, params, start, stop)
    }
}

/// Cut N-sorted jobs into pools of equal N, largest first (by points x N): a pool is one
/// [`PointQueue`] that any thread's lane group may claim points from.
fn pools(jobs: &[PositionJob]) -> Vec<Range<usize>> {
    let mut out = group_by_n(jobs, usize::MAX, |a, b| a == b);
    out.sort_by_key(|r| std::cmp::Reverse(r.len() as u64 * jobs[r.start].n as u64));
    out
}

/// Integrate a tile with SIMD lane queues: at each position along the chains, the points
/// are cut into pools of equal N ([`pools`]) and run by [`run_pools`].
fn run_tile_simd<T: LaneFloat, const L: usize>(
    plan: &Plan,
    tile: &Tile,
    starts: &[State<f64>],
    stop: &Stop,
) -> Runs {
    run_by_position(plan, tile, starts, |jobs| {
        let runs = run_pools::<T, L>(plan, jobs, stop);
        stop.check()?;
        Ok(runs
            .into_iter()
            .map(|r| r.expect("every point ran"))
            .collect())
    })
}

/// One worker per thread: each takes the next pool not yet started (largest first, so the
/// long ones do not end last), and once none is left helps the pools that still have
/// unclaimed points, so the threads end together; a pool's points are claimed one at a
/// time. Lanes are independent, so which group runs a point does not change its bits.
/// Returns a run per job, `None` for those a stop left unclaimed.
fn run_pools<T: LaneFloat, const L: usize>(
    plan: &Plan,
    jobs: &[PositionJob],
    stop: &Stop,
) -> Vec<Option<PointRun>> {
    let pools = pools(jobs);
    let queues: Vec<PointQueue> = pools
        .iter()
        .map(|r| PointQueue::new(&jobs[r.clone()], stop))
        .collect();
    let unstarted = AtomicUsize::new(0);
    let done: Vec<Vec<(usize, PointRun)>> = (0..rayon::current_num_threads())
        .into_par_iter()
        .map(|_| {
            let mut out = Vec::new();
            let mut run = |p: usize| {
                let (base, n) = (pools[p].start, jobs[pools[p].start].n);
                let runs = run_queue::<T, L>(plan, n, &queues[p]);
                out.extend(runs.into_iter().map(|(i, r)| (base + i, r)));
            };
            loop {
                let p = unstarted.fetch_add(1, Ordering::Relaxed);
                if p >= queues.len() {
                    break;
                }
                run(p);
            }
            for (p, queue) in queues.iter().enumerate() {
                if !queue.is_drained() {
                    run(p);
                }
            }
            out
        })
        .collect();
    let mut runs: Vec<Option<PointRun>> = (0..jobs.len()).map(|_| None).collect();
    for (i, r) in done.into_iter().flatten() {
        runs[i] = Some(r);
    }
    runs
}

/// Fewest points of one N that run as a lane group rather than one by one: a 16-lane group
/// with 3 live lanes still does more useful lane-steps per second than the scalar path (a
/// group's rate over 16, times 3: 1.1e7 against about 6.4e6 per thread for scalar f32 on
/// this project's machine). Omega x K, 96 x 4 (4 points per N): 3.9 s as `len * 3 < 16`
/// (scalar), 1.5 s as a group (`docs/performance.md`).
const MIN_GROUP_POINTS: usize = 3;

/// Run the points of `queue` this thread can claim: `L` at a time in a lane group, or one
/// at a time on the scalar path (which gives the same bits) for a pool of fewer than
/// [`MIN_GROUP_POINTS`] (a lone continuation chain) and for tangent runs.
fn run_queue<T: LaneFloat, const L: usize>(
    plan: &Plan,
    n: u32,
    queue: &PointQueue,
) -> Vec<(usize, PointRun)> {
    if queue.len() < MIN_GROUP_POINTS || plan.numerics.lyapunov {
        std::iter::from_fn(|| queue.claim())
            .map(|i| {
                let j = queue.job(i);
                let run = scalar_point::<T>(plan, &j.params, j.start, queue.stop());
                queue.stop().count(1);
                (i, run)
            })
            .collect()
    } else {
        run_group::<T, L>(&plan.numerics, n, queue)
    }
}

/// SIMD lanes per group: 16 f32 or 16 f64 (one AVX-512 register of f32, two AVX2 ones; two
/// AVX-512 registers of f64). Two or more registers per value keep independent work in
/// flight across each step's long dependency chain; measured against 8 and 32 lanes in
/// `docs/performance.md` ("Sixteen lanes, written out").
pub const LANES_F32: usize = 16;
pub const LANES_F64: usize = 16;

macro_rules! simd_engine {
    ($t:ty, $name:literal, $prec:literal, $lanes:ident, $rate:expr) => {
        impl Engine for CpuEngine<$t> {
            fn info(&self) -> EngineInfo {
                EngineInfo::cpu($name, $prec)
            }
            fn preferred_lanes(&self) -> u64 {
                (rayon::current_num_threads() * $lanes * 256) as u64
            }
            fn rate_hint(&self) -> f64 {
                rayon::current_num_threads() as f64 * $rate
            }
            fn set_stop(&mut self, stop: Stop) {
                self.stop = stop;
            }
            fn run_tile(&mut self, plan: &Plan, tile: &Tile, starts: &[State<f64>]) -> Runs {
                run_tile_simd::<$t, $lanes>(plan, tile, starts, &self.stop)
            }
        }
    };
}

// Lane-steps/s per thread, measured on CI's kind of machine (a 2-core Xeon @ 2.00GHz,
// `results/bench/runs/2026-12-17T0636Z-xeon-2ghz-2c/report.md`, 1-thread rows: 2.46e7 and 6.25e7).
simd_engine!(f64, "cpu", "f64", LANES_F64, 2.5e7);
simd_engine!(f32, "cpu-f32", "f32", LANES_F32, 6.2e7);

/// The straightforward engine: one point at a time per thread, scalar f64 (`cpu-scalar`).
/// The baseline the SIMD engines are measured against, and their bit-for-bit reference.
#[derive(Debug, Default)]
pub struct ScalarEngine {
    pub stop: Stop,
}

impl PointEngine for ScalarEngine {
    const NAME: &'static str = "cpu-scalar";
    const CHAINS_PER_THREAD: u64 = 64;
    // Lane-steps/s per thread on CI's kind of machine: 1.06e7 on 2 threads
    // (`results/bench/runs/2026-12-17T0636Z-xeon-2ghz-2c/report.md`).
    const RATE_PER_THREAD: f64 = 5.3e6;
    fn point(&self, plan: &Plan, params: &Params, start: State<f64>) -> PointRun {
        scalar_point::<f64>(plan, params, start, &self.stop)
    }
    fn stop(&mut self) -> &mut Stop {
        &mut self.stop
    }
}
