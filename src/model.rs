//! The rotor model of `shared/MODEL.md`: parameters, their validity, and the right-hand side.
//!
//! This is the one CPU copy of the physics. Every CPU integrator calls [`rhs`], which is
//! generic over the arithmetic, so the f64 engines, the f32 twin of the GPU, the SIMD lanes
//! and the dual numbers of the tangent runs share one formula. Its GPU twins:
//! `shaders/model.wgsl` (`rhs`, `magnet_pair`, `is_diverged`, line by line) and the dual form
//! `drhs`/`dmagnet` in `shaders/tangent.wgsl`; `tests/gpu/` pins both to this file (`probe.rs` the dual one).
//!
//! The right-hand side does not take time: it takes the forcing phase as `(cos, sin)` of
//! `Omega tau`. Integrators derive that phase from an integer step counter (fixed step) or
//! from the time since the last section (adaptive), never from a long float clock.
//!
//! Parameters are turned once per point into [`Coeffs`], the derived constants the
//! right-hand side needs (`r^2`, `c = 1/(4(P-1))`, ...), so the inner loop does no divisions
//! that depend only on parameters.

use std::ops::{Add, Div, Mul, Neg, Sub};

use serde::{Deserialize, Serialize};

/// The arithmetic the right-hand side needs: f32, f64, and the SIMD lane bundles of
/// `engine::simd` (element-wise, so every lane computes exactly what the scalar code does).
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    fn splat(x: f64) -> Self;
    fn sqrt(self) -> Self;
    /// IEEE maxNum for non-NaN inputs.
    fn max(self, other: Self) -> Self;
    /// `self * a + b` rounded once (IEEE fusedMultiplyAdd), so every target gets the same
    /// bits: the processor's FMA instruction where the caller runs under [`with_fma`] (or the
    /// target has it), the C library's exact `fma` otherwise.
    fn mul_add(self, a: Self, b: Self) -> Self;
    /// Whether `self > other` in any lane (the one comparison `rhs` branches on: a branch
    /// skipped only when every lane agrees keeps the lanes in lockstep).
    fn any_gt(self, other: Self) -> bool;
}

/// Run `f` compiled for the processor's fused multiply-add when it has one (x86-64 checks at
/// run time; the baseline x86-64 target has none, and there `f32::mul_add` is a libm call).
/// Everything `f` calls that is `#[inline(always)]` is compiled into the FMA copy; the result
/// is the same bits either way, only faster.
#[inline(always)]
pub fn with_fma<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("fma") {
            // SAFETY: the processor has FMA (checked just above).
            return unsafe { fma_x86(f) };
        }
    }
    f()
}

/// [`with_fma`]'s copy of `f` with the FMA instructions enabled.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "fma")]
unsafe fn fma_x86<R>(f: impl FnOnce() -> R) -> R {
    f()
}

/// [`Real`] for a primitive float: its own arithmetic, `max` written as a comparison (IEEE
/// maxNum for non-NaN inputs, the same on every target and in the shader).
macro_rules! real_float {
    ($t:ty) => {
        impl Real for $t {
            #[inline(always)]
            fn splat(x: f64) -> Self {
                x as $t
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline(always)]
            fn max(self, o: Self) -> Self {
                if self > o {
                    self
                } else {
                    o
                }
            }
            #[inline(always)]
            fn mul_add(self, a: Self, b: Self) -> Self {
                <$t>::mul_add(self, a, b)
            }
            #[inline(always)]
            fn any_gt(self, o: Self) -> bool {
                self > o
            }
        }
    };
}

real_float!(f64);
real_float!(f32);

/// Number of state components: `[xD, yD, xJ, yJ, xD', yD', xJ', yJ']`.
pub const DIM: usize = 8;

/// Names of the state components, in state order (used in files and plots).
pub const STATE_NAMES: [&str; DIM] = ["xd", "yd", "xj", "yj", "vxd", "vyd", "vxj", "vyj"];

/// Index of a state component by name (`xj`).
pub fn state_index(name: &str) -> Option<usize> {
    STATE_NAMES.iter().position(|n| *n == name)
}

/// Index of the component an initial-state axis sets (`xj0` -> 2).
pub fn state_axis_index(name: &str) -> Option<usize> {
    state_index(name.strip_suffix('0')?)
}

