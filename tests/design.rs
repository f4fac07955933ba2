//! Design studies: a 5-axis grid, a Sobol sample and a point list run through the same
//! tiles, kill -9 and resume, shards and merge as a 2-axis map; a listed point equals the
//! same point scanned alone.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

mod common;
use common::{rotorsweep_ok, BIN};

const NUMERICS: &[&str] = &[
    "--transient",
    "120",
    "--record",
    "40",
    "--engine",
    "cpu",
    "--tile",
    "16",
    "--quiet",
];

/// A 5-axis grid of 3 x 3 x 2 x 3 x 2 = 108 points, one with a log axis and one a list.
const GRID: &[&str] = &[
    "--axis",
    "omega=0.5:2:3",
    "--axis",
    "k=0:4:3",
    "--axis",
    "mu=0,0.2",
    "--axis",
    "d=0.3:1:3:log",
    "--axis",
    "p=1.5:2.5:2",
];

/// A 4-parameter Sobol sample of 4096 points (a few seconds with this transient).
const SAMPLE: &[&str] = &[
    "--sample",
    "sobol:4096",
    "--range",
    "omega=0.5:3",
    "--range",
    "k=0:5",
    "--range",
    "p=1.5:3",
    "--range",
    "d=0.3:1:log",
    "--seed",
    "11",
];

fn scan(plan: &[&str], out: &Path, extra: &[&str]) {
    let mut a = vec!["scan"];
    a.extend_from_slice(plan);
    a.extend_from_slice(NUMERICS);
    a.extend_from_slice(extra);
    a.extend_from_slice(&["--out", out.to_str().unwrap()]);
    rotorsweep_ok(&a);
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap()
}

