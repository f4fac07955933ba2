//! Floquet multipliers (`rotorsweep::floquet`) against an independent reference: the
//! dual-number monodromy of the p-period map against central differences of the same map
//! (plain f64 RK4, h = 1e-6), at 22 settled periodic points, P1, P2, P4 and P8, in contact
//! with the auxiliary bearing and out of it; and the leading multiplier along the seed's K
//! sweep, real and falling towards -1 as K nears the first period doubling (K about 0.945,
//! `results/fig4b`).

mod common;

use common::floquet_cases::{cases, settle};

use rotorsweep::classify::{run_class, Class};
use rotorsweep::engine::cpu::CpuEngine;
use rotorsweep::engine::Engine;
use rotorsweep::floquet::{monodromy, Floquet};
use rotorsweep::integrate::rk4::{period_steps, steps_per_period, ForcingTable};
use rotorsweep::model::{Coeffs, Params, State, DIM};
use rotorsweep::plan::{Axis, Plan};

/// Central differences' step, where the map is smooth on the stencil.
const H: f64 = 1e-6;
/// Central differences at h and h / 10 that disagree by more than this (over the monodromy's
/// scale) mean the stencil spans a kink: a stage of a perturbed run on the other side of a
/// contact's start (the force is continuous there, its derivative is not), which a smooth
/// map's differences (truncation h^2, about 1e-10 here) never do. The step is then cut by 10,
/// to 1e-8 at most, and the dual monodromy compared with the first pair that agrees.
const KINK: f64 = 1e-7;
/// Largest difference of the dual monodromy from central differences, over the larger of 1
/// and its largest entry: the differences' truncation (h^2 times the third derivative) and
/// rounding (1e-16 / h times the map's size) leave about 1e-8. Measured: 7.6e-8 at most (a P8
/// point in contact), 4 of the 176 columns' steps cut at a kink, all at P8 points in contact
/// (printed by `cargo test --release --test floquet -- --nocapture`).
const CD_TOL: f64 = 1e-6;

/// `periods` periods of the plain f64 map from `s`.
fn map(params: &Params, s: &State<f64>, periods: u32) -> State<f64> {
    let max_step = rotorsweep::plan::Numerics::default().max_step;
    let n = steps_per_period(params.period(), max_step);
    let table = ForcingTable::<f64>::new(n);
    let c = Coeffs::<f64>::new(params);
    let mut y = *s;
    for _ in 0..periods {
        period_steps(
            &table,
            &c,
            params.period() / n as f64,
            |x| x,
            &mut y,
            |_, _| true,
        );
    }
    y
}

/// The largest difference (over `scale`) of `m` from central differences of the `periods`
/// map at `s0`, and how many columns' steps were cut at a kink ([`KINK`]).
fn against_central_differences(
    params: &Params,
    s0: &State<f64>,
    periods: u32,
    m: &[[f64; DIM]; DIM],
    scale: f64,
) -> (f64, usize) {
    let (mut err, mut cut): (f64, usize) = (0.0, 0);
    for j in 0..DIM {
        let cd = |h: f64| -> State<f64> {
            let (mut plus, mut minus) = (*s0, *s0);
            plus[j] += h;
            minus[j] -= h;
            let (fp, fm) = (map(params, &plus, periods), map(params, &minus, periods));
            std::array::from_fn(|k| (fp[k] - fm[k]) / (2.0 * h))
        };
        let apart = |a: &State<f64>, b: &State<f64>| {
            (0..DIM)
                .map(|k| (a[k] - b[k]).abs() / scale)
                .fold(0.0, f64::max)
        };
        let mut h = H;
        let mut column = cd(h);
        while h > 1e-8 {
            let finer = cd(h / 10.0);
            if apart(&column, &finer) <= KINK {
                break;
            }
            (h, column) = (h / 10.0, finer);
            cut += 1;
        }
        for k in 0..DIM {
            err = err.max((m[k][j] - column[k]).abs() / scale);
        }
    }
    (err, cut)
}

