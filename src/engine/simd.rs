//! SIMD lanes for the CPU engines: `L` parameter points integrated in lockstep, one per lane
//! of a [`Lanes`] bundle, with element-wise arithmetic that LLVM turns into vector
//! instructions (AVX-512F or AVX2 when the processor has it, chosen at run time; SSE2
//! otherwise). The group is a [`PeriodStepper`] of the one point driver, over a
//! [`PointQueue`]: a lane whose point ends (all its periods run, settled early, or diverged)
//! claims the next one of the same N, so no lane idles while a slower point of its group
//! runs, and the groups of several threads can share one queue and end together.
//!
//! Every lane computes exactly the scalar operations of [`crate::model::rhs`] and
//! [`crate::integrate::rk4::step`] in the same order — Rust never fuses a multiply and an add
//! on its own — so the results are bit-for-bit those of the scalar code (tested). A group
//! runs the contact where any of its lanes needs it; where the scalar code skips it, its
//! forces are exactly zero either way (`model::rhs`). Lanes of a
//! group share N (steps per period), hence the forcing table; each has its own coefficients
//! and step. A lane that diverges is frozen (its slot reset to a benign state so it cannot
//! slow the others with infinities) and reported as the scalar engine would. Divergence is
//! `model::is_diverged` lane by lane, written so the all-fine case vectorises.
#![allow(clippy::needless_range_loop)] // index loops over lanes are what LLVM vectorises

use std::sync::atomic::{AtomicUsize, Ordering};

pub use super::lanes::{LaneFloat, Lanes};
use super::metrics::{Accum, Metrics};
use super::run::{drive, PeriodStepper, PointRun, PositionJob, StepObserver, Stop};
use crate::integrate::rk4::{period_steps, ForcingTable, Stage};
use crate::model::{self, Coeffs, Params, Real, State, DIM};
use crate::plan::Numerics;

/// `L` points' coefficients as one bundle: lane `i` of each constant is point `i`'s.
fn gather<T: Real, const L: usize>(cs: &[Coeffs<T>; L]) -> Coeffs<Lanes<T, L>> {
    let arrays = cs.map(|c| c.to_array());
    Coeffs::from_array(std::array::from_fn(|k| {
        Lanes(std::array::from_fn(|i| arrays[i][k]))
    }))
}

/// Points that share N, claimed one at a time by the lanes of one or more [`LaneGroup`]s
/// (on as many threads). Claiming stops once a stop is requested: the lanes then finish
/// the points they hold and the caller gives the tile up.
pub struct PointQueue<'a> {
    jobs: &'a [PositionJob],
    next: AtomicUsize,
    stop: &'a Stop,
}

impl<'a> PointQueue<'a> {
    pub fn new(jobs: &'a [PositionJob], stop: &'a Stop) -> Self {
        PointQueue {
            jobs,
            next: AtomicUsize::new(0),
            stop,
        }
    }

    /// The stop request the queue's lanes answer.
    pub fn stop(&self) -> &Stop {
        self.stop
    }

    /// Points in the queue, claimed or not.
    pub fn len(&self) -> usize {
        self.jobs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.jobs.is_empty()
    }

    /// Whether every point has been claimed (or claiming has stopped).
    pub fn is_drained(&self) -> bool {
        self.stop.is_set() || self.next.load(Ordering::Relaxed) >= self.jobs.len()
    }

    /// The index of the next unclaimed point, now claimed by the caller.
    pub fn claim(&self) -> Option<usize> {
        if self.is_drained() {
            return None;
        }
        let i = self.next.fetch_add(1, Ordering::Relaxed);
        (i < self.jobs.len()).then_some(i)
    }

    pub fn job(&self, i: usize) -> &PositionJob {
        &self.jobs[i]
    }
}

/// Points that share N, run `L` at a time in lockstep: the SIMD [`PeriodStepper`]. A lane
/// whose point ends claims the next one of its [`PointQueue`] ([`PeriodStepper::refill`]),
/// so a settled or diverged point never leaves its lane idle while a slower one runs.
struct LaneGroup<'a, T, const L: usize> {
    table: ForcingTable<T>,
    coeffs: Coeffs<Lanes<T, L>>,
    h: Lanes<T, L>,
    s: [Lanes<T, L>; DIM],
    /// Busy lanes; the padding beyond the group's points starts idle.
    alive: [bool; L],
    lanes: usize,
    n: u32,
    queue: &'a PointQueue<'a>,
    /// The point each of the first `lanes` lanes started with.
    first: [usize; L],
    /// Each lane's point's parameters, and whether its recorded periods have begun.
    params: [Params; L],
    recording: [bool; L],
    metrics: Accum<T, L>,
}

