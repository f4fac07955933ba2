//! SIMD lanes for the CPU engines: `L` parameter points integrated in lockstep, one per lane
//! of a [`Lanes`] bundle, with element-wise arithmetic that LLVM turns into vector
//! instructions (AVX2 when the processor has it, chosen at run time; SSE2 otherwise).
//!
//! Every lane computes exactly the scalar operations of [`crate::model::rhs`] and
//! [`crate::integrate::rk4::step`] in the same order — Rust never fuses a multiply and an add
//! on its own — so the results are bit-for-bit those of the scalar code (tested). Lanes of a
//! group share N (steps per period), hence the forcing table; each has its own coefficients
//! and step. A lane that diverges is frozen (its slot reset to a benign state so it cannot
//! slow the others with infinities) and reported as the scalar engine would.
#![allow(clippy::needless_range_loop)] // index loops over lanes are what LLVM vectorises

use std::ops::{Add, Div, Mul, Neg, Sub};

use num_traits::Float;

use crate::integrate::rk4::{step, ForcingTable};
use crate::model::{self, Coeffs, Params, Real, State, DIM};
use crate::plan::Numerics;
use crate::section::PointRun;

/// `L` values of `T`, operated on element-wise.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(transparent)]
pub struct Lanes<T, const L: usize>(pub [T; L]);

macro_rules! lanes_op {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<T: Real, const L: usize> $tr for Lanes<T, L> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                let mut r = self.0;
                for i in 0..L {
                    r[i] = self.0[i] $op o.0[i];
                }
                Lanes(r)
            }
        }
    };
}
lanes_op!(Add, add, +);
lanes_op!(Sub, sub, -);
lanes_op!(Mul, mul, *);
lanes_op!(Div, div, /);

impl<T: Real, const L: usize> Neg for Lanes<T, L> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        let mut r = self.0;
        for v in r.iter_mut() {
            *v = -*v;
        }
        Lanes(r)
    }
}

impl<T: Real, const L: usize> Real for Lanes<T, L> {
    #[inline(always)]
    fn splat(x: f64) -> Self {
        Lanes([T::splat(x); L])
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        let mut r = self.0;
        for v in r.iter_mut() {
            *v = v.sqrt();
        }
        Lanes(r)
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        let mut r = self.0;
        for i in 0..L {
            r[i] = self.0[i].max(o.0[i]);
        }
        Lanes(r)
    }
}

/// Lanes of a float type that can also answer per-lane questions.
pub trait LaneFloat: Real + Float + Send + Sync + 'static {}
impl LaneFloat for f32 {}
impl LaneFloat for f64 {}

fn gather<T: Real, const L: usize>(cs: &[Coeffs<T>; L]) -> Coeffs<Lanes<T, L>> {
    let f = |get: fn(&Coeffs<T>) -> T| Lanes(std::array::from_fn(|i| get(&cs[i])));
    Coeffs {
        two_zeta_r: f(|c| c.two_zeta_r),
        r2: f(|c| c.r2),
        r2_over_gamma: f(|c| c.r2_over_gamma),
        r2_w: f(|c| c.r2_w),
        u_omega2: f(|c| c.u_omega2),
        c_mag: f(|c| c.c_mag),
        p: f(|c| c.p),
        d: f(|c| c.d),
        alpha: f(|c| c.alpha),
        k: f(|c| c.k),
        mu_k: f(|c| c.mu_k),
        clearance: f(|c| c.clearance),
    }
}

/// One point of a lane group.
#[derive(Debug, Clone, Copy)]
pub struct LaneJob {
    pub params: Params,
    pub start: State<f64>,
}

