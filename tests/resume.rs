//! Overnight-scan robustness: SIGKILL at arbitrary moments and resume, SIGTERM at a tile
//! boundary, sharding and merge, config files, and the bad inputs of this part of the CLI.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use rotorsweep::jobs::checkpoint::Manifest;

mod common;
use common::{rotorsweep as run, BIN};

/// 30 tiles of 20 points on the cpu engine, a few seconds in all.
const PLAN: &[&str] = &[
    "--axis",
    "omega=0.3:3:30",
    "--axis",
    "k=0:5:20",
    "--transient",
    "150",
    "--record",
    "40",
    "--engine",
    "cpu",
    "--tile",
    "20",
    "--quiet",
];

fn spawn(args: &[&str]) -> Child {
    Command::new(BIN)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn scan_args<'a>(out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec!["scan"];
    v.extend_from_slice(PLAN);
    v.extend_from_slice(extra);
    v.extend_from_slice(&["--out", out]);
    v
}

fn reference(dir: &Path) -> std::path::PathBuf {
    let r = dir.join("reference");
    let o = run(&scan_args(r.to_str().unwrap(), &[]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    r
}

fn hits(path: &Path) -> BTreeMap<(u64, u32), Vec<u64>> {
    common::stored_hits(path)
}

fn complete_tiles(dir: &Path) -> u32 {
    Manifest::load(dir).map(|m| m.complete).unwrap_or(0)
}

/// Parse "resumed:  computed X of N tiles".
fn computed(stdout: &[u8]) -> Option<(u32, u32)> {
    let s = String::from_utf8_lossy(stdout);
    let line = s.lines().find(|l| l.starts_with("resumed:"))?;
    let w: Vec<&str> = line.split_whitespace().collect();
    Some((w[2].parse().ok()?, w[4].parse().ok()?))
}

#[test]
fn sigkill_at_random_moments_then_resume_equals_uninterrupted() {
    let dir = tempfile::tempdir().unwrap();
    let reference = reference(dir.path());
    let out = dir.path().join("killed");
    let o = out.to_str().unwrap();
    // Kill delays in ms, deterministic; a run starts the scan while none has saved its plan
    // (on a loaded machine a kill can come before the first one does), the others resume it.
    let mut trials = Vec::new();
    for delay in [120u64, 260, 90, 400, 170] {
        let before = complete_tiles(&out);
        let mut child = if out.join("manifest.json").exists() {
            spawn(&["scan", "--resume", o, "--quiet"])
        } else {
            spawn(&scan_args(o, &["--force"]))
        };
        std::thread::sleep(Duration::from_millis(delay));
        let _ = child.kill(); // SIGKILL
        let res = child.wait_with_output().unwrap();
        let after = complete_tiles(&out);
        trials.push((delay, before, after, res.status.code()));
        assert!(after >= before, "tiles went backwards: {before} -> {after}");
        if res.status.success() {
            break;
        }
    }
    // Finish it.
    let before = complete_tiles(&out);
    let res = run(&["scan", "--resume", o, "--quiet"]);
    let complete = String::from_utf8_lossy(&res.stderr).contains("already complete");
    if res.status.success() && !complete {
        let (ran, total) = computed(&res.stdout).expect("resume reports its tiles");
        // Only the missing tiles were computed.
        assert_eq!(ran, total - before, "trials {trials:?}");
    } else {
        // The last killed run happened to finish the scan already: said, and exit 0.
        assert!(
            complete && res.status.success(),
            "{}",
            String::from_utf8_lossy(&res.stderr)
        );
    }
    eprintln!("kill trials (delay ms, tiles before, tiles after, exit): {trials:?}");
    assert!(
        trials.iter().any(|t| t.1 < t.2 && t.2 < 30),
        "no kill landed mid-scan: {trials:?}"
    );
    assert_eq!(
        std::fs::read(out.join("summary.csv")).unwrap(),
        std::fs::read(reference.join("summary.csv")).unwrap(),
        "summary differs from the uninterrupted run"
    );
    assert_eq!(
        hits(&out.join("hits.mcap")),
        hits(&reference.join("hits.mcap"))
    );
    assert!(!out.join("tiles").exists());
}

#[test]
fn sigterm_stops_at_a_tile_boundary_with_a_valid_mcap() {
    let dir = tempfile::tempdir().unwrap();
    let reference = reference(dir.path());
    let out = dir.path().join("term");
    let o = out.to_str().unwrap();
    let child = spawn(&scan_args(o, &[]));
    let t0 = Instant::now();
    while complete_tiles(&out) < 2 {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "scan made no progress"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    let res = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&res.stderr);
    assert_eq!(res.status.code(), Some(130), "{err}");
    assert!(
        err.contains(&format!("resume with: rotorsweep scan --resume {o}")),
        "{err}"
    );
    let m = Manifest::load(&out).unwrap();
    assert!(m.complete < m.tiles && !m.finished);
    assert!(
        !out.join("summary.csv").exists() && !out.join("hits.mcap").exists(),
        "partial output named as finished"
    );
    // The partial file is valid MCAP, and info says it is a part, not complete.
    let info = run(&["info", out.join("hits.mcap.partial").to_str().unwrap()]);
    let report = String::from_utf8_lossy(&info.stdout);
    assert_eq!(info.status.code(), Some(1), "{report}");
    assert!(
        report.contains("INCOMPLETE") && report.contains("of 600 points"),
        "{report}"
    );
    let res = run(&["scan", "--resume", o, "--quiet"]);
    assert!(
        res.status.success(),
        "{}",
        String::from_utf8_lossy(&res.stderr)
    );
    let (ran, total) = computed(&res.stdout).unwrap();
    assert_eq!(ran, total - m.complete);
    assert_eq!(
        std::fs::read(out.join("summary.csv")).unwrap(),
        std::fs::read(reference.join("summary.csv")).unwrap()
    );
    assert_eq!(
        hits(&out.join("hits.mcap")),
        hits(&reference.join("hits.mcap"))
    );
}

#[test]
fn continuation_chain_resumes_from_its_carried_state() {
    // One chain of 100 points: tiles are segments of 32 positions with the state carried.
    let dir = tempfile::tempdir().unwrap();
    let args = |out: &str| -> Vec<String> {
        [
            "scan",
            "--axis",
            "k=0:5:100",
            "--set",
            "omega=0.75",
            "--continuation",
            "--transient",
            "200",
            "--record",
            "40",
            "--engine",
            "cpu",
            "--quiet",
            "--out",
            out,
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let r = dir.path().join("r");
    let o = Command::new(BIN)
        .args(args(r.to_str().unwrap()))
        .output()
        .unwrap();
    assert!(o.status.success());
    let k = dir.path().join("k");
    let mut child = Command::new(BIN)
        .args(args(k.to_str().unwrap()))
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while complete_tiles(&k) < 1 {
        assert!(t0.elapsed() < Duration::from_secs(60));
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let m = Manifest::load(&k).unwrap();
    assert_eq!((m.tiles, m.segment), (4, 32));
    let res = run(&["scan", "--resume", k.to_str().unwrap(), "--quiet"]);
    if res.status.success() {
        let (ran, total) = computed(&res.stdout).unwrap();
        assert!(ran < total, "resumed chain recomputed everything");
    }
    assert_eq!(
        std::fs::read(k.join("summary.csv")).unwrap(),
        std::fs::read(r.join("summary.csv")).unwrap()
    );
}

#[test]
fn four_shards_merged_equal_the_unsharded_scan() {
    let dir = tempfile::tempdir().unwrap();
    let reference = reference(dir.path());
    let sh = dir.path().join("sh");
    let s = sh.to_str().unwrap();
    // Shards 0 and 1 by flag, 2 by Slurm's variables (array 1..4), 3 by Kubernetes'.
    for i in 0..2 {
        let idx = format!("{i}/4");
        assert!(run(&scan_args(s, &["--shard", &idx])).status.success());
    }
    let o = Command::new(BIN)
        .args(scan_args(s, &[]))
        .env("SLURM_ARRAY_TASK_ID", "3")
        .env("SLURM_ARRAY_TASK_MIN", "1")
        .env("SLURM_ARRAY_TASK_COUNT", "4")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = Command::new(BIN)
        .args(scan_args(s, &["--shard-count", "4"]))
        .env("JOB_COMPLETION_INDEX", "3")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let dirs: Vec<String> = (0..4)
        .map(|i| {
            sh.join(format!("shard-{i:04}-of-0004"))
                .display()
                .to_string()
        })
        .collect();
    let merged = dir.path().join("merged");
    let mut args = vec!["merge"];
    args.extend(dirs.iter().rev().map(|s| s.as_str()));
    args.extend(["--out", merged.to_str().unwrap()]);
    let o = run(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read(merged.join("summary.csv")).unwrap(),
        std::fs::read(reference.join("summary.csv")).unwrap()
    );
    assert_eq!(
        hits(&merged.join("hits.mcap")),
        hits(&reference.join("hits.mcap"))
    );
    assert!(merged.join("period_map.png").exists());

    // A missing shard and a duplicated one are refused.
    let o = run(&[
        "merge",
        &dirs[0],
        &dirs[1],
        &dirs[2],
        "--out",
        dir.path().join("m3").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("shards missing: [3]"));
    let o = run(&[
        "merge",
        &dirs[0],
        &dirs[1],
        &dirs[2],
        &dirs[2],
        "--out",
        dir.path().join("m4").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("given twice"));
}

#[test]
fn config_file_with_flag_overrides() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("scan.toml");
    std::fs::write(
        &cfg,
        "axis = [\"k=0:5:11\"]\ntransient = 120\nrecord = 40\nengine = \"cpu\"\n[set]\nomega = 0.9\nmu = 0.1\n",
    )
    .unwrap();
    let o = run(&[
        "scan",
        "--config",
        cfg.to_str().unwrap(),
        "--record",
        "48",
        "--set",
        "mu=0.3",
        "--print-config",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t: toml::Value = toml::from_str(&String::from_utf8_lossy(&o.stdout)).unwrap();
    assert_eq!(t["transient"].as_integer(), Some(120));
    assert_eq!(
        t["record"].as_integer(),
        Some(48),
        "flag overrides the file"
    );
    assert_eq!(t["set"]["omega"].as_float(), Some(0.9));
    assert_eq!(
        t["set"]["mu"].as_float(),
        Some(0.3),
        "flag overrides the file"
    );
    assert_eq!(t["axis"][0].as_str(), Some("k=0:5:11"));
    assert_eq!(t["engine"].as_str(), Some("cpu"));

    std::fs::write(
        &cfg,
        "axis = [\"k=0:5:11\"]\ntransient = 120\nrecrod = 40\n",
    )
    .unwrap();
    let out = dir.path().join("o");
    let o = run(&[
        "scan",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("line 3") && err.contains("recrod"), "{err}");
    std::fs::write(&cfg, "transient = \"many\"\n").unwrap();
    let o = run(&[
        "scan",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("line 1"));
    assert!(!out.exists());
}

#[test]
fn bad_resume_shard_and_out_inputs_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("s");
    let s = d.to_str().unwrap();
    // An interrupted scan to resume against.
    let mut child = spawn(&scan_args(s, &[]));
    let t0 = Instant::now();
    while complete_tiles(&d) < 1 {
        assert!(t0.elapsed() < Duration::from_secs(60));
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();

    let check = |o: Output, needle: &str| {
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert_eq!(o.status.code(), Some(2), "{needle}: {err}");
        assert!(err.contains(needle), "wanted '{needle}' in: {err}");
    };
    // Resume with a different plan, or a different engine.
    check(
        run(&["scan", "--resume", s, "--axis", "k=0:5:21"]),
        "--axis differs from the scan's",
    );
    check(
        run(&["scan", "--resume", s, "--engine", "cpu-f32"]),
        "--engine differs: the scan ran on engine cpu",
    );
    // Existing --out without --resume/--force.
    check(run(&scan_args(s, &[])), "--resume");
    // A corrupt manifest.
    let bad = dir.path().join("bad");
    std::fs::create_dir(&bad).unwrap();
    std::fs::write(bad.join("manifest.json"), "{ \"format\": 1, \"plan\": ").unwrap();
    check(
        run(&["scan", "--resume", bad.to_str().unwrap()]),
        "corrupt manifest",
    );
    check(
        run(&[
            "scan",
            "--resume",
            dir.path().join("nothing").to_str().unwrap(),
        ]),
        "not a scan directory",
    );
    // Shards out of range.
    let out = dir.path().join("x");
    let x = out.to_str().unwrap();
    check(run(&scan_args(x, &["--shard", "4/4"])), "--shard '4/4'");
    let o = Command::new(BIN)
        .args(scan_args(x, &[]))
        .env("SLURM_ARRAY_TASK_ID", "9")
        .env("SLURM_ARRAY_TASK_COUNT", "4")
        .output()
        .unwrap();
    check(o, "shard index 9 out of range");
    let o = Command::new(BIN)
        .args(scan_args(x, &[]))
        .env("JOB_COMPLETION_INDEX", "1")
        .output()
        .unwrap();
    check(o, "--shard-count");
    // An --out that cannot be created (its parent is a file).
    let file = dir.path().join("file");
    std::fs::write(&file, "x").unwrap();
    check(
        run(&scan_args(file.join("sub").to_str().unwrap(), &[])),
        "cannot create directory",
    );
    // A grid too large to plan.
    check(
        run(&[
            "scan",
            "--axis",
            "k=0:5:2000",
            "--axis",
            "mu=0:0.4:2000",
            "--axis",
            "omega=1:2:2000",
            "--out",
            x,
        ]),
        "at most 1073741824",
    );
    assert!(!out.exists());
}

#[test]
fn a_both_way_scan_resumed_keeps_its_counts_and_hysteresis_windows() {
    // 36 points both ways: 3 tiles of 32 chain positions, with windows where the directions
    // disagree. The stopped scan's tiles carry their classes; the resumed scan's totals and
    // windows are made from them and equal the uninterrupted scan's.
    let dir = tempfile::tempdir().unwrap();
    let scan = common::Scan::over(&["k=3.6:3.95:36"])
        .set(&["mu=0.2", "omega=0.75"])
        .with("--continuation", "both")
        .periods(1000, 128)
        .switch("--no-hits")
        .switch("--no-plots");
    let args = |out: &Path| scan.args(out);
    let report = |o: &Output| -> String {
        let s = String::from_utf8_lossy(&o.stdout);
        let from = s.find("classes:").expect("a classes line");
        let to = s.find("summary:").expect("a summary line");
        s[from..to].to_string()
    };
    let r = dir.path().join("r");
    let whole = Command::new(BIN).args(args(&r)).output().unwrap();
    assert!(whole.status.success());
    // Two windows of two or more points, and one point apart listed as slow convergence.
    let r0 = report(&whole);
    assert!(
        r0.contains("in 2 windows") && r0.contains("slow convergence"),
        "{r0}"
    );
    for (name, strip) in [("k", false), ("old", true)] {
        let k = dir.path().join(name);
        let stopped = Command::new(BIN)
            .args(args(&k))
            .env("ROTORSWEEP_TEST_STOP_AFTER_TILES", "2")
            .output()
            .unwrap();
        assert_eq!(stopped.status.code(), Some(130));
        let mut m = Manifest::load(&k).unwrap();
        assert_eq!((m.tiles, m.complete), (3, 2));
        let c = m.tile_files[1].classes.clone().expect("a tile's classes");
        assert_eq!(c.counts.total(), m.tile_files[1].rows);
        assert_eq!(c.codes.len() as u64, m.tile_files[1].rows);
        if strip {
            // A manifest written before tiles kept their classes: the tile is redone.
            m.tile_files[1].classes = None;
            m.save(&k).unwrap();
        }
        let res = run(&["scan", "--resume", k.to_str().unwrap(), "--quiet"]);
        assert!(
            res.status.success(),
            "{}",
            String::from_utf8_lossy(&res.stderr)
        );
        let err = String::from_utf8_lossy(&res.stderr);
        assert_eq!(
            err.contains("tile 1 of") && err.contains("holds no classes"),
            strip,
            "{err}"
        );
        assert_eq!(report(&res), report(&whole));
        assert_eq!(
            std::fs::read(k.join("summary.csv")).unwrap(),
            std::fs::read(r.join("summary.csv")).unwrap(),
            "{name}"
        );
        let record = |d: &Path| -> serde_json::Value {
            serde_json::from_slice(&std::fs::read(d.join("scan.json")).unwrap()).unwrap()
        };
        let (resumed, whole) = (record(&k), record(&r));
        assert_eq!(resumed["counts"], whole["counts"]);
        // Its work counts the tiles of the stopped run too: the same lane-steps in all.
        assert_eq!(resumed["lane_steps"], whole["lane_steps"], "{name}");
        // The finished manifest keeps no classes: it reads as one written straight through.
        let tiles = Manifest::load(&k).unwrap().tile_files;
        assert!(tiles.iter().all(|t| t.classes.is_none()));
        assert_eq!(tiles, Manifest::load(&r).unwrap().tile_files);
    }
}
