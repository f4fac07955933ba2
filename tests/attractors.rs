//! Coexisting attractors: a reference system with known bistability, and the rotor's
//! multi-start scans (basin maps re-run cell by cell, start order, GPU against CPU,
//! forward against backward sweeps, resume and merge byte for byte, the start index of every
//! hit in hits.mcap).

use std::collections::BTreeMap;
use std::path::Path;

use rotorsweep::attractor::{identify, Identified, Member, CYCLE_TOL_FACTOR};
use rotorsweep::classify::{run_class, Class};
use rotorsweep::engine::cpu::CpuEngine;
use rotorsweep::engine::{Engine, PointRun};
use rotorsweep::plan::{Numerics, Plan, StartRange, Starts};

mod common;
use common::{rotorsweep as run_bin, rotorsweep_ok};

/// The forced two-well Duffing oscillator x'' + 0.25 x' - x + x^3 = 0.1 cos t: for this weak
/// forcing each well holds one period-1 orbit, and no orbit crosses between the wells (the
/// energy barrier 1/4 is never reached once the transient has decayed). Its section hits
/// (t = 2 pi n) as a PointRun, with xj = x and yj = x'.
fn duffing(x0: f64, v0: f64) -> PointRun {
    let f = |t: f64, s: [f64; 2]| [s[1], -0.25 * s[1] + s[0] - s[0].powi(3) + 0.1 * t.cos()];
    let n = 400;
    let h = std::f64::consts::TAU / n as f64;
    let (mut s, mut t) = ([x0, v0], 0.0);
    let mut run = PointRun::empty(64);
    for period in 0..264 {
        for _ in 0..n {
            let k1 = f(t, s);
            let k2 = f(
                t + h / 2.0,
                [s[0] + h / 2.0 * k1[0], s[1] + h / 2.0 * k1[1]],
            );
            let k3 = f(
                t + h / 2.0,
                [s[0] + h / 2.0 * k2[0], s[1] + h / 2.0 * k2[1]],
            );
            let k4 = f(t + h, [s[0] + h * k3[0], s[1] + h * k3[1]]);
            for i in 0..2 {
                s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            t += h;
        }
        if period >= 200 {
            // Positions are compared in units of the air gap; scale the well into |x| < 1.
            run.hits
                .push([0.0, 0.0, 0.5 * s[0], 0.5 * s[1], 0.0, 0.0, 0.0, 0.0]);
        }
    }
    run.final_state = *run.hits.last().unwrap();
    run
}

fn members<'a>(runs: &'a [PointRun], classes: &'a [Class]) -> Vec<Member<'a>> {
    runs.iter()
        .zip(classes)
        .enumerate()
        .map(|(i, (run, &class))| Member {
            start: i as u32,
            run,
            class,
            floquet: None,
        })
        .collect()
}

fn the_bistable_duffing_oscillator_has_one_attractor_per_well() {
    let numerics = Numerics::default();
    let box_ = Starts {
        count: 64,
        ranges: vec![
            "xj=-1.8:1.8".parse::<StartRange>().unwrap(),
            "yj=-0.6:0.6".parse().unwrap(),
        ],
        seed: 3,
    };
    let runs: Vec<PointRun> = (0..64)
        .map(|i| {
            let s = box_.state(&[0.0; 8], i);
            duffing(s[2], s[3])
        })
        .collect();
    let classes: Vec<Class> = runs.iter().map(|r| run_class(r, &numerics)).collect();
    let id = identify(&members(&runs, &classes), &numerics);
    assert_eq!(id.count(), 2, "{:?}", id.attractors);
    let (a, b) = (&id.attractors[0], &id.attractors[1]);
    assert_eq!((a.class, b.class), (Class::Periodic(1), Class::Periodic(1)));
    assert_eq!(a.starts + b.starts, 64);
    // One orbit per well, and every start's attractor is the well it ended in.
    assert!(a.section.unwrap()[2] * b.section.unwrap()[2] < 0.0);
    for (run, &aid) in runs.iter().zip(&id.of_member) {
        let well = run.hits.last().unwrap()[2] > 0.0;
        let section = id.attractors[aid as usize].section.unwrap()[2] > 0.0;
        assert_eq!(well, section);
    }
    // The symmetry (x, t) -> (-x, t + pi) maps one basin onto the other: equal fractions in
    // a symmetric box, up to sampling (4 standard errors).
    assert!(
        (a.fraction - 0.5).abs() <= 4.0 * a.fraction_stderr.max(0.0625),
        "{a:?}"
    );
}

/// A rotor plan at the seed's K sweep point `k` (Omega 0.75, mu 0.2).
fn rotor_plan(k: f64, starts: u32) -> Plan {
    let mut plan = Plan::new(vec![format!("k={k}:{k}:1").parse().unwrap()]);
    plan.params.omega = 0.75;
    plan.params.mu = 0.2;
    plan.starts = Some(Starts {
        count: starts,
        ranges: vec![
            "xj=-0.4:0.4".parse().unwrap(),
            "yj=-0.4:0.4".parse().unwrap(),
        ],
        seed: 0,
    });
    plan
}

fn identified(plan: &Plan, runs: &[PointRun], order: impl Fn(usize) -> usize) -> Identified {
    let classes: Vec<Class> = runs.iter().map(|r| run_class(r, &plan.numerics)).collect();
    let m = members(runs, &classes);
    let permuted: Vec<Member> = (0..m.len()).map(|i| m[order(i)]).collect();
    identify(&permuted, &plan.numerics)
}

fn rotor_attractors_do_not_depend_on_start_order() {
    // K = 3.6: four coexisting P4 cycles (the rotor's symmetric family).
    let plan = rotor_plan(3.6, 24);
    plan.validate().unwrap();
    let runs = CpuEngine::<f64>::new()
        .run(&plan, 0..plan.n_runs())
        .unwrap();
    let n = runs.len();
    let a = identified(&plan, &runs, |i| i);
    let b = identified(&plan, &runs, |i| n - 1 - i);
    let c = identified(&plan, &runs, |i| (i * 7) % n);
    let view = |id: &Identified| {
        id.attractors
            .iter()
            .map(|a| (a.class, a.starts, a.section.map(|s| s[2].to_bits())))
            .collect::<Vec<_>>()
    };
    assert_eq!(view(&a), view(&b));
    assert_eq!(view(&a), view(&c));
    let p4 = a
        .attractors
        .iter()
        .filter(|x| x.class == Class::Periodic(4))
        .count();
    assert!(p4 >= 2, "K = 3.6 should show coexisting P4 cycles: {a:?}");
}

fn read_csv(path: &Path) -> Vec<BTreeMap<String, String>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            h.iter()
                .cloned()
                .zip(rec.iter().map(String::from))
                .collect()
        })
        .collect()
}

