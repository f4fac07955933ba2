//! Tangent (variational) integration by forward-mode dual numbers, and the largest Lyapunov
//! exponent by Benettin's method.
//!
//! A [`Dual`] carries a value and its directional derivative. Evaluating the model's one
//! right-hand side ([`crate::model::rhs`]) on duals gives `f(s)` and `J(s) v` together — the
//! analytic Jacobian of the code as written, including the piecewise contact force: `max`
//! takes the derivative of the branch it takes, so the tangent switches exactly where the
//! contact does. Running [`crate::integrate::rk4::step`] on duals integrates the variational
//! equations with the same RK4 steps as the state (the derivative of the RK4 map itself).
//!
//! Benettin: the tangent vector is renormalised every forcing period; the exponent is the mean
//! of `ln |v|` over the recorded periods divided by the period, in units of 1/tau.

use std::ops::{Add, Div, Mul, Neg, Sub};

use crate::model::Real;

/// A value and its derivative along one direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dual<T> {
    pub v: T,
    pub d: T,
}

impl<T: Real> Dual<T> {
    pub fn new(v: T, d: T) -> Self {
        Dual { v, d }
    }
}

impl<T: Real> Add for Dual<T> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Dual {
            v: self.v + o.v,
            d: self.d + o.d,
        }
    }
}
impl<T: Real> Sub for Dual<T> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Dual {
            v: self.v - o.v,
            d: self.d - o.d,
        }
    }
}
impl<T: Real> Mul for Dual<T> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        Dual {
            v: self.v * o.v,
            d: self.d * o.v + self.v * o.d,
        }
    }
}
impl<T: Real> Div for Dual<T> {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        let q = self.v / o.v;
        Dual {
            v: q,
            d: (self.d - q * o.d) / o.v,
        }
    }
}
impl<T: Real> Neg for Dual<T> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Dual {
            v: -self.v,
            d: -self.d,
        }
    }
}

impl<T: Real + PartialOrd> Real for Dual<T> {
    #[inline(always)]
    fn splat(x: f64) -> Self {
        Dual {
            v: T::splat(x),
            d: T::splat(0.0),
        }
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        let r = self.v.sqrt();
        // d sqrt(u) = du / (2 sqrt u); at u = 0 (the journal exactly centred, never reached in
        // practice) the derivative is taken as 0 rather than NaN.
        let d = if r > T::splat(0.0) {
            self.d / (T::splat(2.0) * r)
        } else {
            T::splat(0.0)
        };
        Dual { v: r, d }
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        if self.v > o.v {
            self
        } else {
            o
        }
    }
    /// `(u v + w)' = u v' + u' v + w'`, each product fused into the sum after it.
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        Dual {
            v: self.v.mul_add(a.v, b.v),
            d: self.v.mul_add(a.d, self.d.mul_add(a.v, b.d)),
        }
    }
    /// On the value alone: out of contact the derivative of the clamped force is zero too.
    #[inline(always)]
    fn any_gt(self, o: Self) -> bool {
        self.v.any_gt(o.v)
    }
}

/// Running Benettin sum.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Benettin {
    pub sum_ln: f64,
    pub periods: u32,
}

impl Benettin {
    /// Renormalise the tangent part of `s` to unit length; add `ln |v|` when `record`.
    pub fn renormalise<const N: usize>(&mut self, s: &mut [Dual<f64>; N], record: bool) {
        let norm = s.iter().map(|x| x.d * x.d).sum::<f64>().sqrt();
        if norm > 0.0 && norm.is_finite() {
            for x in s.iter_mut() {
                x.d /= norm;
            }
            if record {
                self.sum_ln += norm.ln();
                self.periods += 1;
            }
        }
    }

    /// The exponent per unit time for renormalisation interval `dt`.
    pub fn exponent(&self, dt: f64) -> Option<f64> {
        (self.periods > 0).then(|| self.sum_ln / (self.periods as f64 * dt))
    }
}

