//! Floquet multipliers of a periodic run: the eigenvalues of the monodromy matrix of its
//! p-period stroboscopic map (issue 36, first part: the CPU f64 computation).
//!
//! The map is the one the engines integrate: `p` forcing periods of fixed-step RK4 on the
//! run's grid (`N = ceil(T / max_step)` steps a period, the phase from the forcing table), so
//! its derivative is exact for the discrete map, not an approximation of the flow's. It is
//! taken by forward-mode dual numbers ([`Dual`]), one of the 8 unit directions at a time,
//! through the model's one right-hand side: the contact and friction forces are continuous
//! where contact begins (penetration 0 means force 0), so the variational equations need no
//! saltation matrix, and `max` takes the derivative of the branch it takes. Eigenvalues are
//! nalgebra's (real Schur form), not a hand-written solver.
//!
//! A multiplier through -1 is a period doubling, through +1 a fold, a complex pair through
//! the unit circle a Neimark–Sacker bifurcation; `stability_margin` = 1 - the largest
//! modulus, positive for a stable orbit.

use nalgebra::{Complex, SMatrix};

use crate::classify::Class;
use crate::engine::{MonodromyJob, PointRun};
use crate::integrate::rk4::{period_steps, steps_per_period, ForcingTable};
use crate::integrate::tangent::Dual;
use crate::model::{Coeffs, Params, State, DIM};
use crate::plan::Numerics;

/// The monodromy of `periods` forcing periods from the section state `s0`: `m[i][j]` is
/// d s_i(periods T) / d s0_j, with the state reached (`None` where the run diverges, a state
/// non-finite or at a magnet pole, `model::is_diverged`).
pub fn monodromy(
    params: &Params,
    max_step: f64,
    s0: &State<f64>,
    periods: u32,
) -> Option<([[f64; DIM]; DIM], State<f64>)> {
    let n = steps_per_period(params.period(), max_step);
    let table = ForcingTable::<f64>::new(n);
    let h = Dual::new(params.period() / n as f64, 0.0);
    let c = Coeffs::<f64>::new(params).map(|x| Dual::new(x, 0.0));
    let mut m = [[0.0; DIM]; DIM];
    // Every direction carries the same values: the state reached.
    let mut end = *s0;
    for j in 0..DIM {
        let mut s: [Dual<f64>; DIM] =
            std::array::from_fn(|i| Dual::new(s0[i], if i == j { 1.0 } else { 0.0 }));
        for _ in 0..periods {
            period_steps(&table, &c, h, |x| Dual::new(x, 0.0), &mut s, |_, _| true);
            let v: State<f64> = std::array::from_fn(|i| s[i].v);
            if crate::model::is_diverged(&v) {
                return None;
            }
        }
        for (row, x) in m.iter_mut().zip(&s) {
            row[j] = x.d;
        }
        end = std::array::from_fn(|i| s[i].v);
    }
    Some((m, end))
}

/// The monodromy a run of class `class` at `params` has (none unless periodic): for a
/// period-p run, p periods from its last section hit (a point of the settled orbit).
pub fn job(params: &Params, run: &PointRun, class: Class) -> Option<MonodromyJob> {
    let Class::Periodic(p) = class else {
        return None;
    };
    Some(MonodromyJob {
        params: *params,
        start: *run.last_hit()?,
        periods: p,
    })
}

/// The multipliers of a monodromy and what they say.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Floquet {
    /// All eight, largest modulus first (a conjugate pair: positive imaginary part first).
    pub multipliers: [Complex<f64>; DIM],
}

impl Floquet {
    /// The multipliers of a run of class `class` at `params`: for a period-p run, the
    /// monodromy of p periods from its last section hit (a point of the settled orbit);
    /// none for a non-synchronous or diverged run, or where the p periods diverge.
    pub fn of_run(
        params: &Params,
        numerics: &Numerics,
        run: &PointRun,
        class: Class,
    ) -> Option<Self> {
        let j = job(params, run, class)?;
        monodromy(params, numerics.max_step, &j.start, j.periods).map(|(m, _)| Floquet::of(&m))
    }

    /// The eigenvalues of `m`.
    pub fn of(m: &[[f64; DIM]; DIM]) -> Floquet {
        let a = SMatrix::<f64, DIM, DIM>::from_fn(|i, j| m[i][j]);
        let mut mu: Vec<Complex<f64>> = a.complex_eigenvalues().iter().copied().collect();
        mu.sort_by(|x, y| y.norm().total_cmp(&x.norm()).then(y.im.total_cmp(&x.im)));
        Floquet {
            multipliers: std::array::from_fn(|k| mu[k]),
        }
    }

    /// The leading multiplier (largest modulus).
    pub fn leading(&self) -> Complex<f64> {
        self.multipliers[0]
    }

    /// The largest modulus.
    pub fn modulus(&self) -> f64 {
        self.leading().norm()
    }

    /// 1 - the largest modulus: how far the orbit is from losing stability.
    pub fn stability_margin(&self) -> f64 {
        1.0 - self.modulus()
    }
}