/// The names of the initial-state axes, for messages.
pub fn state_axis_names() -> String {
    STATE_NAMES.map(|n| format!("{n}0")).join(", ")
}

/// A state vector.
pub type State<T> = [T; DIM];

/// The twelve model parameters, by the names of MODEL.md, in this fixed order.
pub const PARAM_NAMES: [&str; 12] = [
    "omega",
    "mu",
    "k",
    "u",
    "w",
    "gamma",
    "alpha",
    "zeta",
    "freq_ratio",
    "p",
    "d",
    "clearance",
];

/// One parameter point. Field names match MODEL.md; defaults are the seed values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    /// Speed parameter Omega = omega / omega_n (forcing frequency).
    pub omega: f64,
    /// Coulomb friction coefficient of the journal on the auxiliary bearing.
    pub mu: f64,
    /// Stiffness ratio K: auxiliary contact stiffness / magnetic bearing linear stiffness.
    pub k: f64,
    /// Unbalance U = u / g0.
    pub u: f64,
    /// Gravity parameter W.
    pub w: f64,
    /// Journal mass / half disk mass.
    pub gamma: f64,
    /// Geometric coupling of the magnet pairs.
    pub alpha: f64,
    /// Disk damping ratio.
    pub zeta: f64,
    /// omega_n / omega_r.
    pub freq_ratio: f64,
    /// Proportional gain P (> 1).
    pub p: f64,
    /// Derivative gain D.
    pub d: f64,
    /// Auxiliary bearing clearance / g0.
    pub clearance: f64,
}

impl Default for Params {
    fn default() -> Self {
        Self::SEED
    }
}

/// Why a parameter value is rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("unknown parameter '{0}' (known: {names})", names = PARAM_NAMES.join(", "))]
    Unknown(String),
    #[error("parameter '{name}' = {value} is out of range: allowed {range}")]
    OutOfRange {
        name: &'static str,
        value: f64,
        range: &'static str,
    },
}

impl Params {
    /// The seed paper's values (MODEL.md, "Parameters"): mu = 0.2 and K = 2.5 when fixed,
    /// Omega = 0.75 (the value of the seed's mu and K sweeps).
    pub const SEED: Params = Params {
        omega: 0.75,
        mu: 0.2,
        k: 2.5,
        u: 0.05,
        w: 0.0,
        gamma: 0.2,
        alpha: 0.24,
        zeta: 0.001,
        freq_ratio: 1.5,
        p: 1.1,
        d: 0.03,
        clearance: 0.5,
    };

    /// Index of a parameter name in [`PARAM_NAMES`].
    pub fn index_of(name: &str) -> Result<usize, ParamError> {
        PARAM_NAMES
            .iter()
            .position(|n| *n == name)
            .ok_or_else(|| ParamError::Unknown(name.to_string()))
    }

    /// Value by index in [`PARAM_NAMES`].
    pub fn get(&self, index: usize) -> f64 {
        self.as_array()[index]
    }

    /// Set by index in [`PARAM_NAMES`].
    pub fn set(&mut self, index: usize, value: f64) {
        let mut a = self.as_array();
        a[index] = value;
        *self = Self::from_array(a);
    }

    /// All values in [`PARAM_NAMES`] order.
    pub fn as_array(&self) -> [f64; 12] {
        [
            self.omega,
            self.mu,
            self.k,
            self.u,
            self.w,
            self.gamma,
            self.alpha,
            self.zeta,
            self.freq_ratio,
            self.p,
            self.d,
            self.clearance,
        ]
    }

    /// Inverse of [`Params::as_array`].
    pub fn from_array(a: [f64; 12]) -> Self {
        Params {
            omega: a[0],
            mu: a[1],
            k: a[2],
            u: a[3],
            w: a[4],
            gamma: a[5],
            alpha: a[6],
            zeta: a[7],
            freq_ratio: a[8],
            p: a[9],
            d: a[10],
            clearance: a[11],
        }
    }

