//! Stopping inside a tile: SIGINT during a long tile stops the scan within seconds on the
//! GPU and the SIMD CPU engine (the engines check the stop flag between submissions and lane
//! groups), the unfinished tile is discarded, and `--resume` ends with the uninterrupted
//! run's `summary.csv` byte for byte. And `--engine auto` runs few chains on the CPU, saying
//! why.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;

/// A 64 x 64 map, 500 periods of transient: one tile of about 8 s on lavapipe or the cpu
/// engine of two cores (tiles are sized to 30 s of the engine's measured rate).
const PLAN: [&str; 10] = [
    "--transient",
    "500",
    "--axis",
    "omega=0.1:5:64",
    "--axis",
    "k=0:5:64",
    "--set",
    "mu=0.2",
    "--no-hits",
    "--no-plots",
];

fn scan(engine: &str, out: &Path) -> Command {
    let mut c = Command::new(common::BIN);
    c.arg("scan")
        .args(PLAN)
        .args(["--engine", engine, "--quiet", "--out"]);
    c.arg(out);
    c
}

/// One timed scan at a time: two at once on two cores would double every figure.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn interrupt_and_resume(engine: &str) {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let tmp = tempfile::tempdir().unwrap();
    let (whole, cut) = (tmp.path().join("whole"), tmp.path().join("cut"));
    assert!(scan(engine, &whole).status().unwrap().success());
    let mut child = scan(engine, &cut)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(3));
    assert!(
        child.try_wait().unwrap().is_none(),
        "{engine}: finished within 3 s"
    );
    let t0 = Instant::now();
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let out = child.wait_with_output().unwrap();
    let took = t0.elapsed();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{engine}: {err}");
    assert!(
        took < Duration::from_secs(5),
        "{engine}: stopped after {took:?}"
    );
    assert!(
        err.contains("resume with: rotorsweep scan --resume"),
        "{err}"
    );
    assert!(!cut.join("summary.csv").exists());
    let o = common::rotorsweep_ok(&["scan", "--resume", cut.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success());
    let a = std::fs::read(whole.join("summary.csv")).unwrap();
    let b = std::fs::read(cut.join("summary.csv")).unwrap();
    assert!(a == b, "{engine}: resumed summary differs");
    eprintln!("{engine}: SIGINT inside a tile stopped the scan in {took:?}");
}

fn sigint_inside_a_gpu_tile_stops_within_seconds_and_resumes_byte_for_byte() {
    // The shared device is not used here, but its check says whether an adapter exists.
    if common::gpu("sigint_inside_a_gpu_tile").is_none() {
        return;
    }
    interrupt_and_resume("gpu");
}

fn sigint_inside_a_cpu_tile_stops_within_seconds_and_resumes_byte_for_byte() {
    interrupt_and_resume("cpu");
}

