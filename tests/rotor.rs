//! The rotor on the CPU engines: integrator agreement, the seed's Figure 3(a), continuation.

mod common;

use rotorsweep::classify::{run_class, Class};
use rotorsweep::engine::cpu::{run_chain, run_point};
use rotorsweep::engine::rk45::run_point_rk45;
use rotorsweep::engine::{cpu::CpuEngine, Engine};
use rotorsweep::model::Params;
use rotorsweep::plan::{Plan, StartMode};

/// A state on the attractor of `params`: 1000 periods of the reference from the default start.
fn on_attractor(plan: &Plan, params: &Params) -> [f64; 8] {
    let mut p = plan.clone();
    p.numerics.transient = 998;
    p.numerics.record = 2;
    run_point_rk45(&p, params, plan.initial, &Default::default())
        .0
        .final_state
}

/// Largest RK4-vs-DOPRI section difference over 64 periods from a state on the attractor.
fn rk4_vs_dopri(omega: f64, mu: f64, k: f64, max_step: f64) -> f64 {
    let mut plan = Plan::new(vec!["k=0:1:2".parse().unwrap()]);
    let params = Params {
        omega,
        mu,
        k,
        ..Params::SEED
    };
    let s0 = on_attractor(&plan, &params);
    plan.numerics.transient = 0;
    plan.numerics.record = 64;
    let (reference, stats) = run_point_rk45(&plan, &params, s0, &Default::default());
    assert_eq!(
        run_class(&reference, &plan.numerics),
        Class::Periodic(1),
        "omega {omega} k {k}"
    );
    assert!(stats.rejected < stats.accepted / 5, "{stats:?}");
    plan.numerics.max_step = max_step;
    let rk4 = run_point::<f64>(&plan, &params, s0, &Default::default());
    common::max_position_diff(&rk4.hits, &reference.hits)
}

#[test]
fn rk4_and_dopri_agree_on_periodic_attractors() {
    // Smooth P1 orbits (no contact switching): RK4 at h <= 0.02 within 1e-6 of DOPRI.
    for (omega, mu, k) in [(0.75, 0.2, 0.5), (0.5, 0.0, 0.0), (2.0, 0.0, 0.0)] {
        let d = rk4_vs_dopri(omega, mu, k, 0.02);
        assert!(d < 1e-6, "omega {omega} mu {mu} k {k}: RK4 vs DOPRI {d:e}");
    }
    // Orbits that enter and leave the auxiliary bearing every period: the force has a kink
    // there, so RK4's error constant grows (measured 1.4e-6 and 1.1e-6 at h <= 0.02); it is
    // still RK4's own error, shrinking below 1e-6 at half the step.
    for (omega, mu, k) in [(1.5, 0.2, 2.5), (3.0, 0.2, 2.5)] {
        let d02 = rk4_vs_dopri(omega, mu, k, 0.02);
        let d01 = rk4_vs_dopri(omega, mu, k, 0.01);
        assert!(
            d02 < 3e-6,
            "omega {omega} mu {mu} k {k}: RK4 vs DOPRI {d02:e}"
        );
        assert!(
            d01 < 1e-6 && d01 < d02 / 4.0,
            "omega {omega}: h 0.01 gives {d01:e}, h 0.02 {d02:e}"
        );
    }
}

fn fresh_class(omega: f64) -> Class {
    let plan = Plan {
        params: Params {
            omega,
            mu: 0.0,
            k: 0.0,
            ..Params::SEED
        },
        ..Plan::new(vec![format!("omega={omega}:{omega}:1").parse().unwrap()])
    };
    plan.validate().unwrap();
    let run = &CpuEngine::<f64>::new().run(&plan, 0..1).unwrap()[0];
    run_class(run, &plan.numerics)
}

#[test]
fn seed_figure_3a_public_check() {
    // MODEL.md, "Public check": mu = 0, K = 0; sub-synchronous for 0.23 <= Omega <= 0.27,
    // period-2 for 0.37 <= Omega <= 0.39, synchronous elsewhere. Sampled on both sides of
    // each window and across the whole range.
    use rayon::prelude::*;
    let cases: Vec<(f64, &str)> = vec![
        (0.05, "P1"),
        (0.15, "P1"),
        (0.21, "P1"),
        (0.25, "sub"),
        (0.26, "sub"),
        (0.30, "P1"),
        (0.35, "P1"),
        (0.38, "P2"),
        (0.42, "P1"),
        (0.75, "P1"),
        (1.2, "P1"),
        (1.8, "P1"),
        (2.5, "P1"),
        (3.7, "P1"),
        (5.0, "P1"),
    ];
    let got: Vec<Class> = cases.par_iter().map(|(w, _)| fresh_class(*w)).collect();
    for ((omega, want), class) in cases.iter().zip(got) {
        let ok = match *want {
            "P1" => class == Class::Periodic(1),
            "P2" => class == Class::Periodic(2),
            // Sub-synchronous: a period above 1, or a longer cycle than max_period.
            _ => matches!(class, Class::Periodic(p) if p > 1) || class == Class::NonSync,
        };
        assert!(ok, "Omega = {omega}: expected {want}, got {class:?}");
    }
}