#[test]
fn the_dual_monodromy_is_the_central_difference_of_the_p_period_map() {
    let max_step = rotorsweep::plan::Numerics::default().max_step;
    let (mut worst, mut cuts): (f64, usize) = (0.0, 0);
    let mut seen = std::collections::BTreeSet::new();
    for (i, c) in cases().iter().enumerate() {
        let (s0, class, contact) = settle(&c.params);
        assert_eq!(class, Class::Periodic(c.period), "case {i}: {:?}", c.params);
        assert_eq!(contact, c.contact, "case {i}: contact");
        seen.insert((c.period, c.contact));
        let (m, end) = monodromy(&c.params, max_step, &s0, c.period).unwrap();
        let back = (0..DIM).map(|k| (end[k] - s0[k]).abs()).fold(0.0, f64::max);
        assert!(back < 1e-6, "case {i}: the orbit does not close ({back:e})");
        let scale = m.iter().flatten().fold(1.0f64, |a, x| a.max(x.abs()));
        let (err, cut) = against_central_differences(&c.params, &s0, c.period, &m, scale);
        cuts += cut;
        let f = Floquet::of(&m);
        eprintln!(
            "case {i}: P{} contact {}: |M| {scale:.3e}, error {err:.2e} ({cut} steps cut at a kink), \
             leading {:.6} {:+.6}i",
            c.period,
            c.contact,
            f.leading().re,
            f.leading().im
        );
        assert!(err <= CD_TOL, "case {i}: {err:e} over {CD_TOL:e}");
        // An attractor found by integrating forward is stable.
        assert!(
            f.modulus() < 1.0 + 1e-6,
            "case {i}: leading {}",
            f.modulus()
        );
        worst = worst.max(err);
    }
    eprintln!(
        "largest relative difference from central differences: {worst:.2e}; {cuts} of {} \
         columns' steps cut at a kink",
        DIM * cases().len()
    );
    for p in [1, 2, 4, 8] {
        assert!(seen.contains(&(p, true)), "P{p} in contact");
    }
    for p in [1, 2, 4] {
        assert!(seen.contains(&(p, false)), "P{p} out of contact");
    }
}

#[test]
fn the_p1_multiplier_tends_to_minus_one_at_the_first_doubling() {
    // Omega 0.75, mu 0.2: P1 up to K about 0.945, then P2 (the seed's cascade).
    let max_step = rotorsweep::plan::Numerics::default().max_step;
    let mut last = 0.0;
    // Below about K 0.89 the leading pair is complex (-0.82 +- 0.14i at 0.85); it meets the
    // negative real axis and one multiplier runs to -1.
    for k in [0.9, 0.92, 0.93, 0.94] {
        let params = Params {
            omega: 0.75,
            mu: 0.2,
            k,
            ..Params::SEED
        };
        let t0 = std::time::Instant::now();
        let (s0, class, _) = settle(&params);
        let run_s = t0.elapsed().as_secs_f64();
        assert_eq!(class, Class::Periodic(1), "K {k}");
        let t1 = std::time::Instant::now();
        let (m, _) = monodromy(&params, max_step, &s0, 1).unwrap();
        // The cost beside the point's own run (1000 transient + 128 recorded periods, or
        // fewer with early exit): printed, not asserted.
        let cost = t1.elapsed().as_secs_f64() / run_s;
        eprintln!("K {k}: monodromy {:.2} % of the point's run", 100.0 * cost);
        let f = Floquet::of(&m);
        let mu = f.leading();
        eprintln!(
            "K {k}: leading multiplier {:.6} {:+.6}i, margin {:.4}",
            mu.re,
            mu.im,
            f.stability_margin()
        );
        assert!(mu.im.abs() < 1e-9 && mu.re < 0.0, "K {k}: {mu}");
        assert!(
            f.modulus() > last,
            "K {k}: |mu| {} after {last}",
            f.modulus()
        );
        last = f.modulus();
    }
    assert!(
        last > 0.8,
        "near the doubling the margin is small: |mu| {last}"
    );
}

#[test]
fn inspect_reports_the_multipliers_of_a_periodic_point_and_none_otherwise() {
    let dir = tempfile::tempdir().unwrap();
    let run = |k: &str, name: &str| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_rotorsweep"))
            .args([
                "inspect",
                "--set",
                "omega=0.75",
                "--set",
                "mu=0.2",
                "--set",
                k,
            ])
            .arg("--out")
            .arg(dir.path().join(name))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    let p1 = run("k=0.94", "p1");
    let line = p1.lines().find(|l| l.starts_with("floquet:")).expect(&p1);
    assert!(
        line.contains(
            "largest |multiplier| 0.9862 (real), stability margin 0.0138, of the 1-period map"
        ),
        "{line}"
    );
    assert_eq!(
        line.matches('±').count(),
        3,
        "three complex pairs and two real: {line}"
    );
    // K 2.75: non-synchronous (results/inspect-k2.75), so no multipliers.
    let chaotic = run("k=2.75", "chaotic");
    assert!(!chaotic.contains("floquet:"), "{chaotic}");
}