/// Kill the scan of `plan` at a few moments, resume to the end, compare with `reference`.
fn killed_and_resumed_equals(plan: &[&str], dir: &Path, reference: &Path) {
    let out = dir.join("killed");
    let o = out.to_str().unwrap();
    let mut first = vec!["scan"];
    first.extend_from_slice(plan);
    first.extend_from_slice(NUMERICS);
    first.extend_from_slice(&["--out", o]);
    for (i, delay) in [150u64, 250, 200].into_iter().enumerate() {
        let args: Vec<&str> = if i == 0 {
            first.clone()
        } else {
            vec!["scan", "--resume", o, "--quiet"]
        };
        let mut child = Command::new(BIN)
            .args(&args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(delay));
        let _ = child.kill(); // SIGKILL
        let _ = child.wait();
    }
    let done = Command::new(BIN)
        .args(["scan", "--resume", o, "--quiet"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&done.stderr);
    assert!(
        done.status.success() || stderr.contains("already complete"),
        "{stderr}"
    );
    assert_eq!(
        read(&out.join("summary.csv")),
        read(&reference.join("summary.csv"))
    );
}

/// Two shards of `plan` merged equal `reference`.
fn sharded_and_merged_equals(plan: &[&str], dir: &Path, reference: &Path) {
    let sh = dir.join("sh");
    for i in 0..2 {
        scan(plan, &sh, &["--shard", &format!("{i}/2")]);
    }
    let merged = dir.join("merged");
    let s0 = sh.join("shard-0000-of-0002");
    let s1 = sh.join("shard-0001-of-0002");
    rotorsweep_ok(&[
        "merge",
        s1.to_str().unwrap(),
        s0.to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    assert_eq!(
        read(&merged.join("summary.csv")),
        read(&reference.join("summary.csv"))
    );
}

#[test]
fn a_5_axis_grid_resumes_shards_and_merges() {
    let dir = tempfile::tempdir().unwrap();
    let reference = dir.path().join("reference");
    scan(GRID, &reference, &[]);
    let summary = read(&reference.join("summary.csv"));
    assert_eq!(summary.lines().count(), 1 + 108);
    let header = summary.lines().next().unwrap();
    assert!(
        header.starts_with("point,omega,mu,k,p,d,period,status,xd,yd,xj,yj,journal_radius_max,"),
        "{header}"
    );
    // The log axis's values are geometric and print exactly.
    let mut d: Vec<f64> = summary
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(5).unwrap().parse().unwrap())
        .collect();
    d.sort_by(f64::total_cmp);
    d.dedup();
    assert_eq!(d.len(), 3);
    assert_eq!((d[0], d[2]), (0.3, 1.0));
    assert!((d[1] - 0.3f64.sqrt()).abs() < 1e-15, "{d:?}");
    // Maps named by the values of the axes after the first two.
    assert!(reference.join("period_map_mu=0.2_d=1_p=2.5.png").exists());
    killed_and_resumed_equals(GRID, dir.path(), &reference);
    sharded_and_merged_equals(GRID, dir.path(), &reference);
}

#[test]
fn a_sobol_sample_resumes_shards_and_merges() {
    let dir = tempfile::tempdir().unwrap();
    let reference = dir.path().join("reference");
    scan(SAMPLE, &reference, &[]);
    let summary = read(&reference.join("summary.csv"));
    assert_eq!(summary.lines().count(), 1 + 4096);
    assert!(summary.starts_with("point,omega,mu,k,p,d,"));
    // Recorded in scan.json with its rows, and repeatable from it.
    let plan: serde_json::Value =
        serde_json::from_str(&read(&reference.join("scan.json"))).unwrap();
    let points = &plan["plan"]["points"];
    assert_eq!(points["sample"]["method"], "sobol");
    assert_eq!(points["sample"]["seed"], 11);
    assert_eq!(points["rows"].as_array().unwrap().len(), 4096);
    killed_and_resumed_equals(SAMPLE, dir.path(), &reference);
    sharded_and_merged_equals(SAMPLE, dir.path(), &reference);
}

#[test]
fn a_listed_point_equals_the_same_point_scanned_alone() {
    let dir = tempfile::tempdir().unwrap();
    let list = dir.path().join("points.csv");
    std::fs::write(
        &list,
        "# chosen designs\nomega,k,p,xj0\n0.75,2.5,2,0.1\n1.5,1,1.8,-0.2\n2.2,0,2.5,0\n",
    )
    .unwrap();
    let out = dir.path().join("list");
    scan(&["--points", list.to_str().unwrap()], &out, &[]);
    let rows: Vec<String> = read(&out.join("summary.csv"))
        .lines()
        .skip(1)
        .map(String::from)
        .collect();
    assert_eq!(rows.len(), 3);
    for (i, (omega, k, p, xj)) in [
        ("0.75", "2.5", "2", "0.1"),
        ("1.5", "1", "1.8", "-0.2"),
        ("2.2", "0", "2.5", "0"),
    ]
    .into_iter()
    .enumerate()
    {
        let alone = dir.path().join(format!("alone{i}"));
        let initial = format!("0,0,{xj},0,0,0,0,0");
        scan(
            &[
                "--axis",
                &format!("omega={omega}:{omega}:1"),
                "--set",
                &format!("k={k}"),
                "--set",
                &format!("p={p}"),
                "--initial",
                &initial,
            ],
            &alone,
            &[],
        );
        let a = read(&alone.join("summary.csv"));
        let a = a.lines().nth(1).unwrap();
        // The same class and last section hit (the columns after the parameters).
        let tail = |l: &str| {
            l.rsplitn(7, ',')
                .take(6)
                .map(String::from)
                .collect::<Vec<_>>()
        };
        assert_eq!(tail(&rows[i]), tail(a), "point {i}");
    }
}

/// Period code of a summary row (p, 0 non-synchronous, -1 diverged) and its columns.
fn rows_of(summary: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut l = summary.lines();
    let header = l.next().unwrap().split(',').map(String::from).collect();
    (
        header,
        l.map(|r| r.split(',').map(String::from).collect())
            .collect(),
    )
}

#[test]
fn reduce_gives_the_fraction_of_each_cell_and_refuses_bad_requests() {
    let dir = tempfile::tempdir().unwrap();
    let scan_dir = dir.path().join("grid");
    scan(GRID, &scan_dir, &[]);
    let out = dir.path().join("reduced");
    rotorsweep_ok(&[
        "reduce",
        scan_dir.to_str().unwrap(),
        "--over",
        "omega,k,mu",
        "--stat",
        "fraction:P1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(out.join("reduced_map.png").exists());
    // Every (d, p) cell: the share of its 3 x 3 x 2 points that are P1, from summary.csv.
    let (h, rows) = rows_of(&read(&scan_dir.join("summary.csv")));
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    let (ip, id, iper, ist) = (col("p"), col("d"), col("period"), col("status"));
    let (rh, reduced) = rows_of(&read(&out.join("reduced.csv")));
    assert_eq!(rh, ["d", "p", "points", "value"]);
    assert_eq!(reduced.len(), 2 * 3);
    for r in &reduced {
        let cell: Vec<&Vec<String>> = rows
            .iter()
            .filter(|x| x[id] == r[0] && x[ip] == r[1])
            .collect();
        let p1 = cell
            .iter()
            .filter(|x| x[ist] == "periodic" && x[iper] == "1")
            .count();
        assert_eq!(r[2], "18");
        assert_eq!(r[3].parse::<f64>().unwrap(), p1 as f64 / 18.0, "cell {r:?}");
    }
    // Bad requests: exit 2, the flag named, nothing written.
    for (args, needle) in [
        (
            vec!["--over", "zeta", "--stat", "fraction:P1"],
            "--over = zeta",
        ),
        (
            vec!["--over", "omega", "--stat", "mean:P1"],
            "--stat = mean:P1",
        ),
        (
            vec!["--over", "omega", "--stat", "fraction:P0"],
            "--stat class = P0",
        ),
        (
            vec!["--over", "omega", "--stat", "max:lyapunov"],
            "scan with --lyapunov",
        ),
        (
            vec!["--over", "omega,k", "--stat", "window:P1"],
            "exactly one axis",
        ),
    ] {
        let bad = dir.path().join("bad");
        let mut a = vec![
            "reduce",
            scan_dir.to_str().unwrap(),
            "--out",
            bad.to_str().unwrap(),
        ];
        a.extend(args);
        let o = common::rotorsweep(&a);
        assert_eq!(o.status.code(), Some(2), "{a:?}");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains(needle),
            "{a:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(!bad.join("reduced.csv").exists());
    }
}

#[test]
fn a_sample_reduces_to_a_binned_map_with_pairs_and_class_fractions() {
    let dir = tempfile::tempdir().unwrap();
    let scan_dir = dir.path().join("sample");
    scan(SAMPLE, &scan_dir, &[]);
    let out = dir.path().join("reduced");
    rotorsweep_ok(&[
        "reduce",
        scan_dir.to_str().unwrap(),
        "--over",
        "omega,k",
        "--stat",
        "fraction:periodic",
        "--bins",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]);
    for f in [
        "reduced_map.png",
        "pairs.png",
        "class_fractions.csv",
        "reduce.json",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let (_, reduced) = rows_of(&read(&out.join("reduced.csv")));
    // Every point lands in one of the 4 x 4 (p, d) bins.
    let total: u64 = reduced.iter().map(|r| r[2].parse::<u64>().unwrap()).sum();
    assert_eq!(total, 4096);
    assert!(reduced.len() <= 16);
    let (h, fr) = rows_of(&read(&out.join("class_fractions.csv")));
    assert_eq!(&h[..4], ["parameter", "bin_lo", "bin_hi", "points"]);
    assert_eq!(fr.len(), 4 * 4);
    for r in &fr {
        let s: f64 = r[4..]
            .iter()
            .filter(|x| !x.is_empty())
            .map(|x| x.parse::<f64>().unwrap())
            .sum();
        assert!(r[3] == "0" || (s - 1.0).abs() < 1e-9, "{r:?}");
    }
}

#[test]
fn bad_design_flags_exit_2_naming_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let scan_dir = dir.path().join("grid");
    scan(GRID, &scan_dir, &["--no-hits"]);
    let s = scan_dir.to_str().unwrap();
    let out = dir.path().join("o");
    let o = out.to_str().unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec![
                "scan", "--sample", "lhs:8", "--range", "k=0:5", "--seed", "x", "--out", o,
            ],
            "--seed",
        ),
        (
            vec![
                "scan",
                "--axis",
                "k=0:5:2",
                "--early-exit",
                "--no-early-exit",
                "--out",
                o,
            ],
            "--early-exit and --no-early-exit",
        ),
        (
            vec![
                "reduce",
                s,
                "--over",
                "omega",
                "--stat",
                "fraction:P1",
                "--bins",
                "0",
                "--out",
                o,
            ],
            "--bins = 0",
        ),
        (vec!["export", s, "--format", "hdf5"], "--format"),
        (vec!["export", s, "--hits", "parquet"], "--hits parquet"),
        (vec!["export", s, "--hits", "csv"], "--hits"),
    ];
    for (args, needle) in cases {
        let r = common::rotorsweep(&args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?} wrote {o}");
    }
    // An export over an existing file needs --force.
    common::rotorsweep_ok(&["export", s]);
    let r = common::rotorsweep(&["export", s]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("pass --force"));
    common::rotorsweep_ok(&["export", s, "--force"]);
}

#[test]
fn a_printed_sample_config_runs_the_same_plan() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    let o = out.to_str().unwrap();
    let mut args = vec!["scan"];
    args.extend_from_slice(SAMPLE);
    args.extend_from_slice(&["--out", o, "--print-config"]);
    let printed = String::from_utf8(rotorsweep_ok(&args).stdout).unwrap();
    // The sampled parameters are not also fixed in [set].
    let set = printed.split("[set]").nth(1).unwrap_or("");
    for p in ["omega", "k", "p", "d"] {
        assert!(
            !set.lines().any(|l| l.starts_with(&format!("{p} ="))),
            "{p} fixed too:\n{printed}"
        );
    }
    let cfg = dir.path().join("s.toml");
    std::fs::write(&cfg, &printed).unwrap();
    let again = rotorsweep_ok(&["scan", "--config", cfg.to_str().unwrap(), "--print-config"]);
    assert_eq!(String::from_utf8(again.stdout).unwrap(), printed);
}