impl<'a, T: LaneFloat, const L: usize> LaneGroup<'a, T, L> {
    /// A group with up to `L` points claimed from `queue`; `None` when none is left.
    #[inline(always)]
    fn new(n: u32, queue: &'a PointQueue<'a>) -> Option<Self> {
        let mut first = [0; L];
        let mut lanes = 0;
        while lanes < L {
            let Some(i) = queue.claim() else { break };
            first[lanes] = i;
            lanes += 1;
        }
        if lanes == 0 {
            return None;
        }
        let job = |i: usize| queue.job(first[i.min(lanes - 1)]); // pad with the last point
        Some(LaneGroup {
            table: ForcingTable::<T>::new(n),
            coeffs: gather::<T, L>(&std::array::from_fn(|i| Coeffs::<T>::new(&job(i).params))),
            h: Lanes(std::array::from_fn(|i| {
                <T as Real>::splat(job(i).params.period() / n as f64)
            })),
            s: std::array::from_fn(|c| {
                Lanes(std::array::from_fn(|i| <T as Real>::splat(job(i).start[c])))
            }),
            alive: std::array::from_fn(|i| i < lanes),
            lanes,
            n,
            queue,
            first,
            params: std::array::from_fn(|i| job(i).params),
            recording: [false; L],
            metrics: Accum::default(),
        })
    }
}

/// After a step: the per-lane divergence test of [`model::is_diverged`]. A lane that fails
/// it is frozen (its slot reset to a benign state so it cannot slow the others with
/// infinities) and reported dead. Returns whether any lane is still live.
#[inline(always)]
fn check_lanes<T: LaneFloat, const L: usize>(
    s: &mut [Lanes<T, L>; DIM],
    alive: &mut [bool; L],
) -> bool {
    let one = T::one();
    // Fast path first, vectorised: the sum of the components is finite, so t - t is 0, if
    // all of them are; a NaN or an infinity anywhere (or a sum that overflows, which the
    // exact test below then clears) makes it NaN. One subtraction per lane, not one per
    // component.
    let mut fine = true;
    #[allow(clippy::eq_op)] // t - t is the finiteness test, on purpose
    for i in 0..L {
        let mut t = s[0].0[i];
        for c in s.iter().skip(1) {
            t = t + c.0[i];
        }
        fine &= (s[2].0[i].abs() < one) & (s[3].0[i].abs() < one) & (t - t == T::zero());
    }
    if fine {
        return true;
    }
    for i in 0..L {
        if model::is_diverged(&lane(s, i)) {
            alive[i] = false;
            for c in s.iter_mut() {
                c.0[i] = T::zero();
            }
        }
    }
    alive.iter().any(|a| *a)
}

