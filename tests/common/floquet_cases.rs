//! The settled periodic points the Floquet tests share (`tests/floquet.rs` against central
//! differences, `tests/gpu` the device's monodromy against the host's): P1, P2, P4 and P8,
//! in contact with the auxiliary bearing and out of it.

use rotorsweep::classify::{run_class, Class};
use rotorsweep::engine::cpu::CpuEngine;
use rotorsweep::engine::Engine;
use rotorsweep::model::{Params, State};
use rotorsweep::plan::{Axis, Plan};

/// One case: the point and what it must be.
pub struct Case {
    pub params: Params,
    pub period: u32,
    pub contact: bool,
}

fn case(omega: f64, k: f64, mu: f64, clearance: f64, period: u32, contact: bool) -> Case {
    let params = Params {
        omega,
        k,
        mu,
        clearance,
        ..Params::SEED
    };
    Case {
        params,
        period,
        contact,
    }
}

/// P1, P2, P4 and P8 in contact (from a 28 x 21 Omega x K scan at mu 0.2), and out of it: no
/// auxiliary bearing (K = 0, where the orbit passes the clearance but no force acts) and a
/// wider clearance (0.8) that the orbit never reaches.
pub fn cases() -> Vec<Case> {
    let c = |o, k, p| case(o, k, 0.2, 0.5, p, true);
    vec![
        c(0.8, 0.25, 1),
        c(1.0, 0.25, 1),
        c(0.5, 0.25, 1),
        c(0.8, 1.25, 2),
        c(0.5, 1.5, 2),
        c(0.8, 1.5, 2),
        c(0.5, 1.75, 2),
        c(0.7, 0.75, 4),
        c(0.7, 1.0, 4),
        c(0.3, 1.5, 4),
        c(0.3, 1.75, 4),
        c(0.3, 1.0, 8),
        c(0.3, 1.25, 8),
        c(0.9, 4.0, 8),
        c(0.9, 4.25, 8),
        case(0.5, 0.0, 0.2, 0.5, 1, false),
        case(0.8, 0.0, 0.2, 0.5, 1, false),
        case(0.7, 2.5, 0.2, 0.8, 1, false),
        case(1.3, 2.5, 0.2, 0.8, 1, false),
        case(0.25, 0.0, 0.0, 0.5, 2, false),
        case(0.38, 0.0, 0.0, 0.5, 2, false),
        case(0.23, 0.0, 0.0, 0.5, 4, false),
    ]
}

/// The settled section state of `params` (a fresh run of the default numerics on `cpu`), its
/// class and whether the auxiliary bearing carried load.
pub fn settle(params: &Params) -> (State<f64>, Class, bool) {
    let mut plan = Plan::new(vec![Axis::linear("omega", params.omega, params.omega, 1)]);
    plan.params = *params;
    let runs = CpuEngine::<f64>::new().run(&plan, 0..1).unwrap();
    let r = &runs[0];
    let class = run_class(r, &plan.numerics);
    let contact = r.metrics.as_ref().is_some_and(|m| m.contact_share > 0.0);
    (r.final_state, class, contact)
}