    /// Check one value against MODEL.md's "Validity" section.
    pub fn check_value(name: &'static str, value: f64) -> Result<(), ParamError> {
        let bad = |range| Err(ParamError::OutOfRange { name, value, range });
        if !value.is_finite() {
            return bad("a finite number");
        }
        match name {
            "p" if value <= 1.0 => bad("p > 1 (c = 1/(4(P-1)) divides by P-1)"),
            "gamma" if value <= 0.0 => bad("gamma > 0"),
            "freq_ratio" if value <= 0.0 => bad("freq_ratio > 0"),
            "omega" if value <= 0.0 => bad("omega > 0"),
            "mu" if value < 0.0 => bad("mu >= 0"),
            "k" if value < 0.0 => bad("k >= 0"),
            "zeta" if value < 0.0 => bad("zeta >= 0"),
            "clearance" if !(0.0..1.0).contains(&value) => bad("0 <= clearance < 1"),
            _ => Ok(()),
        }
    }

    /// Validate every parameter; the error names the first one out of range.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (name, v) in PARAM_NAMES.iter().zip(self.as_array()) {
            Self::check_value(name, v)?;
        }
        Ok(())
    }

    /// Forcing period T = 2 pi / Omega.
    pub fn period(&self) -> f64 {
        std::f64::consts::TAU / self.omega
    }
}

/// Constants derived from [`Params`] once per point; what [`rhs`] and the shader consume.
///
/// `#[repr(C)]` and `Pod` in its f32 form so it doubles as the GPU's per-lane parameter record
/// (`Coeffs` in `shaders/model.wgsl`, inside `Lane` of `shaders/rk4.wgsl`; layouts checked by
/// `tests/shaders.rs`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Coeffs<T> {
    /// 2 zeta r: disk damping.
    pub two_zeta_r: T,
    /// r^2 = (omega_r / omega_n)^2: shaft stiffness seen by the disk.
    pub r2: T,
    /// r^2 / gamma: shaft stiffness seen by the journal.
    pub r2_over_gamma: T,
    /// r^2 W: gravity.
    pub r2_w: T,
    /// U Omega^2: unbalance forcing amplitude.
    pub u_omega2: T,
    /// c = 1 / (4 (P - 1)): magnetic force scale.
    pub c_mag: T,
    /// P: proportional gain.
    pub p: T,
    /// D: derivative gain.
    pub d: T,
    /// alpha: X/Y coupling.
    pub alpha: T,
    /// K: contact stiffness.
    pub k: T,
    /// mu K: friction stiffness.
    pub mu_k: T,
    /// c_a: auxiliary bearing clearance.
    pub clearance: T,
}

// SAFETY-free Pod: Coeffs<f32> is 12 f32 with repr(C), no padding.
unsafe impl bytemuck::Zeroable for Coeffs<f32> {}
unsafe impl bytemuck::Pod for Coeffs<f32> {}

impl<T: Real> Coeffs<T> {
    /// Derive in f64 and round once to `T`, so f32 and f64 engines see the same parameters
    /// up to one rounding.
    pub fn new(p: &Params) -> Self {
        let r = 1.0 / p.freq_ratio;
        let r2 = r * r;
        let c = |x: f64| T::splat(x);
        Coeffs {
            two_zeta_r: c(2.0 * p.zeta * r),
            r2: c(r2),
            r2_over_gamma: c(r2 / p.gamma),
            r2_w: c(r2 * p.w),
            u_omega2: c(p.u * p.omega * p.omega),
            c_mag: c(1.0 / (4.0 * (p.p - 1.0))),
            p: c(p.p),
            d: c(p.d),
            alpha: c(p.alpha),
            k: c(p.k),
            mu_k: c(p.mu * p.k),
            clearance: c(p.clearance),
        }
    }
}

impl<T> Coeffs<T> {
    /// Inverse of [`Coeffs::to_array`].
    pub fn from_array(a: [T; 12]) -> Self {
        let [two_zeta_r, r2, r2_over_gamma, r2_w, u_omega2, c_mag, p, d, alpha, k, mu_k, clearance] =
            a;
        Coeffs {
            two_zeta_r,
            r2,
            r2_over_gamma,
            r2_w,
            u_omega2,
            c_mag,
            p,
            d,
            alpha,
            k,
            mu_k,
            clearance,
        }
    }
}

impl<T: Copy> Coeffs<T> {
    /// The constants in field order.
    pub fn to_array(&self) -> [T; 12] {
        [
            self.two_zeta_r,
            self.r2,
            self.r2_over_gamma,
            self.r2_w,
            self.u_omega2,
            self.c_mag,
            self.p,
            self.d,
            self.alpha,
            self.k,
            self.mu_k,
            self.clearance,
        ]
    }