/// A unit start vector spread over all components (deterministic, not aligned with any axis).
pub fn start_vector<const N: usize>() -> [f64; N] {
    let v: [f64; N] = std::array::from_fn(|i| 1.0 + 0.1 * i as f64);
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    v.map(|x| x / n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrate::rk4::{step, Stage};
    use crate::model::{rhs, Coeffs, Params};

    /// Lorenz's system, generic over the arithmetic.
    fn lorenz<T: Real>(y: &[T; 3]) -> [T; 3] {
        let (s, r, b) = (T::splat(10.0), T::splat(28.0), T::splat(8.0 / 3.0));
        [
            s * (y[1] - y[0]),
            y[0] * (r - y[2]) - y[1],
            y[0] * y[1] - b * y[2],
        ]
    }

    #[test]
    fn lorenz_largest_exponent_is_0_906() {
        // sigma 10, rho 28, beta 8/3: published LLE about 0.9056 (e.g. Sprott, "Chaos and
        // Time-Series Analysis", 2003). RK4 h = 0.005, renormalised every 0.5 time units.
        let h = 0.005;
        let v0 = start_vector::<3>();
        let mut y: [Dual<f64>; 3] = std::array::from_fn(|i| Dual::new([1.0, 1.0, 20.0][i], v0[i]));
        let mut b = Benettin::default();
        let steps_per = 100;
        for k in 0..(2000 + 4000) {
            for _ in 0..steps_per {
                y = step(|_: Stage, s| lorenz(s), &y, Dual::splat(h));
            }
            b.renormalise(&mut y, k >= 2000);
        }
        let lle = b.exponent(steps_per as f64 * h).unwrap();
        eprintln!("Lorenz LLE {lle:.4}");
        assert!((lle - 0.9056).abs() < 0.02 * 0.9056, "Lorenz LLE {lle}");
    }

    fn jvp(c: &Coeffs<f64>, s: &[f64; 8], v: &[f64; 8]) -> ([f64; 8], [f64; 8]) {
        let cd: Coeffs<Dual<f64>> = c.map(Dual::splat);
        let sd: [Dual<f64>; 8] = std::array::from_fn(|i| Dual::new(s[i], v[i]));
        let out = rhs(
            &cd,
            Dual::splat(0.3f64.cos()),
            Dual::splat(0.3f64.sin()),
            &sd,
        );
        (out.map(|x| x.v), out.map(|x| x.d))
    }

    #[test]
    fn jacobian_matches_finite_differences_on_both_sides_of_contact() {
        let p = Params::SEED;
        let c = Coeffs::<f64>::new(&p);
        // Out of contact (rho 0.36), in contact (rho 0.57), and just on each side of the
        // switch (rho = 0.5 -/+ 1e-4).
        let states = [
            [0.1, -0.05, 0.3, 0.2, 0.01, -0.02, 0.05, -0.04],
            [0.1, -0.05, 0.45, 0.35, 0.01, -0.02, 0.05, -0.04],
            [
                0.0,
                0.0,
                0.4 * (0.5 - 1e-4) / 0.5,
                0.3 * (0.5 - 1e-4) / 0.5,
                0.02,
                0.01,
                -0.03,
                0.02,
            ],
            [
                0.0,
                0.0,
                0.4 * (0.5 + 1e-4) / 0.5,
                0.3 * (0.5 + 1e-4) / 0.5,
                0.02,
                0.01,
                -0.03,
                0.02,
            ],
        ];
        for s in states {
            for j in 0..8 {
                let mut v = [0.0; 8];
                v[j] = 1.0;
                let (f0, jv) = jvp(&c, &s, &v);
                let e = 1e-6;
                let mut sp = s;
                let mut sm = s;
                sp[j] += e;
                sm[j] -= e;
                let fp = crate::model::rhs(&c, 0.3f64.cos(), 0.3f64.sin(), &sp);
                let fm = crate::model::rhs(&c, 0.3f64.cos(), 0.3f64.sin(), &sm);
                assert_eq!(f0, crate::model::rhs(&c, 0.3f64.cos(), 0.3f64.sin(), &s));
                for i in 0..8 {
                    let fd = (fp[i] - fm[i]) / (2.0 * e);
                    assert!(
                        (fd - jv[i]).abs() < 1e-6 * (1.0 + fd.abs()),
                        "state {s:?}, d f{i}/d s{j}: AD {} FD {fd}",
                        jv[i]
                    );
                }
            }
        }
    }
}