fn auto_runs_a_continuation_sweep_on_the_cpu_and_says_why() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("k");
    let o = common::rotorsweep_ok(&[
        "scan",
        "--axis",
        "k=0:5:21",
        "--set",
        "omega=0.75",
        "--continuation",
        "--transient",
        "20",
        "--no-plots",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    let json = std::fs::read_to_string(out.join("scan.json")).unwrap();
    // cpu-f32 where an adapter exists (the shader's twin), cpu where none does.
    assert!(json.contains("\"name\": \"cpu"), "{json}");
    // With an adapter the notice says why the GPU was not taken; without one, that there
    // is none. Either way once.
    let why = err.matches("1 chain in flight").count()
        + err.matches("runs on these CPU cores").count()
        + err.matches("no GPU engine").count();
    assert_eq!(why, 1, "{err}");
}

fn auto_decides_a_small_plan_without_loading_the_gpu_drivers() {
    // Below AUTO_MIN_LANES_HARDWARE chains `auto` runs cpu-f32 whatever adapters exist, so
    // it must not pay for looking: the lookup loads every Vulkan driver (80-100 ms here,
    // up to a quarter of the seed's fresh K sweep). The Vulkan loader's own log shows
    // whether it was loaded; `adapters` is the control that the log is there to see.
    let debug = |args: &[&str]| {
        let o = std::process::Command::new(common::BIN)
            .args(args)
            .env("VK_LOADER_DEBUG", "info")
            .output()
            .expect("run rotorsweep");
        assert!(o.status.success(), "{args:?}");
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let loaded = |err: &str| err.contains("Vulkan Loader");
    // The control: the harness runs this test only where the loader logs a lookup.
    assert!(
        loaded(&debug(&["adapters"])),
        "no Vulkan loader logs a lookup"
    );
    let tmp = tempfile::tempdir().unwrap();
    let out = |name: &str| tmp.path().join(name).to_str().unwrap().to_string();
    let small = out("small");
    let args = [
        "scan",
        "--axis",
        "k=0:5:40",
        "--set",
        "omega=0.75",
        "--transient",
        "20",
    ];
    let rest = ["--no-plots", "--no-hits", "--quiet", "--out"];
    let err = debug(&[&args[..], &rest[..], &[small.as_str()]].concat());
    assert!(
        !loaded(&err),
        "a 40-chain plan looked for an adapter:\n{err}"
    );
    assert_eq!(err.matches("40 chains in flight").count(), 1, "{err}");
    let json = std::fs::read_to_string(tmp.path().join("small/scan.json")).unwrap();
    assert!(json.contains("\"name\": \"cpu-f32\""), "{json}");
    // A named adapter is still looked up (a wrong name must stay an error).
    let named = out("named");
    let with = [
        &args[..],
        &["--adapter", "llvmpipe"],
        &rest[..],
        &[named.as_str()],
    ]
    .concat();
    assert!(loaded(&debug(&with)), "--adapter was not looked up");
}

fn overlapped_gpu_tiles_write_what_one_at_a_time_writes_and_resume() {
    // 256 points in 8 tiles of 32, each two Omega rows (Omega the slow axis), so N falls
    // from tile to tile: the GPU runs four tiles as one queue and writes each as it
    // completes. Outputs must be
    // those of one tile at a time, and a stop after three tiles (the failpoint, which ends
    // an overlapped run there) must resume to them byte for byte.
    if common::gpu("overlapped_gpu_tiles").is_none() {
        return;
    }
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let tmp = tempfile::tempdir().unwrap();
    let run = |name: &str, extra: &[&str], stop_after: Option<&str>| {
        let out = tmp.path().join(name);
        let mut c = Command::new(common::BIN);
        c.args(["scan", "--axis", "k=0:5:16", "--axis", "omega=0.8:4:16"])
            .args(["--set", "mu=0.2", "--transient", "40", "--record", "8"])
            .args(["--max-period", "4", "--engine", "gpu", "--tile", "32"])
            .args(["--quiet", "--no-plots", "--out"])
            .arg(&out)
            .args(extra);
        if let Some(n) = stop_after {
            c.env("ROTORSWEEP_TEST_STOP_AFTER_TILES", n);
        }
        (c.output().unwrap(), out)
    };
    let (o, alone) = run("alone", &["--tiles-in-flight", "1"], None);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (o, overlapped) = run("overlapped", &[], None);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (o, cut) = run("cut", &[], Some("3"));
    assert_eq!(
        o.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let manifest = std::fs::read_to_string(cut.join("manifest.json")).unwrap();
    assert!(manifest.contains("\"complete\": 3"), "{manifest}");
    let o = common::rotorsweep_ok(&["scan", "--resume", cut.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success());
    let summary = |d: &Path| std::fs::read(d.join("summary.csv")).unwrap();
    let hits = |d: &Path| common::stored_hits(&d.join("hits.mcap"));
    assert!(
        summary(&alone) == summary(&overlapped),
        "overlapped summary differs"
    );
    assert!(summary(&alone) == summary(&cut), "resumed summary differs");
    assert_eq!(hits(&alone), hits(&overlapped));
    assert_eq!(hits(&alone), hits(&cut));
    for bad in ["0", "-2", "65"] {
        let (o, dir) = run(&format!("bad{bad}"), &["--tiles-in-flight", bad], None);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(
            err.contains(&format!("--tiles-in-flight {bad}: allowed 1..=64")),
            "{err}"
        );
        assert!(!dir.exists(), "validated before creating {}", dir.display());
    }
}

/// Every CPU engine answers a signal within a period, not a point: two points of a transient
/// that would take hours (`cpu` and `cpu-f32` lane groups, `cpu-scalar`, `rk45`, and the
/// tangent path of `--lyapunov`) stop within 5 s of SIGINT, with exit 130 and a notice
/// printed at once.
fn sigint_stops_every_cpu_engine_within_seconds_even_mid_point() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    for (engine, extra) in [
        ("cpu", &[][..]),
        ("cpu-f32", &[][..]),
        ("cpu-scalar", &[][..]),
        ("rk45", &[][..]),
        ("cpu", &["--lyapunov"][..]),
    ] {
        let tmp = tempfile::tempdir().unwrap();
        let mut child = Command::new(common::BIN)
            .args([
                "scan",
                "--axis",
                "k=1:2:2",
                "--transient",
                "100000000",
                "--no-hits",
            ])
            .arg("--no-early-exit")
            .args(["--no-plots", "--quiet", "--engine", engine])
            .args(extra)
            .arg("--out")
            .arg(tmp.path().join("o"))
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(1500));
        assert!(
            child.try_wait().unwrap().is_none(),
            "{engine}: finished early"
        );
        let t0 = Instant::now();
        let kill = Command::new("kill")
            .args(["-INT", &child.id().to_string()])
            .status();
        assert!(kill.unwrap().success());
        let out = child.wait_with_output().unwrap();
        let took = t0.elapsed();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(130), "{engine} {extra:?}: {err}");
        assert!(
            took < Duration::from_secs(5),
            "{engine} {extra:?}: stopped after {took:?}"
        );
        assert!(
            err.contains("notice: stopping"),
            "{engine}: no notice: {err}"
        );
        eprintln!("{engine} {extra:?}: stopped {took:?} after SIGINT");
    }
}

/// Every reading command stopped at any moment (SIGINT, SIGTERM or SIGKILL at a tenth to
/// nine tenths of its run) leaves nothing that looks complete and is not: every file under
/// its final name is the uninterrupted run's, byte for byte (the rest is `.partial`); a
/// one-file output, or a directory output's completion record (`reduce.json`,
/// `reclassify.json`, a finished `manifest.json`), is there only with everything the
/// uninterrupted run wrote (a signal after the last rename, before the exit, is such a case).
fn a_stopped_reader_leaves_nothing_that_looks_complete() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let tmp = tempfile::tempdir().unwrap();
    let t = |p: &str| tmp.path().join(p).to_str().unwrap().to_string();
    let grid = [
        "--axis",
        "omega=0.6:1.6:100",
        "--axis",
        "k=1:4:60",
        "--transient",
        "60",
        "--record",
        "128",
        "--max-period",
        "32",
        "--engine",
        "cpu",
        "--quiet",
        "--no-plots",
    ];
    let scan = |extra: &[&str], out: &str| {
        let mut a = vec!["scan"];
        a.extend(grid);
        a.extend(extra);
        a.extend(["--out", out]);
        common::rotorsweep_ok(&a);
    };
    scan(&[], &t("s"));
    for s in ["0/2", "1/2"] {
        scan(&["--shard", s], &t("sh"));
    }
    let (s, hits) = (t("s"), t("s/hits.mcap"));
    let (sh0, sh1) = (t("sh/shard-0000-of-0002"), t("sh/shard-0001-of-0002"));
    // (command, its output, the file that says it is complete: None for a one-file output)
    let jobs: Vec<(Vec<&str>, &str, Option<&str>)> = vec![
        (vec!["export", &s, "--out"], "out.nc", None),
        (
            vec!["export", &s, "--hits", "parquet", "--out"],
            "out.parquet",
            None,
        ),
        (
            vec![
                "reduce",
                &s,
                "--over",
                "k",
                "--stat",
                "fraction:P1",
                "--out",
            ],
            "out",
            Some("reduce.json"),
        ),
        (
            vec!["merge", &sh0, &sh1, "--out"],
            "out",
            Some("manifest.json"),
        ),
        (
            vec!["reclassify", &hits, "--tol", "1e-3", "--out"],
            "out",
            Some("reclassify.json"),
        ),
        (vec!["info", &hits, "--recover"], "out.mcap", None),
    ];
    let mut stopped = 0;
    for (j, (args, name, marker)) in jobs.iter().enumerate() {
        let reference = tmp.path().join(format!("ref-{j}"));
        std::fs::create_dir(&reference).unwrap();
        let run = |dir: &Path| {
            let mut c = Command::new(common::BIN);
            c.args(args).arg(dir.join(name));
            c.stdout(Stdio::null()).stderr(Stdio::null());
            c
        };
        let t0 = Instant::now();
        assert!(run(&reference).status().unwrap().success(), "{args:?}");
        let took = t0.elapsed();
        for (k, signal) in ["INT", "TERM", "KILL", "INT", "TERM"].iter().enumerate() {
            let cut = tmp.path().join(format!("cut-{j}-{k}"));
            std::fs::create_dir(&cut).unwrap();
            let mut child = run(&cut).spawn().unwrap();
            std::thread::sleep(took.mul_f64(0.1 + 0.2 * k as f64));
            let _ = Command::new("kill")
                .args([&format!("-{signal}"), &child.id().to_string()])
                .status();
            if child.wait().unwrap().success() {
                continue;
            }
            stopped += 1;
            eprintln!(
                "{} -{signal} after {:?}",
                args[0],
                took.mul_f64(0.1 + 0.2 * k as f64)
            );
            let out = cut.join(name);
            let whole = reference.join(name);
            check_stopped(&out, &whole, *marker, &format!("{args:?} -{signal}"));
        }
    }
    eprintln!(
        "{stopped} of {} runs stopped part-way; none left a complete-looking output",
        jobs.len() * 5
    );
    assert!(
        stopped >= jobs.len(),
        "too few runs were stopped part-way: {stopped}"
    );
}

