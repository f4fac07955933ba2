//! Families of attractors (issue 37): at the seed's K 0.5 point the coexisting P1 orbits are
//! images of one another under the quarter turn with a quarter-period shift, and a scan says
//! they are one family; with gravity (W > 0) the near-copies are not exact images and no
//! family merges them. Each image is checked independently of `rotorsweep::family`: carried
//! 3T/4 by the Dormand–Prince reference at tight tolerances, then turned.

use std::collections::BTreeMap;
use std::path::Path;

use rotorsweep::attractor::CYCLE_TOL_FACTOR;
use rotorsweep::integrate::dopri5::{Dopri5, Options};
use rotorsweep::model::{rhs, Coeffs, Params, State};
use rotorsweep::plan::Numerics;

mod common;
use common::{csv_rows as read_csv, rotorsweep_ok};

/// How close the integrated image of a settled P1 orbit lands on another attractor's
/// section state: the runs' own settling (their hits stop moving by `--tol` a period, and
/// these orbits contract far faster) and the rk4 step's error, both far below this.
const IMAGE_TOL: f64 = 1e-6;

/// A one-point multi-start scan at Omega 0.75, mu 0.2, K 0.5 with `extra` settings; its
/// attractors.csv rows and stdout.
fn k05(out: &Path, extra: &[&str]) -> (Vec<BTreeMap<String, String>>, String) {
    let mut a = vec![
        "scan",
        "--engine",
        "cpu",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "omega=0.75",
        "--set",
        "mu=0.2",
        "--set",
        "k=0.5",
        "--starts",
        "256",
        "--start-range",
        "xj=-0.5:0.5",
        "--start-range",
        "yj=-0.5:0.5",
    ];
    a.extend(extra);
    let o = rotorsweep_ok(&a);
    let rows = read_csv(&out.join("attractors.csv"));
    (rows, String::from_utf8(o.stdout).unwrap())
}

fn final_state(row: &BTreeMap<String, String>) -> State<f64> {
    let names = ["xd", "yd", "xj", "yj", "vxd", "vyd", "vxj", "vyj"];
    std::array::from_fn(|i| row[&format!("final_{}", names[i])].parse().unwrap())
}

/// The quarter turn's image of section state `s`: `s` carried 3T/4 (Dormand–Prince,
/// rtol 1e-12), then (x, y) -> (-y, x) on each pair.
fn turned(p: &Params, s: &State<f64>) -> State<f64> {
    let c = Coeffs::<f64>::new(p);
    let mut solver = Dopri5::<8>::new(Options {
        rtol: 1e-12,
        atol: 1e-14,
        h_max: p.period() / 64.0,
        max_steps: 10_000_000,
    });
    let mut y = *s;
    let f = |t: f64, y: &[f64; 8]| rhs(&c, (p.omega * t).cos(), (p.omega * t).sin(), y);
    solver.integrate(f, 0.0, 0.75 * p.period(), &mut y).unwrap();
    let mut out = y;
    for k in [0, 2, 4, 6] {
        out[k] = -y[k + 1];
        out[k + 1] = y[k];
    }
    out
}

/// Position distance (max norm) from the image of each attractor to the nearest attractor
/// other than itself, and that attractor's index.
fn image_gaps(p: &Params, rows: &[BTreeMap<String, String>]) -> Vec<(f64, usize)> {
    let states: Vec<State<f64>> = rows.iter().map(final_state).collect();
    states
        .iter()
        .enumerate()
        .map(|(a, s)| {
            let img = turned(p, s);
            (0..states.len())
                .filter(|&b| b != a)
                .map(|b| {
                    let d = (0..4)
                        .map(|i| (img[i] - states[b][i]).abs())
                        .fold(0.0, f64::max);
                    (d, b)
                })
                .min_by(|x, y| x.0.total_cmp(&y.0))
                .unwrap()
        })
        .collect()
}

fn seed_k05() -> Params {
    Params {
        omega: 0.75,
        mu: 0.2,
        k: 0.5,
        ..Params::SEED
    }
}

#[test]
fn k05_has_four_attractors_in_one_family() {
    let tmp = tempfile::tempdir().unwrap();
    let (rows, stdout) = k05(&tmp.path().join("k05"), &[]);
    assert_eq!(rows.len(), 4, "{rows:?}");
    assert!(
        rows.iter()
            .all(|r| r["period"] == "1" && r["family"] == "0"),
        "{rows:?}"
    );
    // Independently: each one's quarter-turn image is another of the four, and the turn
    // cycles through all of them (R^4 = 1, no fixed attractor).
    let gaps = image_gaps(&seed_k05(), &rows);
    println!("K 0.5 image gaps: {gaps:?}");
    assert!(gaps.iter().all(|(d, _)| *d < IMAGE_TOL), "{gaps:?}");
    let mut a = 0;
    let mut seen = vec![a];
    for _ in 0..3 {
        a = gaps[a].1;
        seen.push(a);
    }
    seen.sort_unstable();
    assert_eq!(seen, vec![0, 1, 2, 3], "{gaps:?}");
    assert_eq!(gaps[a].1, 0, "four turns come back: {gaps:?}");
    assert!(
        stdout.contains("attractors: 4 attractors in 1 family (256 starts"),
        "{stdout}"
    );
    let summary = read_csv(&tmp.path().join("k05/summary.csv"));
    assert_eq!(
        (&summary[0]["attractors"][..], &summary[0]["families"][..]),
        ("4", "1")
    );
}