#[test]
fn continuation_carries_the_state() {
    let mut plan = Plan::new(vec!["k=0.9:1.3:3".parse().unwrap()]);
    plan.params.omega = 0.75;
    plan.numerics.transient = 200;
    plan.numerics.record = 40;
    plan.start = StartMode::Continuation;
    let cont = run_chain::<f64>(&plan, 0..3);
    plan.start = StartMode::Fresh;
    let fresh: Vec<_> = (0..3)
        .flat_map(|i| run_chain::<f64>(&plan, i..i + 1))
        .collect();

    // The first point of a chain is a fresh run.
    assert_eq!(cont[0], fresh[0]);
    // Later points start from the previous point's final state, not from the initial one.
    for i in 1..3 {
        let params = plan.point_params(i as u64);
        let from_prev =
            run_point::<f64>(&plan, &params, cont[i - 1].final_state, &Default::default());
        assert_eq!(
            cont[i],
            from_prev,
            "point {i} did not start from point {}'s end",
            i - 1
        );
        assert_ne!(
            cont[i].hits, fresh[i].hits,
            "point {i} looks like a fresh start"
        );
    }
    assert_ne!(cont[0].final_state, plan.initial);
}

#[test]
fn continuation_chains_are_independent_across_other_axes() {
    // Two chains (mu = 0.1 and 0.3): running them together equals running each alone.
    let mut plan = Plan::new(vec![
        "k=1:2:3".parse().unwrap(),
        "mu=0.1:0.3:2".parse().unwrap(),
    ]);
    plan.start = StartMode::Continuation;
    plan.numerics.transient = 100;
    plan.numerics.record = 40;
    let both = CpuEngine::<f64>::new().run(&plan, 0..6).unwrap();
    let second = run_chain::<f64>(&plan, 3..6);
    assert_eq!(&both[3..], &second[..]);
}

#[test]
fn simd_engines_match_scalar_bit_for_bit() {
    // A grid with diverging points (large unbalance, no auxiliary bearing) and group sizes
    // that do not fill the lanes, fresh and by continuation.
    use rotorsweep::engine::cpu::ScalarEngine;
    let mut plan = Plan::new(vec![
        "omega=0.5:2:7".parse().unwrap(),
        "u=0.05:0.45:5".parse().unwrap(),
    ]);
    plan.params.k = 0.0;
    plan.params.mu = 0.0;
    plan.numerics.transient = 60;
    plan.numerics.record = 30;
    for start in [StartMode::Fresh, StartMode::Continuation] {
        plan.start = start;
        let n = plan.n_points();
        let a = CpuEngine::<f64>::new().run(&plan, 0..n).unwrap();
        let b = ScalarEngine::default().run(&plan, 0..n).unwrap();
        assert!(
            a.iter().any(|r| r.diverged_at.is_some()) && a.iter().any(|r| r.diverged_at.is_none())
        );
        assert_eq!(a, b, "{start:?}: SIMD f64 differs from scalar");
        // f32 lanes against the scalar f32 path.
        let c = CpuEngine::<f32>::new().run(&plan, 0..n).unwrap();
        let d: Vec<_> = plan
            .chains(0..n)
            .flat_map(|ch| run_chain::<f32>(&plan, ch))
            .collect();
        assert_eq!(c, d, "{start:?}: SIMD f32 differs from scalar f32");
    }
}

#[test]
fn simd_lane_queues_refill_and_match_scalar_bit_for_bit() {
    // One N (Omega fixed) and many points, so each pool holds several points per lane and
    // freed lanes take new points: points that diverge early (large unbalance, no auxiliary
    // bearing), points that settle early (early exit) and points that run the whole
    // transient, mixed in every pool. The queue must give each point the bits the scalar
    // path gives it alone.
    use rotorsweep::engine::cpu::ScalarEngine;
    let mut plan = Plan::new(vec![
        "u=0.05:0.6:20".parse().unwrap(),
        "k=0:5:20".parse().unwrap(),
    ]);
    plan.params.omega = 0.75;
    plan.params.mu = 0.0;
    plan.numerics.transient = 200;
    plan.numerics.record = 30;
    plan.numerics.max_period = 4;
    let n = plan.n_points();
    let a = CpuEngine::<f64>::new().run(&plan, 0..n).unwrap();
    let b = ScalarEngine::default().run(&plan, 0..n).unwrap();
    let diverged = a.iter().filter(|r| r.diverged_at.is_some()).count();
    let settled = a.iter().filter(|r| r.settled_at.is_some()).count();
    let full = a.len() - diverged - settled;
    assert!(
        diverged > 10 && settled > 10 && full > 10,
        "diverged {diverged}, settled {settled}, full transient {full}"
    );
    assert_eq!(a, b, "SIMD f64 lane queues differ from scalar");
    let c = CpuEngine::<f32>::new().run(&plan, 0..n).unwrap();
    let d: Vec<_> = plan
        .chains(0..n)
        .flat_map(|ch| run_chain::<f32>(&plan, ch))
        .collect();
    assert_eq!(c, d, "SIMD f32 lane queues differ from scalar f32");
}