fn num(row: &BTreeMap<String, String>, k: &str) -> f64 {
    row[k]
        .parse()
        .unwrap_or_else(|_| panic!("{k} = {}", row[k]))
}

/// `rotorsweep scan --engine cpu --quiet --out OUT ARGS...`, which must succeed.
fn cpu_scan(out: &Path, args: &[&str]) -> std::process::Output {
    let mut a = vec![
        "scan",
        "--engine",
        "cpu",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ];
    a.extend(args);
    rotorsweep_ok(&a)
}

fn basin_map_cells_rerun_alone_reach_the_same_attractor() {
    let tmp = tempfile::tempdir().unwrap();
    let map = tmp.path().join("map");
    let fixed = ["--set", "k=3.6", "--set", "omega=0.75", "--set", "mu=0.2"];
    let mut args = vec!["--axis", "xj0=-0.4:0.4:5", "--axis", "yj0=-0.4:0.4:5"];
    args.extend(fixed);
    cpu_scan(&map, &args);
    assert!(map.join("basin_map.png").is_file());
    let starts = read_csv(&map.join("starts.csv"));
    let attractors = read_csv(&map.join("attractors.csv"));
    assert_eq!(starts.len(), 25);
    let tol = CYCLE_TOL_FACTOR * Numerics::default().tol;
    for cell in [0usize, 7, 12, 18, 24] {
        let s = &starts[cell];
        let (x, y) = (&s["xj0"], &s["yj0"]);
        let one = tmp.path().join(format!("cell{cell}"));
        let (ax, ay) = (format!("xj0={x}:{x}:1"), format!("yj0={y}:{y}:1"));
        let mut a = vec!["--no-plots", "--axis", &ax, "--axis", &ay];
        a.extend(fixed);
        cpu_scan(&one, &a);
        let alone = &read_csv(&one.join("attractors.csv"))[0];
        let id: i64 = s["attractor"].parse().unwrap();
        assert_eq!(alone["period"], s["period"], "cell {cell}");
        if id >= 0 {
            let ours = attractors
                .iter()
                .find(|r| r["attractor"] == id.to_string())
                .unwrap();
            for c in ["xd", "yd", "xj", "yj"] {
                let d = (num(alone, c) - num(ours, c)).abs();
                assert!(d <= tol, "cell {cell}: {c} differs by {d}");
            }
        }
    }
}

