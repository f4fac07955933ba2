//! The command line: parsing, bad input (exit 2, a message naming the problem, nothing
//! written), and a real scan's outputs.

use std::path::Path;
use std::process::Command;

mod common;
use common::{rotorsweep, BIN};

/// Run a scan that must be rejected; check exit 2, the message, and that `--out` was not made.
fn rejected(extra: &[&str], needle: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let out_s = out.to_str().unwrap();
    let mut args = vec!["scan", "--engine", "cpu", "--out", out_s, "--quiet"];
    args.extend_from_slice(extra);
    let o = rotorsweep(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{extra:?}: exit {:?}, stderr: {err}",
        o.status
    );
    assert!(
        err.contains(needle),
        "{extra:?}: message lacks '{needle}': {err}"
    );
    assert!(!out.exists(), "{extra:?}: --out was created");
}

#[test]
fn bad_input_exits_2_and_writes_nothing() {
    rejected(&["--axis", "omega=0.1:1"], "NAME=START:STOP:COUNT");
    rejected(&["--axis", "omega0.1:1:3"], "NAME=START:STOP:COUNT");
    rejected(&["--axis", "omega=a:1:3"], "START 'a' is not a number");
    rejected(&["--axis", "spin=0:1:3"], "unknown parameter 'spin'");
    rejected(&["--set", "spin=3"], "unknown parameter 'spin'");
    rejected(&["--axis", "k=0:1:3", "--set", "p=1"], "p > 1");
    rejected(&["--axis", "p=0.5:2:3"], "p > 1");
    rejected(
        &["--axis", "k=0:1:3", "--set", "clearance=1"],
        "clearance < 1",
    );
    rejected(&["--axis", "omega=0:1:3"], "omega > 0");
    rejected(&["--axis", "k=0:5:0"], "COUNT must be an integer >= 1");
    rejected(
        &[
            "--axis",
            "k=0:5:2",
            "--axis",
            "mu=0:0.4:2",
            "--axis",
            "omega=1:2:2",
            "--axis",
            "u=0:0.1:2",
            "--axis",
            "p=1.5:2:2",
            "--axis",
            "d=0.1:0.2:2",
            "--axis",
            "xj0=0:0.1:2",
            "--axis",
            "yj0=0:0.1:2",
            "--axis",
            "vxj0=0:0.1:2",
        ],
        "too many axes: 9 given, at most 8",
    );
    rejected(
        &["--axis", "k=0:5:2", "--axis", "k=0:1:2"],
        "given as an axis twice",
    );
    rejected(
        &["--axis", "k=0:5:2", "--record", "10", "--max-period", "10"],
        "--max-period",
    );
    rejected(
        &["--axis", "k=0:5:2", "--initial", "0,0,1.5,0,0,0,0,0"],
        "--initial",
    );
    rejected(&["--axis", "k=0:5:2", "--tol", "0"], "--tol");
}

#[test]
fn gpu_engine_without_adapter_exits_2_with_help() {
    // Asking wgpu for a backend this platform lacks leaves it with no adapter.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = Command::new(BIN)
        .args([
            "scan",
            "--axis",
            "k=0:1:2",
            "--engine",
            "gpu",
            "--out",
            out.to_str().unwrap(),
        ])
        .env("WGPU_BACKEND", "dx12")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("no GPU adapter") && err.contains("mesa-vulkan-drivers"),
        "{err}"
    );
    assert!(!out.exists());
}

#[test]
fn an_unknown_gpu_loop_shape_or_lane_count_exits_2_before_anything_is_made() {
    // The overrides are checked before an adapter is looked for, so this holds with or
    // without a GPU.
    let cases = [
        (
            "ROTORSWEEP_GPU_LOOP",
            "warp",
            "ROTORSWEEP_GPU_LOOP = 'warp': allowed flat, period",
        ),
        (
            "ROTORSWEEP_GPU_LANES",
            "0",
            "ROTORSWEEP_GPU_LANES = '0': allowed a count of lanes 1 ..= 16777216",
        ),
        (
            "ROTORSWEEP_GPU_LANES",
            "many",
            "ROTORSWEEP_GPU_LANES = 'many': allowed a count",
        ),
    ];
    for (var, value, says) in cases {
        for engine in ["gpu", "auto"] {
            let dir = tempfile::tempdir().unwrap();
            let out = dir.path().join("out");
            let o = Command::new(BIN)
                .args(["scan", "--axis", "k=0:1:4096", "--engine", engine, "--out"])
                .arg(&out)
                .env(var, value)
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{engine}: {err}");
            assert!(err.contains(says), "{engine}: {err}");
            assert_eq!(err.matches(var).count(), 1, "said once: {err}");
            assert!(!out.exists(), "{engine}");
        }
    }
}