impl<T: LaneFloat, const L: usize> PeriodStepper for LaneGroup<'_, T, L> {
    fn lanes(&self) -> usize {
        self.lanes
    }
    fn points(&self) -> usize {
        self.queue.len()
    }
    fn first_point(&self, lane: usize) -> usize {
        self.first[lane]
    }
    #[inline(always)]
    fn advance<O: StepObserver>(&mut self, alive: &mut [bool], observer: &mut O) {
        self.alive[..self.lanes].copy_from_slice(alive);
        let lanes = self.lanes;
        // The metrics run in a period where some live lane records (the others' words are
        // cleared when they begin: `Accum::start`).
        let observe = (0..lanes).any(|i| self.recording[i] && alive[i]);
        let LaneGroup {
            table,
            coeffs,
            metrics,
            ..
        } = self;
        let lane_alive = &mut self.alive;
        period_steps(
            table,
            coeffs,
            self.h,
            Lanes::splat_t,
            &mut self.s,
            #[inline(always)]
            |j, s| {
                let any = check_lanes(s, lane_alive);
                if observe {
                    metrics.step(coeffs, table.at(j, Stage::End), s);
                }
                if O::ACTIVE {
                    for i in (0..lanes).filter(|&i| lane_alive[i]) {
                        observer.step(i, &lane(s, i));
                    }
                }
                any
            },
        );
        if observe {
            self.metrics.end_period();
        }
        alive.copy_from_slice(&self.alive[..self.lanes]);
    }
    fn record_start(&mut self, lane: usize, s: &State<f64>) {
        self.recording[lane] = true;
        self.metrics.start(lane, s);
    }
    fn metrics(&self, lane: usize, record: u32) -> Option<Metrics> {
        let steps = record as u64 * self.n as u64;
        let words = self.metrics.words(lane);
        self.recording[lane].then(|| Metrics::finish(&words, steps, &self.params[lane]))
    }
    #[inline(always)]
    fn state(&self, i: usize) -> State<f64> {
        lane(&self.s, i)
    }
    const F32: bool = T::F32;
    fn stopped(&self) -> bool {
        self.queue.stop.is_set()
    }
    fn point_done(&self) {
        self.queue.stop.count(1);
    }
    fn refill(&mut self, i: usize) -> Option<usize> {
        let p = self.queue.claim()?;
        let job = self.queue.job(p);
        let mut c = self.coeffs.to_array();
        for (k, x) in Coeffs::<T>::new(&job.params)
            .to_array()
            .into_iter()
            .enumerate()
        {
            c[k].0[i] = x;
        }
        self.coeffs = Coeffs::from_array(c);
        self.h.0[i] = <T as Real>::splat(job.params.period() / self.n as f64);
        for (c, x) in self.s.iter_mut().zip(&job.start) {
            c.0[i] = <T as Real>::splat(*x);
        }
        self.alive[i] = true;
        self.params[i] = job.params;
        self.recording[i] = false;
        Some(p)
    }
}

/// Lane `i` of a bundle of states.
#[inline(always)]
fn lane<T: LaneFloat, const L: usize>(s: &[Lanes<T, L>; DIM], i: usize) -> State<f64> {
    std::array::from_fn(|c| s[c].0[i].to_f64().unwrap())
}

/// The lane group's integration, generic; compiled three times (baseline, AVX2, AVX-512F).
#[inline(always)]
fn run_group_inner<T: LaneFloat, const L: usize>(
    numerics: &Numerics,
    n: u32,
    queue: &PointQueue,
) -> Vec<(usize, PointRun)> {
    match LaneGroup::<T, L>::new(n, queue) {
        Some(mut group) => drive(numerics, &mut group),
        None => Vec::new(),
    }
}

impl<T: Real, const L: usize> Lanes<T, L> {
    #[inline(always)]
    fn splat_t(x: T) -> Self {
        Lanes([x; L])
    }
}

/// `run_group_inner` compiled for a target feature (the same code, vector instructions).
macro_rules! with_feature {
    ($f:ident, $feature:literal) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $feature)]
        unsafe fn $f<T: LaneFloat, const L: usize>(
            numerics: &Numerics,
            n: u32,
            queue: &PointQueue,
        ) -> Vec<(usize, PointRun)> {
            run_group_inner::<T, L>(numerics, n, queue)
        }
    };
}

// FMA named with each: the lanes' `mul_add` must be the vector instruction, not a libm call.
with_feature!(run_group_avx512, "avx512f,fma");
with_feature!(run_group_avx2, "avx2,fma");

/// Integrate points of `queue` (which share `n` steps per period), each from its own start,
/// `L` at a time (a lane whose point ends claims the next) until the queue is drained; one
/// run per point this group ran, with its index in the queue, in index order.
pub fn run_group<T: LaneFloat, const L: usize>(
    numerics: &Numerics,
    n: u32,
    queue: &PointQueue,
) -> Vec<(usize, PointRun)> {
    #[cfg(target_arch = "x86_64")]
    {
        let fma = std::is_x86_feature_detected!("fma");
        if fma && std::is_x86_feature_detected!("avx512f") {
            // SAFETY: the processor has AVX-512F and FMA (checked just above).
            return unsafe { run_group_avx512::<T, L>(numerics, n, queue) };
        }
        if fma && std::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2 and FMA (checked just above).
            return unsafe { run_group_avx2::<T, L>(numerics, n, queue) };
        }
    }
    run_group_inner::<T, L>(numerics, n, queue)
}