fn gpu_and_cpu_find_the_same_periodic_attractors() {
    let Some(mut guard) = common::gpu("gpu_and_cpu_find_the_same_periodic_attractors") else {
        return;
    };
    let gpu = guard.as_mut().unwrap();
    for k in [1.0, 3.6] {
        let plan = rotor_plan(k, 16);
        let g = gpu.run(&plan, 0..plan.n_runs()).unwrap();
        let c = CpuEngine::<f64>::new()
            .run(&plan, 0..plan.n_runs())
            .unwrap();
        let (ig, ic) = (identified(&plan, &g, |i| i), identified(&plan, &c, |i| i));
        let periodic = |id: &Identified| {
            id.attractors
                .iter()
                .filter(|a| matches!(a.class, Class::Periodic(_)))
                .map(|a| a.class)
                .collect::<Vec<_>>()
        };
        assert_eq!(periodic(&ig).len(), periodic(&ic).len(), "k = {k}");
        assert_eq!(
            ig.dominant().map(|a| a.class),
            ic.dominant().map(|a| a.class)
        );
        let (fg, fc) = (ig.attractors[0].fraction, ic.attractors[0].fraction);
        assert!(
            (fg - fc).abs() <= 0.2,
            "k = {k}: dominant fraction {fg} vs {fc}"
        );
    }
}

fn forward_and_backward_sweeps_disagree_where_stdout_says() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("both");
    let o = cpu_scan(
        &out,
        &[
            "--no-plots",
            "--axis",
            "k=3:5:41",
            "--set",
            "omega=0.75",
            "--set",
            "mu=0.2",
            "--continuation",
            "both",
            "--transient",
            "300",
        ],
    );
    let text = String::from_utf8(o.stdout).unwrap();
    let rows = read_csv(&out.join("summary.csv"));
    assert_eq!(rows.len(), 82);
    // Runs of neighbouring points whose directions differ: (first k, points, classes).
    let mut runs: Vec<(String, usize, String, String)> = Vec::new();
    let mut last: Option<usize> = None;
    for (i, pair) in rows.chunks(2).enumerate() {
        assert_eq!(pair[0]["point"], pair[1]["point"]);
        assert_eq!(
            (&*pair[0]["direction"], &*pair[1]["direction"]),
            ("forward", "backward")
        );
        if pair[0]["period"] == pair[1]["period"] {
            continue;
        }
        let label = |r: &BTreeMap<String, String>| match r["period"].parse::<i32>().unwrap() {
            p if p > 0 => format!("P{p}"),
            0 => "non-synchronous".into(),
            _ => "diverged".into(),
        };
        match runs.last_mut() {
            Some(r) if last == Some(i - 1) => r.1 += 1,
            _ => runs.push((pair[0]["k"].clone(), 1, label(&pair[0]), label(&pair[1]))),
        }
        last = Some(i);
    }
    let (windows, slow): (Vec<_>, Vec<_>) = runs.iter().partition(|r| r.1 >= 2);
    assert!(!windows.is_empty(), "no hysteresis found:\n{text}");
    let points: usize = windows.iter().map(|r| r.1).sum();
    let listed = text.contains(&format!(
        "disagree at {points} point{}",
        if points == 1 { "" } else { "s" }
    ));
    assert!(listed, "{text}");
    // The first window is listed with both directions' classes (its first point's among them).
    let (k, _, f, b) = windows[0];
    let line = text
        .lines()
        .find(|l| l.starts_with(&format!("  {k} .. ")))
        .expect(&text);
    assert!(
        line.contains("forward ") && line.contains(f.as_str()),
        "{line}"
    );
    assert!(
        line.contains(", backward ") && line.contains(b.as_str()),
        "{line}"
    );
    // One-point differences are listed apart, never as hysteresis.
    for (k, ..) in &slow {
        assert!(
            !text.contains(&format!("  {k} .. ")),
            "{k} listed as a window:\n{text}"
        );
        let slow_line = text
            .lines()
            .find(|l| l.starts_with("slow convergence"))
            .expect(&text);
        assert!(slow_line.contains(&format!("{k} (")), "{slow_line}");
    }
    // The backward sweep starts from the forward sweep's last state: at the last K both rows
    // are the same run continued, so they agree.
    assert_eq!(rows[80]["period"], rows[81]["period"]);
}