    /// The same constants in another arithmetic (dual numbers, SIMD lanes, ...).
    pub fn map<U>(&self, f: impl Fn(T) -> U) -> Coeffs<U> {
        Coeffs::from_array(self.to_array().map(f))
    }
}

/// Magnetic bearing force pair along one axis: returns `(F+, F-)` for displacement `x` and
/// velocity `v` (MODEL.md: `F+ = c (1 - P x - D v)^2 / (1 - x)^2`, `F- = c (1 + P x + D v)^2 /
/// (1 + x)^2`).
#[inline(always)]
fn magnet_pair<T: Real>(c: &Coeffs<T>, x: T, v: T) -> (T, T) {
    let one = T::splat(1.0);
    let ctrl = c.p.mul_add(x, c.d * v);
    let num_p = one - ctrl;
    let num_m = one + ctrl;
    let den_p = one - x;
    let den_m = one + x;
    // One shared reciprocal instead of two divisions (divisions dominate the step's cost).
    let inv = one / (den_p * den_m);
    let qp = num_p * den_m * inv;
    let qm = num_m * den_p * inv;
    (c.c_mag * qp * qp, c.c_mag * qm * qm)
}

/// The magnetic bearing force `(FX, FY)` on the journal, with the X/Y coupling (MODEL.md).
/// Each `a * b + c` is one fused multiply-add (`Real::mul_add`), here and in the shader's
/// `fma()`: one rounding fewer, and the hardware's single instruction.
#[inline(always)]
pub fn magnet_force<T: Real>(c: &Coeffs<T>, xj: T, yj: T, vxj: T, vyj: T) -> (T, T) {
    let (fxp, fxm) = magnet_pair(c, xj, vxj);
    let (fyp, fym) = magnet_pair(c, yj, vyj);
    let fx = (c.alpha * xj).mul_add(fyp + fym, fxp - fxm);
    let fy = (c.alpha * yj).mul_add(fxp + fxm, fyp - fym);
    (fx, fy)
}

/// Whether any lane at `rho2 = xJ^2 + yJ^2` may be in contact with a nonzero force: false
/// only where [`contact`] gives exactly zero in every lane (K = 0, or rho well inside c_a).
#[inline(always)]
fn may_touch<T: Real>(c: &Coeffs<T>, rho2: T) -> bool {
    let near = c.clearance * c.clearance * T::splat(0.999);
    (c.k * rho2).any_gt(c.k * near)
}

/// The auxiliary bearing's force on the journal at `rho2 = xJ^2 + yJ^2`: piecewise-linear
/// contact with Coulomb friction. Direction cosines come from x/rho and y/rho (never
/// atan(y/x), which loses the quadrant). Written without a branch so SIMD lanes and GPU
/// invocations run it alike: the penetration is clamped at zero, which zeroes both forces
/// out of contact (exactly, as the branch would), and rho is kept off zero so the cosines
/// stay finite there.
#[inline(always)]
fn contact<T: Real>(c: &Coeffs<T>, xj: T, yj: T, rho2: T) -> (T, T) {
    let rho = rho2.sqrt();
    let pen = (rho - c.clearance).max(T::splat(0.0));
    let inv_rho = T::splat(1.0) / rho.max(T::splat(1e-30));
    let cos_psi = xj * inv_rho;
    let sin_psi = yj * inv_rho;
    let fn_ = c.k * pen;
    let ft = c.mu_k * pen;
    let fax = ft.mul_add(sin_psi, -(fn_ * cos_psi));
    let fay = (-fn_).mul_add(sin_psi, -(ft * cos_psi));
    (fax, fay)
}

