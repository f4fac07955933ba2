//! Problems with known solutions, shared by the integrator tests and the benches, and the
//! observed-order arithmetic of the convergence tests.

use super::rk4::{step, Stage};

/// Undamped forced oscillator `x'' + w0^2 x = F cos(W t)`, state `[x, x']`.
///
/// Exact solution: `x = A cos(w0 t) + B sin(w0 t) + F/(w0^2 - W^2) cos(W t)` with
/// `A = x0 - F/(w0^2 - W^2)`, `B = v0 / w0`. Time-dependent forcing makes it a test of how an
/// integrator treats the clock, not only the state.
#[derive(Debug, Clone, Copy)]
pub struct ForcedOscillator {
    pub w0: f64,
    pub forcing: f64,
    pub w: f64,
    pub x0: f64,
    pub v0: f64,
    pub t_end: f64,
}

impl Default for ForcedOscillator {
    fn default() -> Self {
        ForcedOscillator {
            w0: 1.3,
            forcing: 0.7,
            w: 0.45,
            x0: 0.8,
            v0: -0.3,
            t_end: 10.0,
        }
    }
}

impl ForcedOscillator {
    pub fn y0(&self) -> [f64; 2] {
        [self.x0, self.v0]
    }

    pub fn rhs(&self, t: f64, y: &[f64; 2]) -> [f64; 2] {
        [
            y[1],
            -self.w0 * self.w0 * y[0] + self.forcing * (self.w * t).cos(),
        ]
    }

    pub fn exact(&self, t: f64) -> [f64; 2] {
        let g = self.forcing / (self.w0 * self.w0 - self.w * self.w);
        let a = self.x0 - g;
        let b = self.v0 / self.w0;
        let (w0, w) = (self.w0, self.w);
        [
            a * (w0 * t).cos() + b * (w0 * t).sin() + g * (w * t).cos(),
            -a * w0 * (w0 * t).sin() + b * w0 * (w0 * t).cos() - g * w * (w * t).sin(),
        ]
    }
}

impl ForcedOscillator {
    /// Max-norm error of `y` against the exact solution at `t_end`.
    pub fn error_at_end(&self, y: &[f64; 2]) -> f64 {
        let exact = self.exact(self.t_end);
        (y[0] - exact[0]).abs().max((y[1] - exact[1]).abs())
    }

    /// Classical RK4 with `n` fixed steps over `[0, t_end]`, the clock from the step index.
    pub fn rk4(&self, n: u32) -> [f64; 2] {
        let h = self.t_end / n as f64;
        let mut y = self.y0();
        for j in 0..n {
            let t0 = j as f64 * h;
            let at = |stage| match stage {
                Stage::Start => t0,
                Stage::Mid => t0 + 0.5 * h,
                Stage::End => t0 + h,
            };
            y = step(|stage, y| self.rhs(at(stage), y), &y, h);
        }
        y
    }
}

/// Check that errors at step sizes halved each time fall with an observed order
/// `log2(e_k / e_{k+1})` inside `expected`.
pub fn assert_order(errors: &[f64], expected: std::ops::Range<f64>) {
    for w in errors.windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!(
            expected.contains(&order),
            "observed order {order}, errors {errors:?}"
        );
    }
}
