//! The orbit metrics of every CPU engine against an independent f64 computation of their
//! definitions (`src/engine/metrics.rs`, issue 35) from `inspect`'s every-step series, at
//! points of every kind: P1 in partial contact, P2, P8, non-synchronous, no catcher bearing
//! (K = 0) and permanent (annular) contact. The GPU's are checked against its `cpu-f32`
//! twin in `tests/gpu/main.rs`.
//!
//! The reference takes two passes where the engines take one (means first, then the
//! deviations), types the magnet forces out from MODEL.md, and takes `bending_reversal`
//! over 3600 fibre directions where the engines take 8.

use rotorsweep::classify::{run_class, Class};
use rotorsweep::engine::cpu::{CpuEngine, ScalarEngine};
use rotorsweep::engine::metrics::{Metrics, FIBRES, METRIC_NAMES};
use rotorsweep::engine::rk45::Rk45Engine;
use rotorsweep::engine::Engine;
use rotorsweep::jobs::inspect::inspect_point;
use rotorsweep::model::{Params, State};
use rotorsweep::plan::Plan;

mod common;

/// How far below the every-direction value the engines' 8 fibre directions may read: 1 -
/// cos(pi / 16), the largest angle to the nearest sampled direction.
const FIBRE_SHORTFALL: f64 = 0.0193;
/// Engines whose trajectory is the reference series' bit for bit (`cpu`, `cpu-scalar`, the
/// tangent runs against the f64 series): the one-pass shifted sums against two passes.
/// Measured: at most 2e-14.
const SAME_ORBIT_F64: f64 = 1e-12;
/// `cpu-f32` against the f64 computation over its own f32 series: f32 sums of about 10^4
/// terms, and contact decided on an f32 radius. Measured: at most 9.2e-7.
const SAME_ORBIT_F32: f64 = 1e-5;
/// `rk45` (adaptive, f64, dense output on the RK4 grid) against fixed-step RK4 over 8
/// periods from the same state on the attractor (so that a chaotic orbit has not parted
/// from the reference's yet): the integrators' difference. Measured: at most 1.9e-5.
const OTHER_INTEGRATOR: f64 = 1e-4;

struct Case {
    name: &'static str,
    omega: f64,
    mu: f64,
    k: f64,
    class: fn(Class) -> bool,
}

const CASES: [Case; 6] = [
    Case {
        name: "P1 in contact",
        omega: 0.8,
        mu: 0.2,
        k: 1.0,
        class: |c| c == Class::Periodic(1),
    },
    Case {
        name: "P2",
        omega: 0.5,
        mu: 0.2,
        k: 3.0,
        class: |c| c == Class::Periodic(2),
    },
    Case {
        name: "P8",
        omega: 0.3,
        mu: 0.2,
        k: 1.0,
        class: |c| c == Class::Periodic(8),
    },
    Case {
        name: "non-synchronous",
        omega: 2.1,
        mu: 0.2,
        k: 4.0,
        class: |c| c == Class::NonSync,
    },
    Case {
        name: "no catcher bearing",
        omega: 0.7,
        mu: 0.0,
        k: 0.0,
        class: |c| c == Class::Periodic(1),
    },
    Case {
        name: "annular rub",
        omega: 3.8,
        mu: 0.2,
        k: 1.0,
        class: |c| c == Class::Periodic(1),
    },
];

fn plan(c: &Case) -> (Plan, Params) {
    let params = Params {
        omega: c.omega,
        mu: c.mu,
        k: c.k,
        ..Params::SEED
    };
    let mut plan = Plan::new(vec![format!("omega={0}:{0}:1", c.omega).parse().unwrap()]);
    plan.params = params;
    plan.numerics.transient = 400;
    plan.numerics.record = 32;
    plan.numerics.max_period = 8;
    (plan, params)
}