/// The right-hand side `s' = f(s)` at forcing phase `(cos Omega tau, sin Omega tau)`.
///
/// Signs exactly as in MODEL.md (including `+ alpha` coupling and the friction direction).
#[inline(always)]
pub fn rhs<T: Real>(c: &Coeffs<T>, cos_ph: T, sin_ph: T, s: &State<T>) -> State<T> {
    let [xd, yd, xj, yj, vxd, vyd, vxj, vyj] = *s;

    let (fx, fy) = magnet_force(c, xj, yj, vxj, vyj);

    // Auxiliary bearing: piecewise-linear contact with Coulomb friction, whose forces are
    // exactly zero out of contact or where K = 0, so the contact's square root and division
    // are skipped when every lane is out of it (docs/performance.md, "Skipping the
    // contact": -12 % on the seed's K sweep in `cpu-f32`). The test
    // is conservative (rho^2 against 0.999 c^2: rounding cannot hide a contact from it), so
    // a skipped step computes the same bits as one that runs `contact`.
    let rho2 = xj.mul_add(xj, yj * yj);
    let (fax, fay) = if may_touch(c, rho2) {
        contact(c, xj, yj, rho2)
    } else {
        (T::splat(0.0), T::splat(0.0))
    };

    let dx = xd - xj;
    let dy = yd - yj;
    let damp_x = (-c.two_zeta_r).mul_add(vxd, -(c.r2 * dx));
    let damp_y = (-c.two_zeta_r).mul_add(vyd, -(c.r2 * dy)) - c.r2_w;
    let axd = c.u_omega2.mul_add(cos_ph, damp_x);
    let ayd = c.u_omega2.mul_add(sin_ph, damp_y);
    let axj = c.r2_over_gamma.mul_add(dx, fx + fax);
    let ayj = c.r2_over_gamma.mul_add(dy, fy + fay) - c.r2_w;

    [vxd, vyd, vxj, vyj, axd, ayd, axj, ayj]
}

/// Has the point diverged? The journal at a magnet pole (|xJ| >= 1 or |yJ| >= 1) or a
/// non-finite state (MODEL.md, "Validity and failure").
#[inline(always)]
pub fn is_diverged<T: num_traits::Float>(s: &State<T>) -> bool {
    let one = T::one();
    !(s[2].abs() < one && s[3].abs() < one) || s.iter().any(|x| !x.is_finite())
}