#[test]
fn existing_out_needs_force() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("keep.txt"), "x").unwrap();
    let o = rotorsweep(&[
        "scan",
        "--axis",
        "k=0:1:2",
        "--engine",
        "cpu",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    assert!(!dir.path().join("summary.csv").exists());
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn scan_writes_summary_and_plan() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    let o = rotorsweep(&[
        "scan",
        "--axis",
        "omega=0.5:1.5:4",
        "--axis",
        "u=0.05:0.45:2",
        "--set",
        "k=0",
        "--set",
        "mu=0",
        "--transient",
        "200",
        "--record",
        "40",
        "--engine",
        "cpu",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("engine:   cpu (f64)") && stdout.contains("points:   8"),
        "{stdout}"
    );
    let csv = read(&out.join("summary.csv"));
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(
        lines[0],
        "point,omega,mu,k,u,period,status,xd,yd,xj,yj,journal_radius_max,contact_share,\
         contact_force_max,whirl_ratio,bending_reversal,coil_current_min,magnet_force_max,\
         disk_radius_max,rub"
    );
    assert_eq!(lines.len(), 9);
    // First axis fastest: row 1 is omega 0.5 / u 0.05, row 5 is omega 0.5 / u 0.45.
    assert!(lines[1].starts_with("0,0.5,0,0,0.05,"), "{}", lines[1]);
    assert!(lines[5].starts_with("4,0.5,0,0,0.45,"), "{}", lines[5]);
    // u = 0.45 without the auxiliary bearing reaches a pole: diverged rows have no section.
    // Nor metrics.
    assert!(
        csv.lines()
            .any(|l| l.ends_with(",-1,diverged,,,,,,,,,,,,,")),
        "{csv}"
    );
    assert!(csv.lines().any(|l| l.contains(",1,periodic,")), "{csv}");
    let json: serde_json::Value = serde_json::from_str(&read(&out.join("scan.json"))).unwrap();
    assert_eq!(json["plan"]["numerics"]["record"], 40);
    assert_eq!(json["plan"]["params"]["k"], 0.0);
    assert_eq!(json["engine"]["name"], "cpu");
    assert_eq!(json["points"], 8);
    assert!(!out.join("summary.csv.partial").exists());
}

/// A tiny continuation plan with every kind of setting away from its default.
const REPRODUCIBLE: &[&str] = &[
    "scan",
    "--axis",
    "k=1.5:3:6",
    "--axis",
    "mu=0.1:0.2:2",
    "--set",
    "omega=0.75",
    "--initial",
    "0,0,0.02,0,0,0,0,0",
    "--continuation",
    "--transient",
    "60",
    "--record",
    "24",
    "--max-step",
    "0.025",
    "--tol",
    "2e-4",
    "--max-period",
    "8",
    "--lyapunov",
    "--chaos-threshold",
    "0.003",
    "--engine",
    "cpu",
    "--compression",
    "lz4",
    "--tile",
    "1",
    "--no-plots",
    "--quiet",
];

#[test]
fn a_printed_config_reproduces_the_scan() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let mut args = REPRODUCIBLE.to_vec();
    args.extend(["--out", a.to_str().unwrap()]);
    common::rotorsweep_ok(&args);
    args.push("--print-config");
    let printed = common::rotorsweep_ok(&args).stdout;
    let cfg = dir.path().join("scan.toml");
    std::fs::write(&cfg, &printed).unwrap();
    let cfg_text = String::from_utf8_lossy(&printed);
    assert!(cfg_text.contains("lyapunov = true"), "{cfg_text}");
    assert!(cfg_text.contains("chaos_threshold = 0.003"), "{cfg_text}");
    common::rotorsweep_ok(&[
        "scan",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        b.to_str().unwrap(),
    ]);
    assert_eq!(read(&a.join("summary.csv")), read(&b.join("summary.csv")));
    let plan = |d: &Path| {
        let j: serde_json::Value = serde_json::from_str(&read(&d.join("scan.json"))).unwrap();
        j["plan"].clone()
    };
    assert_eq!(plan(&a), plan(&b));
    assert!(
        read(&b.join("summary.csv")).starts_with("point,omega,mu,k,period,status,lyapunov,class")
    );
    let hits = |d: &Path| std::fs::read(d.join("hits.mcap")).unwrap().len();
    assert_eq!(hits(&a), hits(&b), "same compression, same tiling");
    // The printed config printed again is the same config.
    let again =
        common::rotorsweep_ok(&["scan", "--config", cfg.to_str().unwrap(), "--print-config"]);
    assert_eq!(String::from_utf8_lossy(&again.stdout), cfg_text);
}

#[test]
fn force_clears_every_figure_of_an_earlier_scan() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m");
    let o = out.to_str().unwrap();
    let map = [
        "scan",
        "--axis",
        "omega=0.6:0.9:3",
        "--axis",
        "k=0:2:2",
        "--transient",
        "20",
        "--record",
        "8",
        "--max-period",
        "4",
        "--engine",
        "cpu",
        "--quiet",
        "--out",
        o,
    ];
    let mut with = map.to_vec();
    with.push("--lyapunov");
    common::rotorsweep_ok(&with);
    assert!(out.join("lyapunov_map.png").exists());
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let mut again = map.to_vec();
    again.push("--force");
    common::rotorsweep_ok(&again);
    assert!(out.join("period_map.png").exists());
    assert!(
        !out.join("lyapunov_map.png").exists(),
        "a stale Lyapunov map survived --force"
    );
    assert_eq!(
        read(&out.join("notes.txt")),
        "mine",
        "--force removed a user's file"
    );
}