#[test]
fn with_gravity_near_copies_are_not_one_family() {
    let tmp = tempfile::tempdir().unwrap();
    let (rows, stdout) = k05(&tmp.path().join("w"), &["--set", "w=0.001"]);
    assert_eq!(rows.len(), 4, "{rows:?}");
    let families: Vec<&str> = rows.iter().map(|r| &r["family"][..]).collect();
    assert_eq!(families, ["0", "1", "2", "3"], "{stdout}");
    // They are near-copies, but none is the exact image of another: its turned image lies
    // farther from every other attractor than the matching rules' tolerance.
    let p = Params {
        w: 0.001,
        ..seed_k05()
    };
    let gaps = image_gaps(&p, &rows);
    println!("W 0.001 image gaps: {gaps:?}");
    let tol = CYCLE_TOL_FACTOR * Numerics::default().tol;
    assert!(gaps.iter().all(|(d, _)| *d > tol && *d < 0.1), "{gaps:?}");
}

/// Max-norm distance of two section points (xd, yd, xj, yj) of attractors.csv rows.
fn section_gap(a: &BTreeMap<String, String>, b: &BTreeMap<String, String>) -> f64 {
    ["xd", "yd", "xj", "yj"]
        .iter()
        .map(|k| (a[*k].parse::<f64>().unwrap() - b[*k].parse::<f64>().unwrap()).abs())
        .fold(0.0, f64::max)
}

#[test]
fn tracks_follow_the_k_sweeps_attractors_across_the_first_doubling() {
    // K 0.3 .. 1.05 in 0.05: the four P1 orbits persist and double (K 0.947) into P2.
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("tk");
    let o = rotorsweep_ok(&[
        "scan",
        "--engine",
        "cpu",
        "--out",
        out.to_str().unwrap(),
        "--axis",
        "k=0.3:1.05:16",
        "--set",
        "omega=0.75",
        "--set",
        "mu=0.2",
        "--starts",
        "64",
        "--start-range",
        "xj=-0.5:0.5",
        "--start-range",
        "yj=-0.5:0.5",
    ]);
    let stdout = String::from_utf8(o.stdout).unwrap();
    assert!(stdout.contains("basin_fraction.png"), "{stdout}");
    let rows = read_csv(&out.join("attractors.csv"));
    let mut by_track: BTreeMap<u64, Vec<&BTreeMap<String, String>>> = BTreeMap::new();
    for r in &rows {
        by_track
            .entry(r["track"].parse().unwrap())
            .or_default()
            .push(r);
    }
    // The two largest basins' tracks span the sweep, through the doubling.
    let spanning: Vec<u64> = by_track
        .iter()
        .filter(|(_, v)| v.len() == 16)
        .map(|(t, _)| *t)
        .collect();
    assert!(spanning.len() >= 2, "{by_track:?}");
    for t in &spanning {
        let v = &by_track[t];
        assert_eq!(
            (&v[0]["period"][..], &v[15]["period"][..]),
            ("1", "2"),
            "track {t}"
        );
        // Followed by state: at each step the track's attractor is, of the spanning
        // tracks' attractors there, the nearest to where it was. (Not of all attractors:
        // next to the doubling slow runs make stragglers beside a cycle.)
        for k in 1..16 {
            let step = section_gap(v[k - 1], v[k]);
            for u in spanning.iter().filter(|u| *u != t) {
                let other = section_gap(v[k - 1], by_track[u][k]);
                assert!(
                    other > step,
                    "track {t} step {k}: {step} vs track {u} {other}"
                );
            }
        }
    }
    // A track is one attractor per point.
    for (t, v) in &by_track {
        let mut points: Vec<&str> = v.iter().map(|r| &r["point"][..]).collect();
        points.dedup();
        assert_eq!(points.len(), v.len(), "track {t}");
    }
}

#[test]
fn a_backward_mirror_branch_is_named_one_family_not_hysteresis() {
    // K 3.9 .. 5 of the seed's both-way sweep from K 3.4 in steps of 0.05: the backward
    // sweep stays on the forward orbit's half-turn image (xJ about +0.3 against -0.36), a
    // different attractor of one class. (Which branch a sweep is on depends on its history:
    // from K 3.9 both directions take the same one.)
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("both");
    let o = rotorsweep_ok(&[
        "scan",
        "--engine",
        "cpu",
        "--out",
        out.to_str().unwrap(),
        "--axis",
        "k=3.4:5:33",
        "--set",
        "omega=0.75",
        "--set",
        "mu=0.2",
        "--continuation",
        "both",
        "--no-plots",
    ]);
    let stdout = String::from_utf8(o.stdout).unwrap();
    let rows = read_csv(&out.join("summary.csv"));
    // The data: both directions the same class at every point, on opposite sides in xJ.
    let opposite = rows
        .chunks(2)
        .filter(|r| {
            let xj = |k: usize| r[k]["xj"].parse::<f64>().unwrap_or(f64::NAN);
            r[0]["period"] == r[1]["period"] && xj(0) * xj(1) < 0.0
        })
        .count();
    assert!(opposite >= 20, "{rows:?}");
    let line = stdout
        .lines()
        .find(|l| l.starts_with("branches: 3.9 .. 5 "))
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(
        line.contains("half turn") && line.contains("one family, not hysteresis"),
        "{line}"
    );
    assert!(!stdout.contains("different branches"), "{stdout}");
}