#[test]
fn the_leading_multiplier_is_the_lyapunov_exponent_over_p_periods() {
    // Two independent routes to one number at a P8 point (Omega 0.75, mu 0.2, K 1.75,
    // results/inspect-k1.75): Benettin's renormalised tangent over the recorded periods
    // (`--lyapunov`) and the leading eigenvalue of the 8-period monodromy, ln |mu| / (8 T).
    let params = Params {
        omega: 0.75,
        mu: 0.2,
        k: 1.75,
        ..Params::SEED
    };
    let mut plan = Plan::new(vec![Axis::linear("omega", 0.75, 0.75, 1)]);
    plan.params = params;
    plan.numerics.lyapunov = true;
    let run = &CpuEngine::<f64>::new().run(&plan, 0..1).unwrap()[0];
    assert_eq!(run_class(run, &plan.numerics), Class::Periodic(8));
    let lyapunov = run.lyapunov.unwrap();
    let (m, _) = monodromy(&params, plan.numerics.max_step, &run.final_state, 8).unwrap();
    let from_floquet = Floquet::of(&m).modulus().ln() / (8.0 * params.period());
    eprintln!("Lyapunov {lyapunov:.6}, ln |mu| / 8T {from_floquet:.6}");
    assert!(
        (lyapunov - from_floquet).abs() < 0.01 * lyapunov.abs(),
        "{lyapunov} against {from_floquet}"
    );
}