/// Whole-file bytes of the tables of a scan directory.
fn tables(d: &Path) -> Vec<Vec<u8>> {
    ["summary.csv", "attractors.csv", "starts.csv"]
        .iter()
        .map(|f| std::fs::read(d.join(f)).unwrap())
        .collect()
}

fn a_killed_multi_start_scan_resumes_and_shards_merge_byte_for_byte() {
    let tmp = tempfile::tempdir().unwrap();
    let p = |name: &str| tmp.path().join(name).to_str().unwrap().to_string();
    let plan = [
        "--axis",
        "k=3.5:3.8:4",
        "--axis",
        "omega=0.74:0.76:2",
        "--set",
        "mu=0.2",
        "--starts",
        "8",
        "--start-range",
        "xj=-0.4:0.4",
        "--start-range",
        "yj=-0.4:0.4",
        "--engine",
        "cpu",
        "--transient",
        "200",
        "--quiet",
        "--continuation",
    ];
    let scan = |extra: &[&str]| {
        let mut a = vec!["scan"];
        a.extend(plan);
        a.extend(extra);
        a.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };
    let (whole, killed) = (p("whole"), p("killed"));
    let args = scan(&["--out", &whole]);
    rotorsweep_ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    // Stopped after the first of several tiles, as SIGINT would.
    let args = scan(&["--out", &killed, "--tile", "8"]);
    let o = std::process::Command::new(common::BIN)
        .args(&args)
        .env("ROTORSWEEP_TEST_STOP_AFTER_TILES", "1")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(130));
    assert!(!Path::new(&killed).join("attractors.csv").exists());
    rotorsweep_ok(&["scan", "--resume", &killed, "--quiet"]);
    assert_eq!(tables(Path::new(&whole)), tables(Path::new(&killed)));
    // Two shards merged.
    let mut dirs = Vec::new();
    for i in 0..2 {
        let d = p(&format!("s{i}"));
        let shard = format!("{i}/2");
        let args = scan(&["--out", &d, "--shard", &shard]);
        rotorsweep_ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
        dirs.push(format!("{d}/shard-{i:04}-of-0002"));
    }
    let merged = p("merged");
    rotorsweep_ok(&["merge", &dirs[0], &dirs[1], "--out", &merged]);
    assert_eq!(tables(Path::new(&whole)), tables(Path::new(&merged)));
    // Reclassified from the f64 hits alone: the same grouping.
    let again = p("reclassified");
    let hits = format!("{whole}/hits.mcap");
    rotorsweep_ok(&["reclassify", &hits, "--out", &again]);
    assert_eq!(tables(Path::new(&whole)), tables(Path::new(&again)));
    // The start of every run of every /points batch, against the plan's run mapping.
    let bytes = std::fs::read(Path::new(&whole).join("hits.mcap")).unwrap();
    let stored: Plan = {
        let v: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(Path::new(&whole).join("scan.json")).unwrap(),
        )
        .unwrap();
        serde_json::from_value(v["plan"].clone()).unwrap()
    };
    let mut seen = 0;
    let fs = rotorsweep::jobs::hits::scan_file(&bytes, |topic, _, data| {
        if topic == rotorsweep::sink::mcap::POINTS_TOPIC {
            let (first, starts) = rotorsweep::jobs::hits::decode_point_starts(data)?;
            for (j, s) in starts.iter().enumerate() {
                assert_eq!(*s, stored.run_point(first + j as u64).start);
                seen += 1;
            }
        }
        Ok(())
    });
    assert!(fs.error.is_none());
    assert_eq!(seen, stored.n_runs());
    // And a bad start range is refused by name before anything exists.
    let o = run_bin(&[
        "scan",
        "--axis",
        "k=0:1:2",
        "--starts",
        "4",
        "--out",
        &p("never"),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!Path::new(&p("never")).exists());
}

fn main() -> std::process::ExitCode {
    use common::harness::Need;
    common::harness::main(harness_tests![
        Need::Nothing => [
            the_bistable_duffing_oscillator_has_one_attractor_per_well,
            rotor_attractors_do_not_depend_on_start_order,
            basin_map_cells_rerun_alone_reach_the_same_attractor,
            forward_and_backward_sweeps_disagree_where_stdout_says,
            a_killed_multi_start_scan_resumes_and_shards_merge_byte_for_byte,
        ],
        Need::Gpu => [
            gpu_and_cpu_find_the_same_periodic_attractors,
        ],
    ])
}
