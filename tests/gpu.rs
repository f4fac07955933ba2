//! The GPU engine against its CPU f32 twin and against the f64 rk45 reference, on the real
//! adapter (lavapipe in CI). Without an adapter each test says SKIPPED loudly; with
//! `ROTORSWEEP_REQUIRE_GPU=1` that is a failure.

mod common;

use rotorsweep::classify::Class;
use rotorsweep::engine::cpu::CpuEngine;
use rotorsweep::engine::rk45::{run_point_rk45, Rk45Engine};
use rotorsweep::engine::Engine;
use rotorsweep::model::Params;
use rotorsweep::plan::{Plan, StartMode};
use rotorsweep::validate::{compare, confirmed_by_reference, mismatches};

/// Tolerance of GPU vs the CPU f32 twin over 50 periods at periodic points. Both run the same
/// f32 operations; they differ only where the GPU compiler contracts a*b+c into an FMA.
const TWIN_TOL: f64 = 1e-5;
/// Section agreement of GPU (f32 RK4) and rk45 (f64) at periodic points.
const REF_TOL: f64 = 1e-4;
/// Least period-class agreement of GPU and rk45 on a map.
const MIN_AGREEMENT: f64 = 0.98;

#[test]
fn gpu_matches_cpu_f32_twin_over_50_periods() {
    let Some(mut g) = common::gpu("gpu_matches_cpu_f32_twin_over_50_periods") else {
        return;
    };
    let gpu = g.as_mut().unwrap();
    // Periodic points with and without contact, started on their attractors (from the f64
    // reference) so the comparison measures arithmetic, not a chaotic transient.
    for (omega, mu, k) in [
        (0.75, 0.2, 0.5),
        (1.5, 0.2, 2.5),
        (2.5, 0.2, 1.0),
        (0.9, 0.0, 0.0),
    ] {
        let params = Params {
            omega,
            mu,
            k,
            ..Params::SEED
        };
        let mut plan = Plan::new(vec![format!("omega={omega}:{omega}:1").parse().unwrap()]);
        plan.params = params;
        plan.numerics.transient = 999;
        plan.numerics.record = 2;
        plan.initial = run_point_rk45(&plan, &params, plan.initial).0.final_state;
        plan.numerics.transient = 0;
        plan.numerics.record = 50;
        let a = gpu.run(&plan, 0..1).unwrap();
        let b = CpuEngine::<f32>::new().run(&plan, 0..1).unwrap();
        assert_eq!(a[0].hits.len(), 50);
        let d = common::max_position_diff(&a[0].hits, &b[0].hits);
        eprintln!("omega {omega} mu {mu} k {k}: GPU vs cpu-f32 {d:.2e}");
        assert!(
            d < TWIN_TOL,
            "omega {omega} mu {mu} k {k}: GPU vs cpu-f32 {d:e}"
        );
        let class = a[0].classify(&plan.numerics);
        assert!(
            matches!(class, Class::Periodic(_)),
            "omega {omega} k {k}: {class:?} is not a periodic point"
        );
    }
}

#[test]
fn no_silent_loop_cap_over_many_dispatches() {
    // Omega = 0.05: N = 6284 steps per period; 12 periods are 75408 steps per lane, more than
    // the 65535 loop iterations after which Mesa's software drivers silently stop a shader.
    // The GPU must land where its CPU twin does, and report every step done.
    let Some(mut g) = common::gpu("no_silent_loop_cap_over_many_dispatches") else {
        return;
    };
    let gpu = g.as_mut().unwrap();
    let mut plan = Plan::new(vec!["k=0:0.5:2".parse().unwrap()]);
    plan.params.omega = 0.05;
    plan.params.mu = 0.0;
    plan.numerics.transient = 10;
    plan.numerics.record = 2;
    plan.numerics.max_period = 1;
    let a = gpu.run(&plan, 0..2).unwrap();
    assert_eq!(gpu.lane_steps(), 2 * 12 * 6284);
    let b = CpuEngine::<f32>::new().run(&plan, 0..2).unwrap();
    for (x, y) in a.iter().zip(&b) {
        assert!(common::max_position_diff(&x.hits, &y.hits) < TWIN_TOL);
        let fd = (0..8)
            .map(|i| (x.final_state[i] - y.final_state[i]).abs())
            .fold(0.0, f64::max);
        assert!(fd < TWIN_TOL, "final states differ by {fd:e}");
    }
}