/// A `rotorsweep` command in a temporary directory; its stdout.
fn rotorsweep(args: &[&str]) -> String {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_rotorsweep"))
        .args(args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

/// The seed's K sweep by continuation with `--floquet`, `count` points over K 0.8 .. 1.3,
/// and `extra` flags, into `dir/name`.
fn k_sweep(dir: &std::path::Path, name: &str, count: u32, extra: &[&str]) -> std::path::PathBuf {
    let out = dir.join(name);
    let axis = format!("k=0.8:1.3:{count}");
    let mut args = vec![
        "scan",
        "--axis",
        &axis,
        "--set",
        "omega=0.75",
        "--set",
        "mu=0.2",
        "--continuation",
        "forward",
        "--floquet",
        "--engine",
        "cpu",
        "--quiet",
    ];
    args.extend_from_slice(extra);
    args.extend(["--out", out.to_str().unwrap()]);
    rotorsweep(&args);
    out
}

/// Where the cascade's first three doublings are located (K), from a sweep's
/// `bifurcations.csv`, checked against its class changes.
fn doublings(out: &std::path::Path) -> Vec<f64> {
    let summary = common::csv_rows(&out.join("summary.csv"));
    let k = |p: &str| {
        summary[p.parse::<usize>().unwrap()]["k"]
            .parse::<f64>()
            .unwrap()
    };
    let found = common::csv_rows(&out.join("bifurcations.csv"));
    let mut at = Vec::new();
    for b in &found {
        assert_eq!(b["type"], "period-doubling", "{b:?}");
        // The third doubling of a coarse sweep falls between cells where the multipliers
        // move too fast to extrapolate: its midpoint stands.
        assert!(
            ["multiplier", "midpoint"].contains(&b["located"].as_str()),
            "{b:?}"
        );
        let (from, to) = (
            &summary[b["from_point"].parse::<usize>().unwrap()],
            &summary[b["to_point"].parse::<usize>().unwrap()],
        );
        assert_ne!(from["period"], to["period"], "{b:?}");
        let x: f64 = b["at"].parse().unwrap();
        assert!(k(&b["from_point"]) <= x && x <= k(&b["to_point"]), "{b:?}");
        at.push(x);
    }
    let periods: Vec<(String, String)> = found
        .iter()
        .map(|b| (b["from_period"].clone(), b["to_period"].clone()))
        .collect();
    let want = [("1", "2"), ("2", "4"), ("4", "8")].map(|(a, b)| (a.to_string(), b.to_string()));
    assert_eq!(periods, want, "{found:?}");
    at
}

#[test]
fn a_k_sweep_locates_its_doublings_by_the_multipliers() {
    let dir = tempfile::tempdir().unwrap();
    let coarse = k_sweep(dir.path(), "k26", 26, &[]);
    let summary = common::csv_rows(&coarse.join("summary.csv"));
    // The P1 orbit's leading multiplier: real, negative, towards -1 as K nears the doubling.
    let mut last = 0.0;
    for r in summary.iter().filter(|r| r["period"] == "1") {
        let k: f64 = r["k"].parse().unwrap();
        let (re, im) = (
            r["floquet_re"].parse::<f64>().unwrap(),
            r["floquet_im"].parse::<f64>().unwrap(),
        );
        let margin: f64 = r["stability_margin"].parse().unwrap();
        assert!((margin - (1.0 - re.hypot(im))).abs() < 1e-12, "{r:?}");
        if k >= 0.9 {
            assert!(im == 0.0 && re < 0.0 && -re > last, "K {k}: {re} {im}");
            last = -re;
        }
    }
    assert!(last > 0.98, "{last}");
    let at = doublings(&coarse);
    // Twice the resolution moves each located doubling by under half the coarse step
    // (0.02): measured 0.0015, 0.0009, 0.0002.
    let fine = doublings(&k_sweep(dir.path(), "k51", 51, &[]));
    for (a, b) in at.iter().zip(&fine) {
        assert!((a - b).abs() < 0.01, "coarse {at:?} fine {fine:?}");
    }
    eprintln!("doublings at K {at:?} (coarse), {fine:?} (fine)");
    // --refine bisects each with extra runs and extrapolates the nearest runs' critical
    // multiplier: 8 bisections agree with 12 to 1e-4, and each value stays in its pair's
    // bracket.
    let refined = |n: &str| {
        let out = k_sweep(dir.path(), &format!("refine{n}"), 26, &["--refine", n]);
        let rows = common::csv_rows(&out.join("bifurcations.csv"));
        assert!(rows.iter().all(|r| r["located"] == "refined"), "{rows:?}");
        rows.iter()
            .map(|r| r["at"].parse::<f64>().unwrap())
            .collect::<Vec<_>>()
    };
    let (r8, r12) = (refined("8"), refined("12"));
    for ((a, b), c) in r8.iter().zip(&r12).zip(&fine) {
        assert!((a - b).abs() < 1e-4, "{r8:?} {r12:?}");
        // The fine grid's extrapolation from cells 0.01 apart: measured within 0.0016.
        assert!((a - c).abs() < 0.002, "{r8:?} {fine:?}");
    }
    eprintln!("refined (8 bisections): {r8:?}, (12): {r12:?}");
    // The diagram draws them and the margin under it.
    assert!(coarse.join("bifurcation_xj.png").is_file());
    // The multipliers went to hits.mcap too: a reclassify from it gives the same table.
    let again = dir.path().join("again");
    rotorsweep(&[
        "reclassify",
        coarse.join("hits.mcap").to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
    ]);
    assert_eq!(
        std::fs::read(again.join("bifurcations.csv")).unwrap(),
        std::fs::read(coarse.join("bifurcations.csv")).unwrap()
    );
}

#[test]
fn symmetric_copies_of_an_orbit_share_their_multipliers() {
    // K 0.5: the coexisting P1 orbits are images of one another under the quarter turn
    // (W = 0), so their monodromies are similar matrices. They agree to the settled states'
    // own accuracy (measured 5e-5), not exactly.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("k0.5");
    rotorsweep(&[
        "scan",
        "--axis",
        "k=0.5:0.5:1",
        "--set",
        "omega=0.75",
        "--set",
        "mu=0.2",
        "--starts",
        "32",
        "--start-range",
        "xj=-0.45:0.45",
        "--start-range",
        "yj=-0.45:0.45",
        "--floquet",
        "--engine",
        "cpu",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    let a = common::csv_rows(&out.join("attractors.csv"));
    assert!(a.len() >= 3, "{a:?}");
    let lead = |r: &std::collections::BTreeMap<String, String>| {
        (
            r["floquet_re"].parse::<f64>().unwrap(),
            r["floquet_im"].parse::<f64>().unwrap().abs(),
        )
    };
    let first = lead(&a[0]);
    for r in &a {
        let (re, im) = lead(r);
        assert!(
            (re - first.0).abs() < 1e-3 && (im - first.1).abs() < 1e-3,
            "{a:?}"
        );
    }
    // The summary's leading multiplier is its dominant attractor's.
    let s = common::csv_rows(&out.join("summary.csv"));
    assert_eq!(s[0]["floquet_re"], a[0]["floquet_re"]);
}
