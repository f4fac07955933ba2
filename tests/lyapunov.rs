//! Largest Lyapunov exponents on the rotor: signs by class, cpu against rk45, and the
//! summary columns. (The Lorenz check and the Jacobian-vs-finite-differences check are unit
//! tests in `src/integrate/tangent.rs`.)

use rotorsweep::classify::{run_class, Class};
use rotorsweep::engine::cpu::CpuEngine;
use rotorsweep::engine::rk45::Rk45Engine;
use rotorsweep::engine::{Engine, PointRun};
use rotorsweep::plan::{Plan, StartMode};

mod common;

/// Agreement of cpu (RK4) and rk45 (DOPRI) exponents at periodic points, 1/tau. At chaotic
/// points finite-time exponents of two diverging trajectories differ by more; only their sign
/// and the threshold are compared there.
const PERIODIC_TOL: f64 = 1e-3;
/// How far from `--chaos-threshold` (0.002) an f64 exponent must be for the f32 GPU's to be
/// asked to fall on the same side (chaotic points here: 0.014 to 0.024).
const THRESHOLD_MARGIN: f64 = 0.005;

fn plan() -> Plan {
    let mut p = Plan::new(vec!["k=0:5:26".parse().unwrap()]);
    p.params.omega = 0.75;
    p.start = StartMode::Continuation;
    p.numerics.lyapunov = true;
    p
}

fn periodic_points_are_negative_and_the_chaotic_band_positive() {
    let p = plan();
    let runs = CpuEngine::<f64>::new().run(&p, 0..p.n_points()).unwrap();
    let mut periodic = 0;
    let mut chaotic = 0;
    for (i, r) in runs.iter().enumerate() {
        let l = r.lyapunov.expect("exponent computed");
        let k = p.point_params(i as u64).k;
        match run_class(r, &p.numerics) {
            Class::Periodic(_) => {
                periodic += 1;
                assert!(l < 0.0, "periodic point k = {k} has exponent {l}");
            }
            Class::NonSync if (2.0..=3.4).contains(&k) => {
                chaotic += 1;
                assert!(
                    l > p.numerics.chaos_threshold,
                    "k = {k} in the chaotic band: {l}"
                );
            }
            _ => {}
        }
    }
    assert!(
        periodic >= 10 && chaotic >= 5,
        "{periodic} periodic, {chaotic} chaotic"
    );
}

fn tangent_run_keeps_the_plain_hits_bit_for_bit() {
    let mut p = plan();
    p.axes = vec!["k=1:2:3".parse().unwrap()];
    p.numerics.transient = 100;
    p.numerics.record = 40;
    let with = CpuEngine::<f64>::new().run(&p, 0..3).unwrap();
    p.numerics.lyapunov = false;
    let without = CpuEngine::<f64>::new().run(&p, 0..3).unwrap();
    for (a, b) in with.iter().zip(&without) {
        assert_eq!(a.hits, b.hits);
        assert!(a.lyapunov.is_some() && b.lyapunov.is_none());
    }
}

fn cpu_and_rk45_exponents_agree() {
    let mut p = Plan::new(vec!["k=0.5:4.5:5".parse().unwrap()]);
    p.params.omega = 0.75;
    p.numerics.lyapunov = true;
    p.numerics.transient = 300;
    let a = CpuEngine::<f64>::new().run(&p, 0..5).unwrap();
    let b = Rk45Engine::default().run(&p, 0..5).unwrap();
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        let (lx, ly) = (x.lyapunov.unwrap(), y.lyapunov.unwrap());
        let (cx, cy) = (run_class(x, &p.numerics), run_class(y, &p.numerics));
        eprintln!(
            "k {}: cpu {lx:.5} ({cx:?}), rk45 {ly:.5} ({cy:?})",
            p.point_params(i as u64).k
        );
        if matches!(cx, Class::Periodic(_)) && cx == cy {
            assert!((lx - ly).abs() < PERIODIC_TOL, "point {i}: {lx} vs {ly}");
        } else if cx == Class::NonSync && cy == Class::NonSync {
            assert_eq!(
                lx > p.numerics.chaos_threshold,
                ly > p.numerics.chaos_threshold,
                "point {i}: {lx} vs {ly}"
            );
        }
    }
}

fn summary_has_lyapunov_and_class_columns() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("l");
    let o = std::process::Command::new(common::BIN)
        .args([
            "scan",
            "--axis",
            "k=1:3:5",
            "--set",
            "omega=0.75",
            "--transient",
            "100",
            "--record",
            "40",
            "--lyapunov",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert!(
        csv.starts_with("point,omega,mu,k,period,status,lyapunov,class,xd,yd,xj,yj"),
        "{csv}"
    );
    let mut refined = std::collections::BTreeMap::<&str, u64>::new();
    for line in csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        assert!(
            ["periodic", "quasiperiodic", "chaotic", "diverged"].contains(&f[7]),
            "{line}"
        );
        assert!(f[6].parse::<f64>().is_ok(), "{line}");
        *refined.entry(f[7]).or_default() += 1;
    }
    // The report and scan.json split the non-synchronous points as the class column does.
    let get = |k| refined.get(k).copied().unwrap_or(0);
    let (chaotic, quasi) = (get("chaotic"), get("quasiperiodic"));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let want = format!("(chaotic: {chaotic}, quasi-periodic: {quasi})");
    assert!(stdout.contains(&want), "{want} not in {stdout}");
    let rec: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("scan.json")).unwrap()).unwrap();
    assert_eq!(rec["counts"]["chaotic"], chaotic);
    assert!(
        chaotic > 0 || quasi > 0,
        "want non-synchronous points: {csv}"
    );
}

