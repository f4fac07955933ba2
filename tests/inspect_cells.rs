//! `inspect DIR --point N` reruns a scan's cell exactly: for a cell of every class found in
//! a fresh map (cpu, f64), a map with diverging cells, a cpu-f32 map, and a continuation
//! sweep (whose cells start where the previous one ended: the start state comes from
//! hits.mcap), the inspected class is the class summary.csv gives the cell. `--at` finds the
//! nearest cell.

use std::collections::BTreeMap;
use std::path::Path;

mod common;

/// The first point of each period code in a scan's summary.csv.
fn one_per_class(dir: &Path) -> BTreeMap<i32, u64> {
    let mut m = BTreeMap::new();
    for (p, c) in rotorsweep::sink::csv::read_summary_periods(&dir.join("summary.csv")).unwrap() {
        m.entry(c).or_insert(p);
    }
    m
}

/// Inspect point `p` of `dir`; the stdout report.
fn inspect(dir: &Path, p: u64, out: &Path) -> String {
    let o = common::rotorsweep_ok(&[
        "inspect",
        dir.to_str().unwrap(),
        "--point",
        &p.to_string(),
        "--out",
        out.to_str().unwrap(),
        "--force",
    ]);
    String::from_utf8(o.stdout).unwrap()
}

/// Every class of `dir` inspected gives the scan's class; returns the codes seen.
fn every_class_reproduces(dir: &Path, tmp: &Path) -> Vec<i32> {
    let classes = one_per_class(dir);
    for (&code, &p) in &classes {
        let report = inspect(dir, p, &tmp.join("i"));
        assert!(
            report.contains("(same)"),
            "code {code}, point {p}:\n{report}"
        );
    }
    classes.into_keys().collect()
}

fn scan(args: &[&str], out: &Path) {
    let mut a = vec!["scan"];
    a.extend_from_slice(args);
    a.extend(["--out", out.to_str().unwrap(), "--quiet"]);
    common::rotorsweep_ok(&a);
}

#[test]
fn inspect_point_reproduces_cells_of_every_class() {
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();
    let m = t.join("m");
    let common_flags = ["--transient", "150", "--record", "48"];
    let mut a = vec![
        "--axis",
        "omega=0.3:3:24",
        "--axis",
        "k=0:5:20",
        "--engine",
        "cpu",
    ];
    a.extend(common_flags);
    scan(&a, &m);
    let mut seen = every_class_reproduces(&m, t);
    let dv = t.join("dv");
    let mut a = vec![
        "--axis",
        "u=0.05:1.2:12",
        "--axis",
        "omega=0.5:2:4",
        "--engine",
        "cpu",
    ];
    a.extend(common_flags);
    scan(&a, &dv);
    seen.extend(every_class_reproduces(&dv, t));
    let f = t.join("f32");
    let mut a = vec![
        "--axis",
        "omega=0.3:3:12",
        "--axis",
        "k=0:5:10",
        "--engine",
        "cpu-f32",
    ];
    a.extend(common_flags);
    scan(&a, &f);
    seen.extend(every_class_reproduces(&f, t));
    let report = inspect(&f, 5, &t.join("i"));
    assert!(report.contains("f32 RK4"), "{report}");
    // Periodic, non-synchronous and diverged, and several periods.
    assert!(seen.contains(&-1) && seen.contains(&0), "{seen:?}");
    assert!(seen.iter().filter(|&&c| c > 0).count() >= 5, "{seen:?}");
}

#[test]
fn inspect_point_reproduces_continuation_cells_from_their_recorded_start() {
    let tmp = tempfile::tempdir().unwrap();
    let b = tmp.path().join("b");
    scan(
        &[
            "--axis",
            "k=0:5:30",
            "--set",
            "omega=0.75",
            "--continuation",
            "--transient",
            "150",
            "--record",
            "48",
            "--engine",
            "cpu",
        ],
        &b,
    );
    let classes = one_per_class(&b);
    assert!(classes.len() >= 3, "{classes:?}");
    // Every cell, not only one per class: each depends on the whole chain before it.
    for p in 0..30 {
        let report = inspect(&b, p, &tmp.path().join("i"));
        assert!(report.contains("(same)"), "point {p}:\n{report}");
    }
    // The same cell from a fresh start is another run: the recorded start is what matters.
    let o = common::rotorsweep_ok(&[
        "inspect",
        b.to_str().unwrap(),
        "--at",
        "k=2.9",
        "--out",
        tmp.path().join("at").to_str().unwrap(),
    ]);
    let report = String::from_utf8(o.stdout).unwrap();
    assert!(report.contains("cell 17 of"), "{report}");
}