/// What a stopped run left at `out` (the uninterrupted run's output is `whole`): see
/// [`a_stopped_reader_leaves_nothing_that_looks_complete`].
fn check_stopped(out: &Path, whole: &Path, marker: Option<&str>, what: &str) {
    let listing = |d: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .map(|r| {
                r.map(|e| e.unwrap().file_name().into_string().unwrap())
                    .collect()
            })
            .unwrap_or_default();
        v.retain(|f| !f.ends_with(".partial") && !f.starts_with('.') && !f.ends_with(".json"));
        v.sort();
        v
    };
    let Some(m) = marker else {
        // One file (or an exported store), renamed into place last: all or nothing.
        if out.is_file() {
            let same = std::fs::read(out).unwrap() == std::fs::read(whole).unwrap();
            assert!(
                same,
                "{what}: {} is there but not the whole run's",
                out.display()
            );
        } else if out.is_dir() {
            assert_eq!(listing(out), listing(whole), "{what}: {}", out.display());
        }
        return;
    };
    if !out.is_dir() {
        return;
    }
    for f in listing(out) {
        let same = std::fs::read(out.join(&f)).ok() == std::fs::read(whole.join(&f)).ok();
        assert!(same, "{what}: {f} differs from the whole run's");
    }
    let says_done = std::fs::read_to_string(out.join(m))
        .is_ok_and(|t| !m.starts_with("manifest") || t.contains("\"finished\": true"));
    if says_done {
        // Figures are drawn after the record (from the files it vouches for; `plot` redraws
        // them), so a stop while drawing leaves the data complete and some figures missing.
        let data = |d: &Path| -> Vec<String> {
            let mut v = listing(d);
            v.retain(|f| !f.ends_with(".png") && !f.ends_with(".svg"));
            v
        };
        assert_eq!(data(out), data(whole), "{what}: {m} says complete");
    }
}

fn main() -> std::process::ExitCode {
    use common::harness::Need;
    common::harness::main(harness_tests![
        Need::Gpu => [
            sigint_inside_a_gpu_tile_stops_within_seconds_and_resumes_byte_for_byte,
            overlapped_gpu_tiles_write_what_one_at_a_time_writes_and_resume,
        ],
        Need::Nothing => [
            sigint_inside_a_cpu_tile_stops_within_seconds_and_resumes_byte_for_byte,
            auto_runs_a_continuation_sweep_on_the_cpu_and_says_why,
            sigint_stops_every_cpu_engine_within_seconds_even_mid_point,
            a_stopped_reader_leaves_nothing_that_looks_complete,
        ],
        Need::VulkanLoader => [
            auto_decides_a_small_plan_without_loading_the_gpu_drivers,
        ],
    ])
}