const TINY: &[&str] = &[
    "scan",
    "--axis",
    "k=0:1:3",
    "--transient",
    "20",
    "--record",
    "8",
    "--max-period",
    "4",
    "--engine",
    "cpu",
    "--quiet",
];

#[test]
fn a_closed_stdout_ends_quietly_after_the_outputs() {
    use std::process::Stdio;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    let mut child = Command::new(BIN)
        .args(TINY)
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // the reader goes away, as `| head -0` would
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(!err.contains("panicked") && !err.contains("error"), "{err}");
    assert!(
        out.join("bifurcation_xj.png").exists(),
        "the figure depends on stdout"
    );
    assert!(read(&out.join("manifest.json")).contains("\"finished\": true"));
}

#[test]
fn a_full_stderr_is_no_reason_to_fail() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let o = Command::new(BIN)
        .args(&TINY[..TINY.len() - 1]) // progress lines too
        .arg("--out")
        .arg(&out)
        .stderr(full)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&o.stdout).contains("summary:"));
}

#[test]
fn mesa_gets_a_private_runtime_dir() {
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(BIN)
        .args(["adapters"])
        .env_remove("XDG_RUNTIME_DIR")
        .current_dir(dir.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(!err.contains("XDG_RUNTIME_DIR"), "{err}");
}

/// The README's command block and `--help` agree: every subcommand `--help` lists is in the
/// block, and every command and flag the block names is one that command's `--help` has.
#[test]
fn the_readme_names_only_commands_and_flags_the_help_has() {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let start = readme.find("## Commands").expect("README has ## Commands");
    let block = &readme[start..];
    let block = &block[block.find("```sh").unwrap()..];
    let block = &block[5..block[5..].find("```").unwrap() + 5];
    let help = |args: &[&str]| String::from_utf8(common::rotorsweep_ok(args).stdout).unwrap();
    let top = help(&["--help"]);
    let listed: Vec<&str> = top
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .collect();
    assert!(listed.len() >= 12, "{top}");
    let mut checked = 0;
    for c in &listed {
        assert!(
            block.contains(&format!("rotorsweep {c} "))
                || block.contains(&format!("rotorsweep {c}\n")),
            "the README's command block lacks `rotorsweep {c}`"
        );
    }
    for line in block.lines().filter(|l| l.starts_with("rotorsweep ")) {
        let code = line.split(" # ").next().unwrap();
        let sub = code.split_whitespace().nth(1).unwrap();
        assert!(
            listed.contains(&sub),
            "README: `{sub}` is no command: {line}"
        );
        let sub_help = help(&[sub, "--help"]);
        for flag in code
            .split(|c: char| c.is_whitespace() || "[]|".contains(c))
            .filter(|w| w.starts_with("--"))
            .map(|w| w.split('=').next().unwrap())
        {
            assert!(
                sub_help.contains(&format!("{flag} ")) || sub_help.contains(&format!("{flag}\n")),
                "README: `rotorsweep {sub}` has no {flag}: {line}"
            );
            checked += 1;
        }
    }
    assert!(checked >= 30, "only {checked} flags checked");
}

#[test]
fn outputs_name_classes_and_counts_in_plain_words() {
    // Classes as summary.csv names them, plural forms right, no Rust names: every command that
    // reports classes or counts, on a scan with several classes and one of a single point.
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("m");
    let scan = common::Scan::over(&["omega=0.5:3:8", "k=0:5:8"])
        .set(&["mu=0.2"])
        .periods(300, 64);
    let mut text = String::from_utf8_lossy(&scan.run(&map).stdout).into_owned();
    let one = dir.path().join("one");
    let o = common::Scan::over(&["k=2.75,3"])
        .set(&["omega=0.75", "mu=0.2"])
        .with("--starts", "3")
        .with("--start-range", "xj=-0.4:0.4")
        .run(&one);
    text += &String::from_utf8_lossy(&o.stdout);
    text += &String::from_utf8_lossy(&o.stderr);
    let hits = map.join("hits.mcap");
    let m = map.to_str().unwrap();
    for args in [
        vec!["info", hits.to_str().unwrap()],
        vec!["inspect", m, "--point", "5", "--out", "/dev/null/x"],
        vec![
            "validate",
            "--engine",
            "cpu-f32",
            "--axis",
            "omega=0.5:3:16",
            "--axis",
            "k=0:5:16",
            "--transient",
            "300",
            "--record",
            "64",
        ],
    ] {
        let o = rotorsweep(&args);
        text += &String::from_utf8_lossy(&o.stdout);
        text += &String::from_utf8_lossy(&o.stderr);
    }
    let ins = dir.path().join("ins");
    let o = common::rotorsweep_ok(&["inspect", m, "--point", "5", "--out", ins.to_str().unwrap()]);
    text += &String::from_utf8_lossy(&o.stdout);
    for rust in [
        "Periodic(",
        "NonSync",
        "Diverged",
        "Fresh",
        "Continuation",
        " 1 points",
        " 1 runs",
    ] {
        assert!(!text.contains(rust), "{rust:?} in the output:\n{text}");
    }
    assert!(
        text.contains("class:    P") || text.contains("class:    non-synchronous"),
        "{text}"
    );
    assert!(text.contains(" of another class + "), "{text}");
}

/// `docs/cli.md` is every command's `--help`, as the binary prints it: the flag reference has
/// one source, the clap docs. `ROTORSWEEP_BLESS=1 cargo test --release --test cli` rewrites it.
#[test]
fn docs_cli_md_is_the_help_text() {
    let help = |args: &[&str]| String::from_utf8(common::rotorsweep_ok(args).stdout).unwrap();
    let top = help(&["--help"]);
    let subs: Vec<String> = top
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|s| *s != "help")
        .map(String::from)
        .collect();
    let mut doc = String::from(
        "# Command reference\n\nEvery command's `--help`, generated from the binary (`ROTORSWEEP_BLESS=1 \
         cargo test --release --test cli` rewrites this file; the test fails when it is out of \
         date).\n\n```text\n",
    );
    doc += &top;
    doc += "```\n";
    for sub in &subs {
        doc += &format!(
            "\n## rotorsweep {sub}\n\n```text\n{}```\n",
            help(&[sub, "--help"])
        );
    }
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/cli.md");
    if std::env::var("ROTORSWEEP_BLESS").as_deref() == Ok("1") {
        std::fs::write(path, &doc).unwrap();
    }
    let have = std::fs::read_to_string(path).unwrap_or_default();
    assert!(
        have == doc,
        "docs/cli.md is out of date: ROTORSWEEP_BLESS=1 cargo test --release --test cli"
    );
    assert!(subs.len() >= 12, "{subs:?}");
}

#[test]
fn progress_moves_inside_a_tile() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    let o = Command::new(BIN)
        .args(["scan", "--axis", "omega=0.1:5:48", "--axis", "k=0:5:48"])
        .args([
            "--set",
            "mu=0.2",
            "--engine",
            "cpu-f32",
            "--no-hits",
            "--no-plots",
        ])
        .args(["--log-every", "0.05", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0));
    let manifest = read(&out.join("manifest.json"));
    assert!(manifest.contains("\"tiles\": 1,"), "one tile: {manifest}");
    // The engines' count shows between 0 and all of the one tile's points.
    let err = String::from_utf8_lossy(&o.stderr);
    let inside: Vec<&str> = err
        .lines()
        .filter(|l| l.contains("rotorsweep: progress "))
        .filter(|l| !l.contains("progress 0/") && !l.contains("progress 2304/"))
        .collect();
    assert!(!inside.is_empty(), "no progress inside the tile: {err}");
}