#[test]
fn inspect_cell_flags_are_checked() {
    let tmp = tempfile::tempdir().unwrap();
    let m = tmp.path().join("m");
    scan(
        &[
            "--axis",
            "omega=0.5:2:4",
            "--axis",
            "k=0:4:3",
            "--transient",
            "20",
            "--record",
            "40",
            "--engine",
            "cpu",
        ],
        &m,
    );
    let d = m.to_str().unwrap();
    let out = tmp.path().join("i");
    let o = out.to_str().unwrap();
    for (args, needle) in [
        (
            vec!["inspect", d, "--point", "12", "--out", o],
            "--point 12: allowed 0..=11",
        ),
        (
            vec!["inspect", d, "--at", "omega=1", "--out", o],
            "no value for axis k",
        ),
        (
            vec!["inspect", d, "--at", "mu=1,k=1", "--out", o],
            "--at mu: not an axis",
        ),
        (
            vec!["inspect", d, "--point", "1", "--set", "mu=0.1", "--out", o],
            "--set: not with",
        ),
        (vec!["inspect", d, "--out", o], "give --point N or --at"),
    ] {
        let r = common::rotorsweep(&args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?} created the output directory");
    }
}

/// `inspect --direction` reruns either sweep of a `--continuation both` scan from the state
/// that run started from: every cell of both sweeps (over the hysteresis window K 2.5..4.9,
/// where the sweeps end on different branches) reruns to the class its own row gives.
#[test]
fn inspect_reruns_either_sweep_of_a_both_way_scan() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().join("both");
    common::Scan::over(&["k=2.5:4.9:7"])
        .set(&["omega=0.75", "mu=0.2"])
        .with("--continuation", "both")
        .periods(200, 40)
        .switch("--no-plots")
        .run(&d);
    // Some cell's two sweeps end on different classes: the backward rerun is that cell's.
    let rows = rotorsweep::sink::csv::read_summary_periods(&d.join("summary.csv")).unwrap();
    let differs = rows.chunks(2).filter(|r| r[0].1 != r[1].1).count();
    assert!(differs > 0, "{rows:?}");
    for dir in ["forward", "backward"] {
        for p in 0..7 {
            let out = tmp.path().join(format!("i-{dir}-{p}"));
            let o = common::rotorsweep_ok(&[
                "inspect",
                d.to_str().unwrap(),
                "--point",
                &p.to_string(),
                "--direction",
                dir,
                "--out",
                out.to_str().unwrap(),
            ]);
            let text = String::from_utf8_lossy(&o.stdout);
            assert!(text.contains(&format!("{dir} sweep")), "{text}");
            assert!(text.contains("(same)"), "{dir} point {p}: {text}");
        }
    }
}

/// `inspect --attractor A` reruns the first start that reached attractor A (its
/// `rep_start`), and `--start S` any start: each reruns to the class its row gives.
#[test]
fn inspect_reruns_a_chosen_start_or_attractor_of_a_multi_start_cell() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().join("ms");
    common::Scan::over(&["k=0.5:1.1:2"])
        .set(&["omega=0.75", "mu=0.2"])
        .with("--starts", "16")
        .with("--start-range", "xj=-0.5:0.5")
        .with("--start-range", "yj=-0.5:0.5")
        .switch("--no-plots")
        .run(&d);
    let table = rotorsweep::sink::csv::Columns::read(&d.join("attractors.csv")).unwrap();
    let (points, ids) = (table.get("point").unwrap(), table.get("attractor").unwrap());
    let (periods, reps) = (
        table.get("period").unwrap(),
        table.get("rep_start").unwrap(),
    );
    assert!(points.len() >= 4, "{points:?}");
    for k in 0..points.len() {
        let out = tmp.path().join(format!("a{k}"));
        let o = common::rotorsweep_ok(&[
            "inspect",
            d.to_str().unwrap(),
            "--point",
            &points[k],
            "--attractor",
            &ids[k],
            "--out",
            out.to_str().unwrap(),
        ]);
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(text.contains(&format!("start {} of 16", reps[k])), "{text}");
        let class = match periods[k].parse::<i32>().unwrap() {
            p if p > 0 => format!("P{p}"),
            0 => "non-synchronous".into(),
            _ => "diverged".into(),
        };
        assert!(text.contains(&format!("class:    {class} (")), "{text}");
        assert!(text.contains("(same)"), "{text}");
    }
    let out = tmp.path().join("s");
    let o = common::rotorsweep(&[
        "inspect",
        d.to_str().unwrap(),
        "--point",
        "1",
        "--start",
        "16",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--start 16: allowed 0..=15"));
    assert!(!out.exists());
}