/// The default initial state: xJ = 0.01, everything else 0 (off-centre so the unstable
/// centred equilibrium is left at once).
pub const DEFAULT_INITIAL: State<f64> = [0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rhs_matches_model_md_written_out() {
        // An off-centre state in contact (rho > clearance), evaluated against MODEL.md's
        // equations typed in directly, independently of Coeffs.
        let p = Params::SEED;
        let s = [0.1, -0.2, 0.45, 0.3, 0.01, -0.02, 0.05, -0.04];
        let (ct, st) = (0.3f64.cos(), 0.3f64.sin());
        let got = rhs(&Coeffs::<f64>::new(&p), ct, st, &s);

        let r = 1.0 / p.freq_ratio;
        let cc = 1.0 / (4.0 * (p.p - 1.0));
        let (xd, yd, xj, yj, vxd, vyd, vxj, vyj) = (s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7]);
        let fxp = cc * (1.0 - p.p * xj - p.d * vxj).powi(2) / (1.0 - xj).powi(2);
        let fxm = cc * (1.0 + p.p * xj + p.d * vxj).powi(2) / (1.0 + xj).powi(2);
        let fyp = cc * (1.0 - p.p * yj - p.d * vyj).powi(2) / (1.0 - yj).powi(2);
        let fym = cc * (1.0 + p.p * yj + p.d * vyj).powi(2) / (1.0 + yj).powi(2);
        let fx = fxp - fxm + p.alpha * xj * (fyp + fym);
        let fy = fyp - fym + p.alpha * yj * (fxp + fxm);
        let rho = (xj * xj + yj * yj).sqrt();
        let eps = rho - p.clearance;
        assert!(eps > 0.0, "test state must be in contact");
        let psi = yj.atan2(xj);
        let fax = -p.k * eps * psi.cos() + p.mu * p.k * eps * psi.sin();
        let fay = -p.k * eps * psi.sin() - p.mu * p.k * eps * psi.cos();
        let want = [
            vxd,
            vyd,
            vxj,
            vyj,
            -2.0 * p.zeta * r * vxd - r * r * (xd - xj) + p.u * p.omega.powi(2) * ct,
            -2.0 * p.zeta * r * vyd - r * r * (yd - yj) - r * r * p.w + p.u * p.omega.powi(2) * st,
            fx + fax - (r * r / p.gamma) * (xj - xd),
            fy + fay - (r * r / p.gamma) * (yj - yd) - r * r * p.w,
        ];
        for i in 0..DIM {
            assert!(
                (got[i] - want[i]).abs() < 1e-12,
                "component {i}: {} vs {}",
                got[i],
                want[i]
            );
        }
    }

    #[test]
    fn mul_add_is_fused_with_and_without_the_fma_build() {
        // (1 + 2^-12)^2 = 1 + 2^-11 + 2^-24: the 2^-24 is lost when the product is rounded
        // first, kept when fused.
        let a = 1.0f32 + 2f32.powi(-12);
        let c = -(1.0f32 + 2f32.powi(-11));
        assert_eq!(a * a + c, 0.0);
        assert_eq!(Real::mul_add(a, a, c), 2f32.powi(-24));
        assert_eq!(with_fma(|| Real::mul_add(a, a, c)), 2f32.powi(-24));
        // The right-hand side: the same bits in the FMA copy and in the plain one.
        let s = [0.1f32, -0.2, 0.45, 0.3, 0.01, -0.02, 0.05, -0.04];
        let co = Coeffs::<f32>::new(&Params::SEED);
        let plain = rhs(&co, 0.3, 0.9, &s);
        let fused = with_fma(|| rhs(&co, 0.3, 0.9, &s));
        assert_eq!(plain.map(f32::to_bits), fused.map(f32::to_bits));
    }

    #[test]
    fn no_contact_inside_clearance() {
        let mut p = Params::SEED;
        let s = [0.0, 0.0, 0.2, 0.1, 0.0, 0.0, 0.0, 0.0];
        let a = rhs(&Coeffs::<f64>::new(&p), 1.0, 0.0, &s);
        p.k = 0.0;
        p.mu = 0.0;
        let b = rhs(&Coeffs::<f64>::new(&p), 1.0, 0.0, &s);
        assert_eq!(a, b);
    }

    /// Where `rhs` skips `contact`, running it would have given exactly zero forces, so the
    /// skip changes no bit: checked in f32 and f64 on 801 radii within 0.1 % of the
    /// clearance (where rounding could hide a contact from a test that is not conservative),
    /// in 64 directions, and with K = 0 (nothing ever runs) and K = 1e-6.
    fn contact_skip_changes_no_bit<T: Real + num_traits::Float + std::fmt::Debug>() {
        let mut p = Params::SEED;
        for k in [0.0, 1e-6, 2.5, 5.0] {
            p.k = k;
            let c = Coeffs::<T>::new(&p);
            let (mut skipped, mut ran) = (0, 0);
            for a in 0..64 {
                let psi = a as f64 * std::f64::consts::TAU / 64.0 + 0.01;
                for i in -400..=400 {
                    let rho = p.clearance * (1.0 + i as f64 * 2.5e-6);
                    let (xj, yj) = (T::splat(rho * psi.cos()), T::splat(rho * psi.sin()));
                    let rho2 = Real::mul_add(xj, xj, yj * yj);
                    let (fax, fay) = contact(&c, xj, yj, rho2);
                    if may_touch(&c, rho2) {
                        ran += 1;
                    } else {
                        skipped += 1;
                        assert!(fax == T::zero() && fay == T::zero(), "{k} {rho}: {fax:?}");
                    }
                }
            }
            assert!(
                skipped > 0 && (k == 0.0 || ran > 0),
                "{k}: {skipped} / {ran}"
            );
        }
    }

    #[test]
    fn contact_skip_changes_no_bit_f32_f64() {
        contact_skip_changes_no_bit::<f32>();
        contact_skip_changes_no_bit::<f64>();
    }

    #[test]
    fn validation_names_parameter() {
        let mut p = Params::SEED;
        p.p = 1.0;
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("'p'") && e.contains("p > 1"), "{e}");
        let mut p = Params::SEED;
        p.clearance = 1.0;
        assert!(p
            .validate()
            .unwrap_err()
            .to_string()
            .contains("clearance < 1"));
        let mut p = Params::SEED;
        p.omega = 0.0;
        assert!(p.validate().unwrap_err().to_string().contains("omega > 0"));
        assert!(Params::index_of("nope").is_err());
    }

    #[test]
    fn divergence_detection() {
        let mut s = [0.0; DIM];
        assert!(!is_diverged(&s));
        s[2] = 1.0;
        assert!(is_diverged(&s));
        s[2] = 0.0;
        s[3] = -1.0;
        assert!(is_diverged(&s));
        s[3] = 0.0;
        s[6] = f64::NAN;
        assert!(is_diverged(&s));
        s[6] = f64::INFINITY;
        assert!(is_diverged(&s));
    }
}