/// MODEL.md's magnet force typed out (not `model::magnet_force`).
fn magnet_force(p: &Params, s: &State<f64>) -> (f64, f64) {
    let c = 1.0 / (4.0 * (p.p - 1.0));
    let pair = |x: f64, v: f64| {
        let plus = c * (1.0 - p.p * x - p.d * v).powi(2) / (1.0 - x).powi(2);
        let minus = c * (1.0 + p.p * x + p.d * v).powi(2) / (1.0 + x).powi(2);
        (plus, minus)
    };
    let (xp, xm) = pair(s[2], s[6]);
    let (yp, ym) = pair(s[3], s[7]);
    (
        xp - xm + p.alpha * s[2] * (yp + ym),
        yp - ym + p.alpha * s[3] * (xp + xm),
    )
}

/// The definitions of issue 35 over `series` (the state where recording began, then the
/// state after every step, `n` steps a period), in f64, two passes.
fn reference(p: &Params, series: &[State<f64>], n: usize) -> Metrics {
    let steps = &series[1..];
    let m = steps.len() as f64;
    let max = |f: &dyn Fn(&State<f64>) -> f64| steps.iter().map(f).fold(f64::MIN, f64::max);
    let rho = |s: &State<f64>| s[2].hypot(s[3]);
    let touching = steps.iter().filter(|s| rho(s) > p.clearance).count() as f64;
    let (mx, my) = (
        steps.iter().map(|s| s[2]).sum::<f64>() / m,
        steps.iter().map(|s| s[3]).sum::<f64>() / m,
    );
    let momentum = steps
        .iter()
        .map(|s| (s[2] - mx) * s[7] - (s[3] - my) * s[6])
        .sum::<f64>()
        / m;
    let variance = steps
        .iter()
        .map(|s| (s[2] - mx).powi(2) + (s[3] - my).powi(2))
        .sum::<f64>()
        / m;
    // The bending in the rotating frame: step i ends at phase 2 pi i / n after a section.
    let bent: Vec<(f64, f64)> = steps
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let a = std::f64::consts::TAU * ((i + 1) % n) as f64 / n as f64;
            let (bx, by) = (s[0] - s[2], s[1] - s[3]);
            (a.cos() * bx + a.sin() * by, -a.sin() * bx + a.cos() * by)
        })
        .collect();
    let bending = (0..3600)
        .map(|d| {
            let t = std::f64::consts::PI * d as f64 / 3600.0;
            let proj = bent.iter().map(|(x, y)| x * t.cos() + y * t.sin());
            let (lo, hi) = proj.fold((f64::MAX, f64::MIN), |(l, h), v| (l.min(v), h.max(v)));
            (hi - lo) / 2.0
        })
        .fold(0.0, f64::max);
    let ctrl = |x: f64, v: f64| 1.0 - (p.p * x + p.d * v).abs();
    Metrics {
        journal_radius_max: max(&rho),
        contact_share: if p.k > 0.0 { touching / m } else { 0.0 },
        contact_force_max: p.k * (max(&rho) - p.clearance).max(0.0),
        whirl_ratio: momentum / (p.omega * variance),
        bending_reversal: bending,
        coil_current_min: -max(&|s| -ctrl(s[2], s[6]).min(ctrl(s[3], s[7]))),
        magnet_force_max: max(&|s| {
            let (fx, fy) = magnet_force(p, s);
            fx.hypot(fy)
        }),
        disk_radius_max: max(&|s| s[0].hypot(s[1])),
    }
}

/// Every column of `got` within `tol` of `want` (relative to the larger of 1 and the
/// value), `bending_reversal` within `tol` above and `FIBRE_SHORTFALL + tol` below.
fn agree(what: &str, got: &Metrics, want: &Metrics, tol: f64) {
    for (k, (g, w)) in got.values().iter().zip(want.values()).enumerate() {
        let name = METRIC_NAMES[k];
        let scale = w.abs().max(if name == "bending_reversal" {
            w.abs()
        } else {
            1.0
        });
        let below = if name == "bending_reversal" {
            FIBRE_SHORTFALL + tol
        } else {
            tol
        };
        let ok = g - w <= tol * scale && w - g <= below * scale;
        assert!(ok, "{what}: {name} {g} against {w} (tolerance {tol})");
    }
}