#[test]
fn diverged_lanes_do_not_disturb_others() {
    let Some(mut g) = common::gpu("diverged_lanes_do_not_disturb_others") else {
        return;
    };
    let gpu = g.as_mut().unwrap();
    // u from 0.05 to 0.5 without the auxiliary bearing: the larger unbalances drive the
    // journal into a pole.
    let mut plan = Plan::new(vec!["u=0.05:0.5:10".parse().unwrap()]);
    plan.params = Params {
        omega: 1.0,
        mu: 0.0,
        k: 0.0,
        ..Params::SEED
    };
    plan.numerics.transient = 200;
    plan.numerics.record = 40;
    let all = gpu.run(&plan, 0..10).unwrap();
    let cpu = CpuEngine::<f64>::new().run(&plan, 0..10).unwrap();
    let classes: Vec<Class> = all.iter().map(|r| r.classify(&plan.numerics)).collect();
    let cpu_classes: Vec<Class> = cpu.iter().map(|r| r.classify(&plan.numerics)).collect();
    assert_eq!(classes, cpu_classes);
    let diverged = classes.iter().filter(|c| **c == Class::Diverged).count();
    assert!((2..=8).contains(&diverged), "want a mix, got {classes:?}");
    // Each surviving lane equals the same point run alone.
    for i in 0..10u64 {
        if classes[i as usize] != Class::Diverged {
            let mut one = plan.clone();
            one.params = plan.point_params(i);
            one.axes = vec!["omega=1:1:1".to_string().parse().unwrap()];
            let alone = gpu.run(&one, 0..1).unwrap();
            assert_eq!(alone[0].hits, all[i as usize].hits, "point {i}");
        } else {
            assert!(all[i as usize].diverged_at.is_some());
        }
    }
}

#[test]
fn gpu_agrees_with_rk45_on_a_32x32_map() {
    // The acceptance map: Omega 0.3..3 x K 0..5, mu = 0.2, fresh starts.
    let Some(mut g) = common::gpu("gpu_agrees_with_rk45_on_a_32x32_map") else {
        return;
    };
    let gpu = g.as_mut().unwrap();
    let plan = Plan::new(vec![
        "omega=0.3:3:32".parse().unwrap(),
        "k=0:5:32".parse().unwrap(),
    ]);
    plan.validate().unwrap();
    let n = plan.n_points();
    let a = gpu.run(&plan, 0..n).unwrap();
    let r = Rk45Engine.run(&plan, 0..n).unwrap();
    let c = compare(&plan, 0, &a, &r);
    let allowed = (c.distances.len() as f64 * 0.02).ceil() as u64;
    eprintln!(
        "32x32 map: agreement {:.4}, periodic compared {}, median {:.2e}, max {:.2e}, above {REF_TOL:e}: {} (allowed {allowed})",
        c.agreement(),
        c.distances.len(),
        c.median_distance(),
        c.max_distance(),
        c.outliers(REF_TOL)
    );
    for d in &c.disagreements {
        eprintln!("  differs: {d:?}");
    }
    assert!(
        c.agreement() >= MIN_AGREEMENT,
        "agreement {}",
        c.agreement()
    );
    assert!(
        c.distances.len() > 100,
        "too few periodic points to compare"
    );
    assert!(c.outliers(REF_TOL) <= allowed);
    // Most mismatches are coexisting attractors: the reference started from the GPU's final
    // state stays on the GPU's orbit.
    let bad = mismatches(&plan, 0, &a, &r, REF_TOL);
    let unconfirmed = bad
        .iter()
        .filter(|&&i| !confirmed_by_reference(&plan, i, &a[i as usize], REF_TOL))
        .count();
    eprintln!("mismatches {}, unconfirmed {unconfirmed}", bad.len());
    assert!(
        unconfirmed as u64 <= allowed,
        "{unconfirmed} unconfirmed mismatches"
    );
}

#[test]
fn continuation_on_gpu_matches_cpu() {
    // A coarse version of the seed's K sweep (Omega 0.75, mu 0.2) by continuation, and two
    // chains at once (mu = 0.1, 0.2) so lanes are chains.
    let Some(mut g) = common::gpu("continuation_on_gpu_matches_cpu") else {
        return;
    };
    let gpu = g.as_mut().unwrap();
    let mut plan = Plan::new(vec![
        "k=0:5:26".parse().unwrap(),
        "mu=0.1:0.2:2".parse().unwrap(),
    ]);
    plan.start = StartMode::Continuation;
    plan.validate().unwrap();
    let n = plan.n_points();
    let a = gpu.run(&plan, 0..n).unwrap();
    let b = CpuEngine::<f64>::new().run(&plan, 0..n).unwrap();
    let mut differ = Vec::new();
    for i in 0..n as usize {
        let (ca, cb) = (a[i].classify(&plan.numerics), b[i].classify(&plan.numerics));
        if ca != cb {
            differ.push((plan.point_params(i as u64).k, ca, cb));
        }
    }
    eprintln!("continuation: {} of {n} differ: {differ:?}", differ.len());
    // Allowed: points on a bifurcation boundary, where f32 and f64 may settle either side.
    assert!(differ.len() <= 2, "{differ:?}");
    // The chain carried its state: the last point of each chain did not restart.
    assert_ne!(
        a[25].hits,
        gpu.run(
            &Plan {
                start: StartMode::Fresh,
                ..plan.clone()
            },
            25..26
        )
        .unwrap()[0]
            .hits
    );
}
