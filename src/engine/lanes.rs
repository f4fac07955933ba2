//! Lane bundles: `L` values of a float operated on element-wise, the arithmetic of the SIMD
//! engines ([`super::simd`]) and of the orbit metrics' accumulators ([`super::metrics`]).
//! LLVM turns the element loops into vector instructions; each lane computes exactly the
//! scalar operations, so a bundle's lanes give the scalar code's bits.
#![allow(clippy::needless_range_loop)] // index loops over lanes are what LLVM vectorises

use std::ops::{Add, Div, Mul, Neg, Sub};

use num_traits::Float;

use crate::model::Real;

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
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        let mut r = self.0;
        for i in 0..L {
            r[i] = self.0[i].mul_add(a.0[i], b.0[i]);
        }
        Lanes(r)
    }
    #[inline(always)]
    fn any_gt(self, o: Self) -> bool {
        let mut any = false;
        for i in 0..L {
            any |= self.0[i].any_gt(o.0[i]);
        }
        any
    }
}

/// Lanes of a float type that can also answer per-lane questions.
pub trait LaneFloat: Real + Float + Send + Sync + 'static {
    /// Is this f32 (the precision the early-exit test compares in)?
    const F32: bool;
}
impl LaneFloat for f32 {
    const F32: bool = true;
}
impl LaneFloat for f64 {
    const F32: bool = false;
}