/// The lane group's integration, generic; compiled twice (baseline and AVX2).
#[inline(always)]
fn run_group_inner<T: LaneFloat, const L: usize>(
    numerics: &Numerics,
    n: u32,
    jobs: &[LaneJob],
) -> Vec<PointRun> {
    assert!(!jobs.is_empty() && jobs.len() <= L);
    let job = |i: usize| &jobs[i.min(jobs.len() - 1)]; // pad with the last point
    let table = ForcingTable::<T>::new(n);
    let coeffs = gather::<T, L>(&std::array::from_fn(|i| Coeffs::<T>::new(&job(i).params)));
    let h = Lanes::<T, L>(std::array::from_fn(|i| {
        <T as Real>::splat(job(i).params.period() / n as f64)
    }));
    let mut s: [Lanes<T, L>; DIM] = std::array::from_fn(|c| {
        Lanes(std::array::from_fn(|i| <T as Real>::splat(job(i).start[c])))
    });
    let lane = |s: &[Lanes<T, L>; DIM], i: usize| -> State<f64> {
        std::array::from_fn(|c| s[c].0[i].to_f64().unwrap())
    };

    let mut alive = [true; L];
    let mut live = jobs.len();
    for a in alive.iter_mut().skip(jobs.len()) {
        *a = false;
    }
    let mut runs: Vec<PointRun> = (0..jobs.len())
        .map(|_| PointRun {
            hits: Vec::with_capacity(numerics.record as usize),
            diverged_at: None,
            final_state: [0.0; DIM],
            lyapunov: None,
        })
        .collect();
    let total = numerics.transient + numerics.record;
    let one = T::one();
    for period in 0..total {
        if live == 0 {
            break;
        }
        let start = s;
        for j in 0..n {
            s = step(
                #[inline(always)]
                |stage, y| {
                    let (c, sn) = table.at(j, stage);
                    model::rhs(&coeffs, Lanes::splat_t(c), Lanes::splat_t(sn), y)
                },
                &s,
                h,
            );
            // Per-lane divergence test, as model::is_diverged. Fast path first, vectorised:
            // x - x is 0 for finite x and NaN otherwise, so the sum is 0 iff all are finite.
            let mut fine = true;
            #[allow(clippy::eq_op)] // x - x is the finiteness test, on purpose
            for i in 0..L {
                let mut t = s[0].0[i] - s[0].0[i];
                for c in s.iter().skip(1) {
                    t = t + (c.0[i] - c.0[i]);
                }
                fine &= (s[2].0[i].abs() < one) & (s[3].0[i].abs() < one) & (t == T::zero());
            }
            if fine {
                continue;
            }
            for i in 0..L {
                if !alive[i] {
                    continue;
                }
                let ok = s[2].0[i].abs() < one
                    && s[3].0[i].abs() < one
                    && (0..DIM).all(|c| s[c].0[i].is_finite());
                if !ok {
                    alive[i] = false;
                    live -= 1;
                    if i < jobs.len() {
                        runs[i].diverged_at = Some(period);
                        runs[i].final_state = lane(&start, i);
                    }
                }
            }
            if live < jobs.len() {
                // Frozen lanes get a benign state so they cannot produce slow infinities.
                for (i, a) in alive.iter().enumerate() {
                    if !a {
                        for c in s.iter_mut() {
                            c.0[i] = T::zero();
                        }
                    }
                }
            }
        }
        if period >= numerics.transient {
            for (i, run) in runs.iter_mut().enumerate() {
                if alive[i] {
                    run.hits.push(lane(&s, i));
                }
            }
        }
    }
    for (i, run) in runs.iter_mut().enumerate() {
        if alive[i] {
            run.final_state = lane(&s, i);
        }
    }
    runs
}

impl<T: Real, const L: usize> Lanes<T, L> {
    #[inline(always)]
    fn splat_t(x: T) -> Self {
        Lanes([x; L])
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn run_group_avx512<T: LaneFloat, const L: usize>(
    numerics: &Numerics,
    n: u32,
    jobs: &[LaneJob],
) -> Vec<PointRun> {
    run_group_inner::<T, L>(numerics, n, jobs)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn run_group_avx2<T: LaneFloat, const L: usize>(
    numerics: &Numerics,
    n: u32,
    jobs: &[LaneJob],
) -> Vec<PointRun> {
    run_group_inner::<T, L>(numerics, n, jobs)
}

/// Integrate up to `L` points that share `n` steps per period, each from its own start.
pub fn run_group<T: LaneFloat, const L: usize>(
    numerics: &Numerics,
    n: u32,
    jobs: &[LaneJob],
) -> Vec<PointRun> {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx512f") {
            // SAFETY: the processor has AVX-512F (checked just above).
            return unsafe { run_group_avx512::<T, L>(numerics, n, jobs) };
        }
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2 (checked just above).
            return unsafe { run_group_avx2::<T, L>(numerics, n, jobs) };
        }
    }
    run_group_inner::<T, L>(numerics, n, jobs)
}
