//! A scan killed at every rename and every fsync it makes (strace's syscall fault injection
//! sends SIGKILL on the Nth call) leaves a directory that `--resume` turns into exactly the
//! uninterrupted scan's outputs, or one that is already complete and says so. Never one
//! whose advice is to start again.
//!
//! Without strace the test is reported ignored, with the reason (`common::harness`);
//! `ROTORSWEEP_REQUIRE_STRACE=1` (CI) makes that a failure.

use std::path::Path;
use std::process::Command;

mod common;

/// Two continuation chains cut into segments (carried states), hits on, four tiles.
const PLAN: &[&str] = &[
    "scan",
    "--axis",
    "k=0:2:40",
    "--axis",
    "mu=0.1:0.2:2",
    "--set",
    "omega=0.9",
    "--continuation",
    "--transient",
    "20",
    "--record",
    "8",
    "--max-period",
    "4",
    "--engine",
    "cpu",
    "--tile",
    "1",
    "--no-plots",
    "--quiet",
];

fn scan(out: &Path) -> Vec<String> {
    let mut v: Vec<String> = PLAN.iter().map(|s| s.to_string()).collect();
    v.extend(["--out".into(), out.display().to_string()]);
    v
}

fn a_kill_at_every_rename_and_fsync_resumes_to_the_same_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let reference = dir.path().join("reference");
    let args = scan(&reference);
    let args: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
    common::rotorsweep_ok(&args);
    let want_summary = std::fs::read(reference.join("summary.csv")).unwrap();
    let want_hits = common::stored_hits(&reference.join("hits.mcap"));
    let mut kills = 0;
    for syscall in ["rename", "renameat", "renameat2", "fsync"] {
        for n in 1.. {
            let out = dir.path().join(format!("{syscall}-{n}"));
            let o = Command::new("strace")
                .args(["-f", "-qq", "-o", "/dev/null", "-e"])
                .arg(format!("inject={syscall}:signal=KILL:when={n}"))
                .arg(common::BIN)
                .args(scan(&out))
                .output()
                .unwrap();
            if o.status.success() {
                break; // fewer than n such calls: every kill point of this syscall was tried
            }
            kills += 1;
            let resume = ["scan", "--resume", out.to_str().unwrap(), "--quiet"];
            let resumed = common::rotorsweep(&resume);
            let err = String::from_utf8_lossy(&resumed.stderr);
            if !out.join("manifest.json").exists() {
                // Killed before the first manifest: nothing was saved, and it says so.
                let said = err.contains("stopped before it saved anything");
                assert!(said, "{syscall} #{n}: {err}");
                let mut again = scan(&out);
                again.push("--force".into());
                let again: Vec<&str> = again.iter().map(|s| s.as_str()).collect();
                common::rotorsweep_ok(&again);
            } else {
                let advice = err.contains("--force");
                assert!(!advice, "{syscall} #{n}: resume advises --force: {err}");
                let done = resumed.status.success();
                assert!(done, "{syscall} #{n}: resume failed: {err}");
            }
            let got = std::fs::read(out.join("summary.csv")).unwrap();
            assert!(got == want_summary, "{syscall} #{n}: summary.csv differs");
            assert_eq!(
                common::stored_hits(&out.join("hits.mcap")),
                want_hits,
                "{syscall} #{n}: hits differ"
            );
            let info = common::rotorsweep(&["info", out.join("hits.mcap").to_str().unwrap()]);
            assert!(
                info.status.success(),
                "{syscall} #{n}: info: {}",
                String::from_utf8_lossy(&info.stdout)
            );
            assert!(
                !out.join("tiles").exists(),
                "{syscall} #{n}: tiles left behind"
            );
        }
    }
    assert!(kills >= 20, "only {kills} kill points were tried");
    eprintln!("killpoints: {kills} kills, every one resumed to the reference outputs");
}

fn main() -> std::process::ExitCode {
    use common::harness::Need;
    common::harness::main(harness_tests![
        Need::Strace => [
            a_kill_at_every_rename_and_fsync_resumes_to_the_same_outputs,
        ],
    ])
}