fn every_cpu_engine_agrees_with_the_every_step_reference() {
    assert_eq!(FIBRES, 8);
    for case in &CASES {
        let (plan, params) = plan(case);
        let f64_series = inspect_point::<f64>(&params, plan.initial, &plan.numerics);
        let f32_series = inspect_point::<f32>(&params, plan.initial, &plan.numerics);
        assert!(
            (case.class)(f64_series.class),
            "{}: {:?}",
            case.name,
            f64_series.class
        );
        let n = f64_series.n as usize;
        let want = reference(&params, &f64_series.series, n);
        let want32 = reference(&params, &f32_series.series, n);
        eprintln!("{}: {want:?}", case.name);
        match case.name {
            "no catcher bearing" => {
                assert!(want.contact_share == 0.0 && want.journal_radius_max > params.clearance)
            }
            "annular rub" => assert_eq!(want.contact_share, 1.0),
            "P1 in contact" => assert!(want.contact_share > 0.0 && want.contact_share < 1.0),
            _ => {}
        }
        let mut on_orbit = plan.clone();
        on_orbit.initial = f64_series.series[0];
        on_orbit.numerics.transient = 0;
        on_orbit.numerics.record = 8;
        let short = inspect_point::<f64>(&params, on_orbit.initial, &on_orbit.numerics);
        let want_rk45 = reference(&params, &short.series, n);
        let runs = |e: &mut dyn Engine, plan: &Plan| e.run(plan, 0..1).unwrap().remove(0);
        let engines: [(&str, rotorsweep::engine::PointRun, &Metrics, f64); 4] = [
            (
                "cpu",
                runs(&mut CpuEngine::<f64>::new(), &plan),
                &want,
                SAME_ORBIT_F64,
            ),
            (
                "cpu-scalar",
                runs(&mut ScalarEngine::default(), &plan),
                &want,
                SAME_ORBIT_F64,
            ),
            (
                "cpu-f32",
                runs(&mut CpuEngine::<f32>::new(), &plan),
                &want32,
                SAME_ORBIT_F32,
            ),
            (
                "rk45",
                runs(&mut Rk45Engine::default(), &on_orbit),
                &want_rk45,
                OTHER_INTEGRATOR,
            ),
        ];
        for (engine, run, want, tol) in engines {
            let got = run
                .metrics
                .unwrap_or_else(|| panic!("{engine}: no metrics"));
            agree(&format!("{} on {engine}", case.name), &got, want, tol);
            if tol == SAME_ORBIT_F64 {
                assert_eq!(
                    run_class(&run, &plan.numerics),
                    f64_series.class,
                    "{engine}"
                );
            }
        }
        let mut tangent = plan.clone();
        tangent.numerics.lyapunov = true;
        tangent.numerics.early_exit = false;
        let t = runs(&mut CpuEngine::<f64>::new(), &tangent);
        let whole = inspect_point::<f64>(&params, plan.initial, &tangent.numerics);
        let want_t = reference(&params, &whole.series, n);
        agree(
            &format!("{} with --lyapunov", case.name),
            &t.metrics.unwrap(),
            &want_t,
            SAME_ORBIT_F64,
        );
    }
}

fn a_diverged_point_has_no_metrics() {
    let mut plan = common::diverging_plan(50, 8);
    plan.numerics.max_period = 4;
    let runs = CpuEngine::<f64>::new().run(&plan, 0..10).unwrap();
    assert!(
        runs.iter().any(|r| r.diverged_at.is_some()),
        "some point must diverge"
    );
    assert!(
        runs.iter().any(|r| r.diverged_at.is_none()),
        "some point must not"
    );
    for r in runs {
        assert_eq!(r.metrics.is_none(), r.diverged_at.is_some(), "{r:?}");
    }
}

fn main() -> std::process::ExitCode {
    use common::harness::Need;
    common::harness::main(harness_tests![
        Need::Nothing => [
            every_cpu_engine_agrees_with_the_every_step_reference,
            a_diverged_point_has_no_metrics,
        ],
    ])
}
