//! Time integrators, one file each.
//!
//! - [`rk4`]: classical fixed-step Runge–Kutta 4 with an integer number of steps per forcing
//!   period; what the `cpu` engines and the GPU shader run.
//! - [`dopri5`]: adaptive Dormand–Prince 5(4); the accuracy reference (`rk45` engine).
//!
//! - [`tangent`]: dual numbers for the variational equations, Benettin's Lyapunov exponent.
//!
//! [`reference`] holds problems with known solutions that tests and benches share.

pub mod dopri5;
pub mod reference;
pub mod rk4;
pub mod tangent;