fn gpu_and_cpu_exponents_agree() {
    // f32 tangent kernel against the f64 dual-number CPU path: periodic points within
    // PERIODIC_TOL (measured: 2e-7 at P1, 3e-5 at P8), non-synchronous ones on the same side
    // of the threshold where the f64 exponent is clear of it by THRESHOLD_MARGIN. K = 4 is
    // a torus (f64: 6e-4 after 300 periods, -5e-5 after 1000), where the f32 estimate over
    // the recorded periods scatters across the threshold with the rounding: 0.0019 with
    // separate multiplies and adds, 0.033 with fma() (issue 14, item 5).
    let Some(mut g) = common::gpu("gpu_and_cpu_exponents_agree") else {
        return;
    };
    let gpu = g.as_mut().unwrap();
    // Fresh starts (one point a lane), and one continuation chain (one lane carrying its
    // state from position to position, its tangent restarted at each). The chain stops
    // short of K = 4: arriving there through the chaotic band, the f64 chain lands on a
    // chaotic attractor (0.030) and the f32 one on the torus (0.0009), coexisting
    // attractors that the chains' rounding picks between.
    for (start, axis, points) in [
        (StartMode::Fresh, "k=0.5:4.5:9", 9),
        (StartMode::Continuation, "k=0.5:3.5:7", 7),
    ] {
        let mut p = Plan::new(vec![axis.parse().unwrap()]);
        p.params.omega = 0.75;
        p.numerics.lyapunov = true;
        p.numerics.transient = 300;
        p.start = start;
        let a = gpu.run(&p, 0..points).unwrap();
        let b = CpuEngine::<f64>::new().run(&p, 0..points).unwrap();
        let (compared, sided) = exponents_agree(&p, &a, &b);
        eprintln!("{start:?}: {compared} periodic, {sided} non-synchronous compared");
        assert!(
            compared >= 2 && sided >= 3,
            "{start:?}: {compared} periodic, {sided} non-synchronous"
        );
    }
}

/// Compare the f32 GPU's exponents `a` with the f64 CPU's `b` as `gpu_and_cpu_exponents_agree`
/// says; (periodic points compared, non-synchronous ones compared by side).
fn exponents_agree(p: &Plan, a: &[PointRun], b: &[PointRun]) -> (u32, u32) {
    let (mut compared, mut sided) = (0, 0);
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        let (lx, ly) = (x.lyapunov.unwrap(), y.lyapunov.unwrap());
        let (cx, cy) = (run_class(x, &p.numerics), run_class(y, &p.numerics));
        eprintln!(
            "k {}: gpu {lx:.6} ({cx:?}), cpu {ly:.6} ({cy:?})",
            p.point_params(i as u64).k
        );
        if matches!(cx, Class::Periodic(_)) && cx == cy {
            assert!(
                (lx - ly).abs() < PERIODIC_TOL,
                "point {i}: gpu {lx} vs cpu {ly}"
            );
            compared += 1;
        } else if cx == Class::NonSync
            && cy == Class::NonSync
            && (ly - p.numerics.chaos_threshold).abs() > THRESHOLD_MARGIN
        {
            sided += 1;
            assert_eq!(
                lx > p.numerics.chaos_threshold,
                ly > p.numerics.chaos_threshold,
                "point {i}: {lx} vs {ly}"
            );
        }
    }
    (compared, sided)
}

fn inspect_reports_the_exponent() {
    let dir = tempfile::tempdir().unwrap();
    let o = std::process::Command::new(common::BIN)
        .args([
            "inspect",
            "--set",
            "omega=0.75",
            "--set",
            "k=0.5",
            "--transient",
            "200",
            "--record",
            "64",
            "--lyapunov",
        ])
        .args(["--out", dir.path().join("i").to_str().unwrap()])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let line = out
        .lines()
        .find(|l| l.starts_with("lyapunov:"))
        .expect("an exponent line");
    let l: f64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
    assert!(l < 0.0 && line.contains("(periodic)"), "{line}");
}

fn main() -> std::process::ExitCode {
    use common::harness::Need;
    common::harness::main(harness_tests![
        Need::Nothing => [
            periodic_points_are_negative_and_the_chaotic_band_positive,
            tangent_run_keeps_the_plain_hits_bit_for_bit,
            cpu_and_rk45_exponents_agree,
            summary_has_lyapunov_and_class_columns,
            inspect_reports_the_exponent,
        ],
        Need::Gpu => [
            gpu_and_cpu_exponents_agree,
        ],
    ])
}
