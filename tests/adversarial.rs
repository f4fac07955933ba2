//! Bad input and abuse, as a table: every case names the input, the exit code it must get,
//! and a piece of the message that names the field. After each case the test checks that
//! nothing looks finished that is not: a fresh `--out` was not created, and a directory the
//! case pointed at holds exactly what it held before (summary, manifest, hits).
//!
//! The error table of docs/errors.md is made from this table's real messages:
//! `ROTORSWEEP_BLESS=1 cargo test --release --test adversarial` rewrites it, and without the
//! variable the test fails when the table differs from what the binary says.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

mod common;

/// What a case runs against.
#[derive(Clone, Copy, PartialEq)]
enum On {
    /// `{out}`: a path that does not exist.
    Fresh,
    /// `{dir}`: a copy of a finished scan (hits on); `{file}` its hits.mcap.
    Finished,
    /// `{dir}`: a copy of a scan stopped after 1 of 3 tiles.
    Partial,
    /// `{s0}` `{s1}`: copies of the two finished shards of one plan; `{out}` fresh.
    Shards,
}

struct Case {
    what: &'static str,
    on: On,
    args: &'static [&'static str],
    /// Changes to the copied directory before the run.
    prep: fn(&Path),
    code: i32,
    needle: &'static str,
}

fn nothing(_: &Path) {}

macro_rules! scan {
    ($what:literal, [$($a:literal),*], $needle:literal) => {
        Case { what: $what, on: On::Fresh, args: &[
            "scan", "--engine", "cpu", "--quiet", "--out", "{out}", $($a),*
        ], prep: nothing, code: 2, needle: $needle }
    };
}

fn edit_manifest(d: &Path, f: fn(&mut serde_json::Value)) {
    let p = d.join("manifest.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(&p, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

fn cases() -> Vec<Case> {
    let mut v = vec![
        scan!(
            "malformed --axis",
            ["--axis", "omega=0.1:1"],
            "NAME=START:STOP:COUNT"
        ),
        scan!(
            "--axis without =",
            ["--axis", "omega0.1:1:3"],
            "NAME=START:STOP:COUNT"
        ),
        scan!(
            "--axis START not a number",
            ["--axis", "omega=a:1:3"],
            "START 'a' is not a number"
        ),
        scan!("--axis NaN", ["--axis", "k=nan:1:3"], "is not a number"),
        scan!(
            "--axis infinite",
            ["--axis", "k=0:inf:3"],
            "is not a number"
        ),
        scan!(
            "--axis COUNT 0",
            ["--axis", "k=0:5:0"],
            "COUNT must be an integer >= 1"
        ),
        scan!(
            "--axis COUNT not an integer",
            ["--axis", "k=0:5:2.5"],
            "COUNT must be an integer"
        ),
        scan!(
            "unknown axis parameter",
            ["--axis", "spin=0:1:3"],
            "unknown parameter 'spin'"
        ),
        scan!(
            "axis end outside MODEL.md",
            ["--axis", "p=0.5:2:3"],
            "p > 1"
        ),
        scan!(
            "omega = 0 on an axis",
            ["--axis", "omega=0:1:3"],
            "omega > 0"
        ),
        scan!(
            "an axis twice",
            ["--axis", "k=0:5:2", "--axis", "k=0:1:2"],
            "given as an axis twice"
        ),
        scan!(
            "grid too large",
            [
                "--axis",
                "k=0:1:2000",
                "--axis",
                "mu=0:1:2000",
                "--axis",
                "omega=1:2:2000"
            ],
            "at most 1073741824 allowed"
        ),
        scan!(
            "malformed --set",
            ["--axis", "k=0:1:3", "--set", "mu"],
            "expected NAME=VALUE"
        ),
        scan!(
            "--set not a number",
            ["--axis", "k=0:1:3", "--set", "mu=x"],
            "'x' is not a number"
        ),
        scan!(
            "unknown --set parameter",
            ["--set", "spin=3"],
            "unknown parameter 'spin'"
        ),
        scan!(
            "--set p = 1",
            ["--axis", "k=0:1:3", "--set", "p=1"],
            "p > 1"
        ),
        scan!(
            "--set clearance = 1",
            ["--axis", "k=0:1:3", "--set", "clearance=1"],
            "clearance < 1"
        ),
        scan!(
            "--set mu < 0",
            ["--axis", "k=0:1:3", "--set", "mu=-0.1"],
            "mu >= 0"
        ),
        scan!(
            "axis and --set on one parameter",
            ["--axis", "k=0:1:3", "--set", "k=2"],
            "k is also swept by --axis"
        ),
        scan!(
            "--initial of 3 numbers",
            ["--axis", "k=0:1:3", "--initial", "0,0,0"],
            "--initial: expected 8"
        ),
        scan!(
            "--initial not numbers",
            ["--axis", "k=0:1:3", "--initial", "a,0,0,0,0,0,0,0"],
            "--initial: expected 8"
        ),
        scan!(
            "--initial outside the gap",
            ["--axis", "k=0:1:3", "--initial", "0,0,1.5,0,0,0,0,0"],
            "inside the magnet gap"
        ),
        scan!(
            "--initial NaN",
            ["--axis", "k=0:1:3", "--initial", "0,0,nan,0,0,0,0,0"],
            "--initial"
        ),
        scan!(
            "--record 1",
            ["--axis", "k=0:1:3", "--record", "1"],
            "--record = 1: allowed >= 2"
        ),
        scan!(
            "--record over its limit",
            ["--axis", "k=0:1:3", "--record", "100000000"],
            "--record = 100000000: allowed 2 ..= 1048576"
        ),
        scan!(
            "--max-period = --record",
            ["--axis", "k=0:5:2", "--record", "10", "--max-period", "10"],
            "--max-period = 10"
        ),
        scan!(
            "--max-period 0",
            ["--axis", "k=0:5:2", "--max-period", "0"],
            "--max-period = 0"
        ),
        scan!(
            "--max-step 0",
            ["--axis", "k=0:1:3", "--max-step", "0"],
            "--max-step = 0"
        ),
        scan!(
            "--max-step > 1",
            ["--axis", "k=0:1:3", "--max-step", "2"],
            "--max-step = 2"
        ),
        scan!(
            "--max-step tiny: steps per period",
            ["--axis", "k=0:1:3", "--max-step", "1e-9"],
            "steps per forcing period"
        ),
        scan!(
            "omega tiny: steps per period",
            ["--axis", "k=0:1:3", "--set", "omega=1e-9"],
            "at most 1048576 allowed"
        ),
        scan!(
            "--transient wraps transient + record",
            ["--axis", "k=0:1:3", "--transient", "4294967295"],
            "transient + record is 4294967423 periods"
        ),
        scan!("--tol 0", ["--axis", "k=0:5:2", "--tol", "0"], "--tol = 0"),
        scan!("--tol 1", ["--axis", "k=0:5:2", "--tol", "1"], "--tol = 1"),
        scan!(
            "--rtol 0",
            ["--axis", "k=0:5:2", "--rtol", "0"],
            "--rtol = 0"
        ),
        scan!(
            "--atol 2",
            ["--axis", "k=0:5:2", "--atol", "2"],
            "--atol = 2"
        ),
        scan!(
            "--chaos-threshold NaN",
            ["--axis", "k=0:5:2", "--chaos-threshold", "nan"],
            "--chaos-threshold = NaN"
        ),
        scan!(
            "--chaos-threshold < 0",
            ["--axis", "k=0:5:2", "--chaos-threshold", "-1"],
            "--chaos-threshold = -1"
        ),
        scan!(
            "--refine past 30",
            ["--axis", "k=0:5:2", "--floquet", "--refine", "31"],
            "--refine = 31"
        ),
        scan!(
            "--refine without --floquet",
            ["--axis", "k=0:5:2", "--refine", "4"],
            "--refine = 4"
        ),
        scan!(
            "--refine with --starts",
            [
                "--axis",
                "k=0:5:2",
                "--floquet",
                "--refine",
                "4",
                "--starts",
                "4",
                "--start-range",
                "xj=-0.4:0.4"
            ],
            "--refine = 4"
        ),
        scan!(
            "--tile 0",
            ["--axis", "k=0:5:2", "--tile", "0"],
            "--tile: allowed >= 1"
        ),
        scan!(
            "--tiles-in-flight 0",
            ["--axis", "k=0:5:2", "--tiles-in-flight", "0"],
            "--tiles-in-flight 0: allowed 1..=64"
        ),
        scan!(
            "tile of hits over memory",
            [
                "--axis",
                "k=0:5:4096",
                "--record",
                "1000000",
                "--tile",
                "4096"
            ],
            "GiB of section hits"
        ),
        scan!(
            "unknown --coord",
            ["--axis", "k=0:5:2", "--coord", "zz"],
            "--coord 'zz': allowed xd"
        ),
        scan!(
            "unknown --compression",
            ["--axis", "k=0:5:2", "--compression", "gzip"],
            "--compression"
        ),
        Case {
            what: "unknown --engine",
            on: On::Fresh,
            args: &[
                "scan", "--axis", "k=0:5:2", "--engine", "warp", "--out", "{out}",
            ],
            prep: nothing,
            code: 2,
            needle: "invalid value 'warp' for '--engine",
        },
        scan!(
            "--adapter with --engine cpu",
            ["--axis", "k=0:5:2", "--adapter", "llvmpipe"],
            "--adapter 'llvmpipe': applies to --engine gpu or auto"
        ),
        scan!(
            "--shard I >= N",
            ["--axis", "k=0:5:2", "--shard", "4/4"],
            "--shard '4/4': expected I/N"
        ),
        scan!(
            "--shard not I/N",
            ["--axis", "k=0:5:2", "--shard", "x"],
            "--shard 'x'"
        ),
        scan!(
            "--shard-count without an index",
            ["--axis", "k=0:5:2", "--shard-count", "3"],
            "--shard-count without --shard"
        ),
        scan!(
            "--record negative",
            ["--axis", "k=0:5:2", "--record", "-3"],
            "--record"
        ),
        scan!(
            "--starts 0",
            [
                "--axis",
                "k=0:5:2",
                "--starts",
                "0",
                "--start-range",
                "xj=0:0.1"
            ],
            "--starts = 0"
        ),
        scan!(
            "log axis from 0",
            ["--axis", "omega=0:5:8:log"],
            "a log axis needs START > 0"
        ),
        scan!(
            "axis of an unknown spacing",
            ["--axis", "omega=0.1:5:8:lin"],
            "NAME=START:STOP:COUNT[:log]"
        ),
        scan!(
            "list axis with a word",
            ["--axis", "k=1,two"],
            "VALUE 'two' is not a number"
        ),
        scan!(
            "list axis with a value out of range",
            ["--axis", "omega=1,-1"],
            "--axis omega: parameter 'omega' = -1"
        ),
        scan!(
            "nine axes",
            [
                "--axis",
                "omega=1:2:2",
                "--axis",
                "k=0:1:2",
                "--axis",
                "mu=0:0.1:2",
                "--axis",
                "xd0=0:0.1:2",
                "--axis",
                "yd0=0:0.1:2",
                "--axis",
                "xj0=0:0.1:2",
                "--axis",
                "yj0=0:0.1:2",
                "--axis",
                "vxd0=0:0.1:2",
                "--axis",
                "vyd0=0:0.1:2"
            ],
            "too many axes: 9 given, at most 8"
        ),
        scan!(
            "--sample of an unknown method",
            ["--sample", "halton:8", "--range", "k=0:5"],
            "--sample = 'halton:8'"
        ),
        scan!(
            "--sample without a box",
            ["--sample", "sobol:8"],
            "--range NAME=LO:HI"
        ),
        scan!(
            "--range without --sample",
            ["--range", "k=0:5"],
            "--sample sobol:N"
        ),
        scan!(
            "--range LO >= HI",
            ["--sample", "lhs:8", "--range", "k=5:0"],
            "--range = 'k=5:0'"
        ),
        scan!(
            "--set given twice",
            ["--axis", "k=0:1:2", "--set", "mu=0.1", "--set", "mu=0.2"],
            "--set mu: given twice"
        ),
        scan!(
            "--range given twice",
            ["--sample", "lhs:8", "--range", "k=0:5", "--range", "k=1:2"],
            "k is given twice"
        ),
        scan!(
            "--sample with a parameter axis",
            [
                "--sample",
                "sobol:8",
                "--range",
                "k=0:5",
                "--axis",
                "omega=1:2:2"
            ],
            "cannot be added"
        ),
        scan!(
            "--sample with --continuation",
            ["--sample", "sobol:8", "--range", "k=0:5", "--continuation"],
            "--continuation does not apply"
        ),
        scan!(
            "--points file missing",
            ["--points", "/nonexistent/points.csv"],
            "--points /nonexistent/points.csv"
        ),
        scan!(
            "--max-period too long for early exit",
            [
                "--axis",
                "k=0:5:2",
                "--record",
                "9000",
                "--max-period",
                "8500"
            ],
            "--max-period = 8500"
        ),
        scan!(
            "--starts without a box",
            ["--axis", "k=0:5:2", "--starts", "8"],
            "--start-range"
        ),
        scan!(
            "--start-range without --starts",
            ["--axis", "k=0:5:2", "--start-range", "xj=0:0.1"],
            "--starts N"
        ),
        scan!(
            "--start-range at the magnet poles",
            [
                "--axis",
                "k=0:5:2",
                "--starts",
                "4",
                "--start-range",
                "xj=-1.5:0.5"
            ],
            "--start-range xj = -1.5:0.5"
        ),
        scan!(
            "--start-range of no component",
            [
                "--axis",
                "k=0:5:2",
                "--starts",
                "4",
                "--start-range",
                "q=0:1"
            ],
            "'q': not a state component"
        ),
        scan!(
            "--start-range LO >= HI",
            [
                "--axis",
                "k=0:5:2",
                "--starts",
                "4",
                "--start-range",
                "xj=0.2:0.1"
            ],
            "--start-range 'xj=0.2:0.1'"
        ),
        scan!(
            "too many starts a point",
            [
                "--axis",
                "k=0:5:2",
                "--starts",
                "2000000",
                "--start-range",
                "xj=0:0.1"
            ],
            "at most 1048576 starts"
        ),
        scan!(
            "state axis at the magnet poles",
            ["--axis", "yj0=-0.5:1:3"],
            "--axis yj0 = -0.5:1"
        ),
        scan!(
            "state axis and start range on one component",
            [
                "--axis",
                "xj0=0:0.1:3",
                "--starts",
                "2",
                "--start-range",
                "xj=0:0.1"
            ],
            "--start-range xj: the component is already"
        ),
        scan!(
            "continuation without a parameter axis",
            ["--axis", "xj0=0:0.1:3", "--continuation"],
            "--continuation: the first axis must be a parameter axis"
        ),
        scan!(
            "--continuation sideways",
            ["--axis", "k=0:5:2", "--continuation", "sideways"],
            "--continuation"
        ),
        scan!(
            "--stability-class not a class",
            ["--axis", "k=0:5:2", "--stability-class", "Q1"],
            "--stability-class 'Q1'"
        ),
        scan!(
            "--early-exit with --lyapunov",
            ["--axis", "k=0:1:4", "--lyapunov", "--early-exit"],
            "--early-exit: not with --lyapunov"
        ),
        scan!(
            "--config missing",
            ["--config", "/nonexistent/scan.toml"],
            "--config /nonexistent/scan.toml"
        ),
        Case {
            what: "--out is a file",
            on: On::Finished,
            args: &[
                "scan", "--engine", "cpu", "--axis", "k=0:1:2", "--out", "{file}",
            ],
            prep: nothing,
            code: 2,
            needle: "exists and is not a directory",
        },
        Case {
            what: "--out not empty",
            on: On::Finished,
            args: &[
                "scan", "--engine", "cpu", "--axis", "k=0:1:2", "--out", "{dir}",
            ],
            prep: nothing,
            code: 2,
            needle: "directory exists and is not empty",
        },
        Case {
            what: "--out cannot be created",
            on: On::Fresh,
            args: &[
                "scan",
                "--engine",
                "cpu",
                "--axis",
                "k=0:1:2",
                "--out",
                "/proc/rotorsweep/x",
            ],
            prep: nothing,
            code: 2,
            needle: "cannot create directory",
        },
        Case {
            what: "--force with --resume",
            on: On::Partial,
            args: &["scan", "--resume", "{dir}", "--force"],
            prep: nothing,
            code: 2,
            needle: "--force",
        },
        Case {
            what: "resume: not a scan directory",
            on: On::Fresh,
            args: &["scan", "--resume", "/tmp"],
            prep: nothing,
            code: 2,
            needle: "no readable manifest.json",
        },
        Case {
            what: "resume with another --set",
            on: On::Partial,
            args: &["scan", "--resume", "{dir}", "--set", "u=0.1"],
            prep: nothing,
            code: 2,
            needle: "--set differs",
        },
        Case {
            what: "resume with another --transient",
            on: On::Partial,
            args: &["scan", "--resume", "{dir}", "--transient", "31"],
            prep: nothing,
            code: 2,
            needle: "--transient differs",
        },
        Case {
            what: "resume with --lyapunov",
            on: On::Partial,
            args: &["scan", "--resume", "{dir}", "--lyapunov"],
            prep: nothing,
            code: 2,
            needle: "--lyapunov differs",
        },
        Case {
            what: "resume with --no-hits",
            on: On::Partial,
            args: &["scan", "--resume", "{dir}", "--no-hits"],
            prep: nothing,
            code: 2,
            needle: "--no-hits/--compression differs",
        },
        Case {
            what: "resume with another engine",
            on: On::Partial,
            args: &["scan", "--resume", "{dir}", "--engine", "cpu-f32"],
            prep: nothing,
            code: 2,
            needle: "--engine differs",
        },
        Case {
            what: "resume with --shard",
            on: On::Partial,
            args: &["scan", "--resume", "{dir}", "--shard", "0/2"],
            prep: nothing,
            code: 2,
            needle: "--shard",
        },
        Case {
            what: "resume: manifest of another version",
            on: On::Partial,
            args: &["scan", "--resume", "{dir}"],
            prep: |d| edit_manifest(d, |m| m["rotorsweep_version"] = "0.0.1".into()),
            code: 2,
            needle: "written by rotorsweep 0.0.1",
        },
        Case {
            what: "resume: manifest numerics edited",
            on: On::Partial,
            args: &["scan", "--resume", "{dir}"],
            prep: |d| edit_manifest(d, |m| m["plan"]["numerics"]["tol"] = 0.01.into()),
            code: 2,
            needle: "fingerprint does not match",
        },
        Case {
            what: "resume: manifest engine edited",
            on: On::Partial,
            args: &["scan", "--resume", "{dir}"],
            prep: |d| edit_manifest(d, |m| m["engine"] = "rk45".into()),
            code: 2,
            needle: "fingerprint does not match",
        },
        Case {
            what: "resume: manifest tile size edited",
            on: On::Partial,
            args: &["scan", "--resume", "{dir}"],
            prep: |d| edit_manifest(d, |m| m["chains_per_tile"] = 4611686018427387904u64.into()),
            code: 2,
            needle: "tile layout does not follow",
        },
        Case {
            what: "resume: manifest not JSON",
            on: On::Partial,
            args: &["scan", "--resume", "{dir}"],
            prep: |d| std::fs::write(d.join("manifest.json"), "{").unwrap(),
            code: 2,
            needle: "corrupt manifest",
        },
        Case {
            what: "directory held by another process",
            on: On::Partial,
            args: &["scan", "--resume", "{dir}"],
            prep: nothing,
            code: 2,
            needle: "in use by",
        },
        Case {
            what: "merge: a shard missing",
            on: On::Shards,
            args: &["merge", "{s0}", "--out", "{out}"],
            prep: nothing,
            code: 2,
            needle: "shards missing: [1]",
        },
        Case {
            what: "merge: a shard twice",
            on: On::Shards,
            args: &["merge", "{s0}", "{s0}", "--out", "{out}"],
            prep: nothing,
            code: 2,
            needle: "given twice",
        },
        Case {
            what: "merge: a shard lost a row",
            on: On::Shards,
            args: &["merge", "{s0}", "{s1}", "--out", "{out}"],
            prep: |d| drop_last_row(&d.join("shard-0001-of-0002")),
            code: 2,
            needle: "changed after the scan (1430 bytes, the manifest records 1693)",
        },
        Case {
            what: "merge: a shard without hits.mcap",
            on: On::Shards,
            args: &["merge", "{s0}", "{s1}", "--out", "{out}"],
            prep: |d| std::fs::remove_file(d.join("shard-0000-of-0002").join("hits.mcap")).unwrap(),
            code: 2,
            needle: "hits.mcap",
        },
        Case {
            what: "merge: an unfinished shard",
            on: On::Shards,
            args: &["merge", "{s0}", "{s1}", "--out", "{out}"],
            prep: |d| {
                edit_manifest(&d.join("shard-0001-of-0002"), |m| {
                    m["finished"] = false.into()
                })
            },
            code: 2,
            needle: "the scan is unfinished",
        },
        Case {
            what: "info: not an MCAP file",
            on: On::Finished,
            args: &["info", "{dir}/summary.csv"],
            prep: nothing,
            code: 2,
            needle: "not an MCAP file",
        },
        Case {
            what: "info: no such file",
            on: On::Fresh,
            args: &["info", "{out}"],
            prep: nothing,
            code: 2,
            needle: "No such file",
        },
        Case {
            what: "info --recover onto its input",
            on: On::Finished,
            args: &["info", "{file}", "--recover", "{file}"],
            prep: nothing,
            code: 2,
            needle: "is the input file",
        },
        Case {
            what: "info --recover onto an existing file",
            on: On::Finished,
            args: &["info", "{file}", "--recover", "{dir}/summary.csv"],
            prep: nothing,
            code: 2,
            needle: "exists (pass --force",
        },
        Case {
            what: "plot: --zoom START >= STOP",
            on: On::Finished,
            args: &["plot", "{dir}", "--zoom", "2:1"],
            prep: nothing,
            code: 2,
            needle: "--zoom '2:1'",
        },
        Case {
            what: "plot: a copy that keeps only summary.parquet (as results/ does)",
            on: On::Finished,
            args: &["plot", "{dir}"],
            prep: |d| std::fs::remove_file(d.join("summary.csv")).unwrap(),
            code: 2,
            needle: "this copy keeps only summary.parquet: rerun the scan to read it",
        },
        Case {
            what: "plot: unknown --coord",
            on: On::Finished,
            args: &["plot", "{dir}", "--coord", "zz"],
            prep: nothing,
            code: 2,
            needle: "--coord 'zz'",
        },
        Case {
            what: "plot: unknown --metric",
            on: On::Finished,
            args: &["plot", "{dir}", "--metric", "zz", "--out", "{out}"],
            prep: nothing,
            code: 2,
            needle: "--metric 'zz': allowed journal_radius_max",
        },
        Case {
            what: "plot --metric on a map",
            on: On::Finished,
            args: &["plot", "{dir}", "--metric", "whirl_ratio"],
            prep: nothing,
            code: 2,
            needle: "is no 1-axis scan",
        },
        Case {
            what: "plot: not a directory",
            on: On::Fresh,
            args: &["plot", "{out}"],
            prep: nothing,
            code: 2,
            needle: "not a directory",
        },
        Case {
            what: "inspect --record 1",
            on: On::Fresh,
            args: &["inspect", "--record", "1", "--out", "{out}"],
            prep: nothing,
            code: 2,
            needle: "--record: allowed >= 2",
        },
        Case {
            what: "inspect: time series over memory",
            on: On::Fresh,
            args: &[
                "inspect",
                "--set",
                "omega=0.001",
                "--max-step",
                "0.01",
                "--record",
                "100000",
                "--out",
                "{out}",
            ],
            prep: nothing,
            code: 2,
            needle: "--record = 100000",
        },
        Case {
            what: "inspect: bad --set",
            on: On::Fresh,
            args: &["inspect", "--set", "zeta=-1", "--out", "{out}"],
            prep: nothing,
            code: 2,
            needle: "zeta >= 0",
        },
        Case {
            what: "plot --classes out of order",
            on: On::Finished,
            args: &["plot", "{dir}", "--classes", "2,1"],
            prep: nothing,
            code: 2,
            needle: "--classes '2,1': '1' is not above the one before it",
        },
        Case {
            what: "plot --size too small",
            on: On::Finished,
            args: &["plot", "{dir}", "--size", "10x10"],
            prep: nothing,
            code: 2,
            needle: "--size '10x10': expected WxH",
        },
        Case {
            what: "plot --dpi 20",
            on: On::Finished,
            args: &["plot", "{dir}", "--dpi", "20"],
            prep: nothing,
            code: 2,
            needle: "--dpi 20: allowed 50..=600",
        },
        Case {
            what: "plot --zoom of no axis",
            on: On::Finished,
            args: &["plot", "{dir}", "--zoom", "omega=1:2"],
            prep: nothing,
            code: 2,
            needle: "'omega' is not an axis of this scan",
        },
        Case {
            what: "plot --zoom outside the data",
            on: On::Finished,
            args: &["plot", "{dir}", "--zoom", "k=10:20"],
            prep: nothing,
            code: 2,
            needle: "no value of k in it (the data span 0..2)",
        },
        Case {
            what: "inspect --point past the scan",
            on: On::Finished,
            args: &["inspect", "{dir}", "--point", "99", "--out", "{out}"],
            prep: nothing,
            code: 2,
            needle: "--point 99: allowed 0..=11",
        },
        Case {
            what: "inspect --at missing an axis",
            on: On::Finished,
            args: &["inspect", "{dir}", "--at", "k=1", "--out", "{out}"],
            prep: nothing,
            code: 2,
            needle: "--at: no value for axis mu",
        },
        Case {
            what: "inspect --at outside the grid",
            on: On::Finished,
            args: &["inspect", "{dir}", "--at", "k=9,mu=0.1", "--out", "{out}"],
            prep: nothing,
            code: 2,
            needle: "--at k=9: outside the scan's grid",
        },
        Case {
            what: "inspect --at an axis twice",
            on: On::Finished,
            args: &[
                "inspect",
                "{dir}",
                "--at",
                "k=1,k=1.2,mu=0.1",
                "--out",
                "{out}",
            ],
            prep: nothing,
            code: 2,
            needle: "--at k: given twice",
        },
        Case {
            what: "reduce --stat of a period above --max-period",
            on: On::Finished,
            args: &[
                "reduce",
                "{dir}",
                "--over",
                "k",
                "--stat",
                "fraction:P99999",
                "--out",
                "{out}",
            ],
            prep: nothing,
            code: 2,
            needle: "--stat P99999: allowed P1",
        },
        Case {
            what: "reduce --stat of an unknown metric",
            on: On::Finished,
            args: &[
                "reduce", "{dir}", "--over", "k", "--stat", "max:zz", "--out", "{out}",
            ],
            prep: nothing,
            code: 2,
            needle: "--stat = max:zz: allowed",
        },
        Case {
            what: "reduce --stat comparing with no number",
            on: On::Finished,
            args: &[
                "reduce",
                "{dir}",
                "--over",
                "k",
                "--stat",
                "fraction:coil_current_min<x",
                "--out",
                "{out}",
            ],
            prep: nothing,
            code: 2,
            needle: "a number after '<'",
        },
        Case {
            what: "validate --max-distance nan",
            on: On::Fresh,
            args: &[
                "validate",
                "--axis",
                "k=0:1:4",
                "--engine",
                "cpu",
                "--max-distance",
                "nan",
            ],
            prep: nothing,
            code: 2,
            needle: "--max-distance = NaN: allowed a finite number >= 0",
        },
        Case {
            what: "validate --max-distance negative",
            on: On::Fresh,
            args: &[
                "validate",
                "--axis",
                "k=0:1:4",
                "--engine",
                "cpu",
                "--max-distance=-1",
            ],
            prep: nothing,
            code: 2,
            needle: "--max-distance = -1: allowed a finite number >= 0",
        },
        Case {
            what: "validate --compare 0",
            on: On::Fresh,
            args: &[
                "validate",
                "--axis",
                "k=0:1:4",
                "--engine",
                "cpu",
                "--compare",
                "0",
            ],
            prep: nothing,
            code: 2,
            needle: "--compare = 0: allowed >= 1",
        },
        Case {
            what: "view: not a directory",
            on: On::Fresh,
            args: &["view", "{out}"],
            prep: nothing,
            code: 2,
            needle: "not a directory",
        },
        Case {
            what: "view --classes 0",
            on: On::Finished,
            args: &["view", "{dir}", "--classes", "0"],
            prep: nothing,
            code: 2,
            needle: "--classes '0'",
        },
        Case {
            what: "bench --emulate --lanes-in-flight 10",
            on: On::Fresh,
            args: &["bench", "--emulate", "--lanes-in-flight", "10"],
            prep: nothing,
            code: 2,
            needle: "--lanes-in-flight 10: allowed 64..=16777216",
        },
        Case {
            what: "bench --emulate --sample-early-exit past the grid",
            on: On::Fresh,
            args: &[
                "bench",
                "--emulate",
                "--grid",
                "64",
                "--sample-early-exit",
                "100",
            ],
            prep: nothing,
            code: 2,
            needle: "--sample-early-exit 100: allowed 2..=64",
        },
        Case {
            what: "bench --emulate --subgroup 0",
            on: On::Fresh,
            args: &["bench", "--emulate", "--subgroup", "0"],
            prep: nothing,
            code: 2,
            needle: "--subgroup 0: allowed 1..=128",
        },
        Case {
            what: "bench --emulate --period-end-steps=-1",
            on: On::Fresh,
            args: &["bench", "--emulate", "--period-end-steps=-1"],
            prep: nothing,
            code: 2,
            needle: "--period-end-steps -1: allowed 0..=100",
        },
        Case {
            what: "bench: --runs 2",
            on: On::Fresh,
            args: &["bench", "--runs", "2"],
            prep: nothing,
            code: 2,
            needle: "--runs >= 4",
        },
        Case {
            what: "validate: --min-agreement 2",
            on: On::Fresh,
            args: &[
                "validate",
                "--axis",
                "k=0:1:2",
                "--engine",
                "cpu",
                "--min-agreement",
                "2",
            ],
            prep: nothing,
            code: 2,
            needle: "--min-agreement",
        },
        Case {
            what: "export: --format with --hits",
            on: On::Finished,
            args: &["export", "{dir}", "--format", "netcdf", "--hits", "parquet"],
            prep: nothing,
            code: 2,
            needle: "cannot be used with",
        },
        Case {
            what: "bench --raw onto an existing file",
            on: On::Finished,
            args: &[
                "bench",
                "--runs",
                "16",
                "--periods",
                "4",
                "--raw",
                "{dir}/summary.csv",
            ],
            prep: nothing,
            code: 2,
            needle: "exists; give a new file",
        },
        Case {
            what: "validate: --continuation",
            on: On::Fresh,
            args: &[
                "validate",
                "--axis",
                "k=0:1:4",
                "--engine",
                "cpu",
                "--continuation",
                "forward",
            ],
            prep: nothing,
            code: 2,
            needle: "validate compares fresh starts",
        },
        Case {
            what: "validate: --starts",
            on: On::Fresh,
            args: &[
                "validate",
                "--axis",
                "k=0:1:4",
                "--engine",
                "cpu",
                "--starts",
                "4",
                "--start-range",
                "xj=-0.1:0.1",
            ],
            prep: nothing,
            code: 2,
            needle: "validate compares the runs from --initial",
        },
    ];
    // Config files (the case's `needle` names the key and its line).
    for (what, _, needle) in CONFIGS {
        v.push(Case {
            what,
            on: On::Fresh,
            args: &[],
            prep: nothing,
            code: 2,
            needle,
        });
    }
    v
}

/// Config-file cases: (what, file text, message piece).
const CONFIGS: &[(&str, &str, &str)] = &[
    (
        "config: unknown key",
        "axis = [\"k=0:5:11\"]\nrecrod = 40\n",
        "line 2: unknown key 'recrod'",
    ),
    (
        "config: wrong type",
        "transient = \"many\"\n",
        "line 1: transient",
    ),
    ("config: TOML syntax", "transient = \n", "TOML parse error"),
    ("config: [set] not a table", "set = 5\n", "line 1: set"),
    (
        "config: unknown engine",
        "engine = \"warp\"\n",
        "line 1: engine",
    ),
];

fn drop_last_row(shard: &Path) {
    let p = shard.join("summary.csv");
    let text = std::fs::read_to_string(&p).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines.pop();
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
}

/// Finished scan, partial scan and shards, made once.
struct Fixtures {
    _root: tempfile::TempDir,
    finished: PathBuf,
    partial: PathBuf,
    shards: PathBuf,
}

use common::SMALL_PLAN as PLAN;

fn fixtures() -> &'static Fixtures {
    static F: OnceLock<Fixtures> = OnceLock::new();
    F.get_or_init(|| {
        let root = tempfile::tempdir().unwrap();
        let run = |out: &Path, extra: &[&str], env: Option<(&str, &str)>| {
            let mut c = Command::new(common::BIN);
            c.arg("scan").args(PLAN).args(extra).arg("--out").arg(out);
            if let Some((k, v)) = env {
                c.env(k, v);
            }
            c.output().unwrap()
        };
        let finished = root.path().join("finished");
        assert!(run(&finished, &[], None).status.success());
        let partial = root.path().join("partial");
        let o = run(
            &partial,
            &[],
            Some(("ROTORSWEEP_TEST_STOP_AFTER_TILES", "1")),
        );
        assert_eq!(
            o.status.code(),
            Some(130),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let shards = root.path().join("shards");
        for i in 0..2 {
            let o = run(
                &shards,
                &["--shard", if i == 0 { "0/2" } else { "1/2" }],
                None,
            );
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        }
        Fixtures {
            _root: root,
            finished,
            partial,
            shards,
        }
    })
}

fn copy_dir(from: &Path, to: &Path) {
    let o = Command::new("cp")
        .arg("-r")
        .arg(from)
        .arg(to)
        .output()
        .unwrap();
    assert!(o.status.success());
}

/// The files whose contents must not change under a refused command.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut m = BTreeMap::new();
    for name in [
        "summary.csv",
        "manifest.json",
        "hits.mcap",
        "hits.mcap.partial",
        "scan.json",
    ] {
        for d in [
            dir.to_path_buf(),
            dir.join("shard-0000-of-0002"),
            dir.join("shard-0001-of-0002"),
        ] {
            if let Ok(b) = std::fs::read(d.join(name)) {
                m.insert(d.join(name), b);
            }
        }
    }
    m
}

/// Run one case; returns its (exit code, first message line with temporary paths masked).
fn run_case(c: &Case, k: usize) -> (Option<i32>, String) {
    let f = fixtures();
    let work = tempfile::tempdir().unwrap();
    let out = work.path().join("out");
    let dir = work.path().join("dir");
    match c.on {
        On::Finished => copy_dir(&f.finished, &dir),
        On::Partial => copy_dir(&f.partial, &dir),
        On::Shards => copy_dir(&f.shards, &dir),
        On::Fresh => {}
    }
    (c.prep)(&dir);
    let s0 = dir.join("shard-0000-of-0002");
    let s1 = dir.join("shard-0001-of-0002");
    let mut args: Vec<String> = c
        .args
        .iter()
        .map(|a| {
            a.replace("{out}", out.to_str().unwrap())
                .replace("{dir}", dir.to_str().unwrap())
                .replace("{file}", dir.join("hits.mcap").to_str().unwrap())
                .replace("{s0}", s0.to_str().unwrap())
                .replace("{s1}", s1.to_str().unwrap())
        })
        .collect();
    if c.args.is_empty() {
        // A config-file case.
        let (_, text, _) = CONFIGS.iter().find(|x| x.0 == c.what).unwrap();
        let cfg = work.path().join("scan.toml");
        std::fs::write(&cfg, text).unwrap();
        args = [
            "scan",
            "--engine",
            "cpu",
            "--quiet",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
    }
    let before = snapshot(&dir);
    let holder = (c.what == "directory held by another process").then(|| {
        let lock = dir.join(".rotorsweep.lock");
        let child = Command::new("flock")
            .arg(&lock)
            .args(["sleep", "30"])
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(300));
        child
    });
    let o = Command::new(common::BIN).args(&args).output().unwrap();
    if let Some(mut h) = holder {
        h.kill().ok();
        h.wait().ok();
    }
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(
        o.status.code(),
        Some(c.code),
        "case {k} ({}): {args:?}: {err}",
        c.what
    );
    assert!(
        err.contains(c.needle),
        "case {k} ({}): message lacks '{}': {err}",
        c.what,
        c.needle
    );
    // Said once: the field's message is not repeated, and no part of it follows itself.
    let n = err.matches(c.needle).count();
    assert!(
        n == 1,
        "case {k} ({}): '{}' said {n} times: {err}",
        c.what,
        c.needle
    );
    let first = err.lines().next().unwrap_or("");
    let parts: Vec<&str> = first.split(": ").collect();
    assert!(
        parts.windows(2).all(|w| w[0] != w[1]),
        "case {k} ({}): repeated: {first}",
        c.what
    );
    assert!(
        !out.exists() || c.on == On::Shards && !out.join("summary.csv").exists(),
        "case {k} ({}): {} was created",
        c.what,
        out.display()
    );
    assert!(
        before == snapshot(&dir),
        "case {k} ({}): the directory's outputs changed",
        c.what
    );
    let line = err
        .lines()
        .find(|l| l.contains("error"))
        .unwrap_or("")
        .replace(work.path().to_str().unwrap(), "DIR")
        .replace("rotorsweep: error: ", "");
    (o.status.code(), line)
}

#[test]
fn every_bad_input_is_refused_by_name_and_leaves_nothing_finished_looking() {
    let cases = cases();
    assert!(cases.len() >= 60, "{} cases", cases.len());
    let mut rows = Vec::new();
    for (k, c) in cases.iter().enumerate() {
        let (code, line) = run_case(c, k);
        let short: String = line.chars().take(150).collect();
        rows.push(format!(
            "| {} | {} | `{}` |",
            c.what,
            code.unwrap_or(-1),
            short.replace('|', "\\|").replace('`', "'")
        ));
    }
    let table = format!(
        "| input | exit | message |\n|---|---|---|\n{}\n",
        rows.join("\n")
    );
    let readme_path = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/errors.md");
    let readme = std::fs::read_to_string(readme_path).unwrap();
    let (begin, end) = ("<!-- errors:begin -->\n", "<!-- errors:end -->");
    let i = readme
        .find(begin)
        .expect("docs/errors.md has <!-- errors:begin -->")
        + begin.len();
    let j = readme
        .find(end)
        .expect("docs/errors.md has <!-- errors:end -->");
    if std::env::var("ROTORSWEEP_BLESS").as_deref() == Ok("1") {
        let new = format!("{}{table}{}", &readme[..i], &readme[j..]);
        std::fs::write(readme_path, new).unwrap();
    } else {
        assert!(
            readme[i..j] == table,
            "docs/errors.md's table is out of date: ROTORSWEEP_BLESS=1 cargo test --release --test adversarial"
        );
    }
}

/// Two processes, one directory, many times: never exit 0 with mixed or damaged outputs.
#[test]
fn concurrent_runs_on_one_directory_never_mix() {
    let f = fixtures();
    let reference = std::fs::read(f.finished.join("summary.csv")).unwrap();
    let root = tempfile::tempdir().unwrap();
    let other = root.path().join("other");
    let mut args_b: Vec<&str> = vec!["scan"];
    args_b.extend(PLAN);
    args_b.extend(["--set", "u=0.1"]);
    let mut o = Command::new(common::BIN);
    let ob = o.args(&args_b).arg("--out").arg(&other).output().unwrap();
    assert!(ob.status.success());
    let reference_b = std::fs::read(other.join("summary.csv")).unwrap();
    for rep in 0..10 {
        let dir = root.path().join(format!("rep{rep}"));
        let spawn = |extra: &[&str]| {
            let mut c = Command::new(common::BIN);
            c.arg("scan")
                .args(PLAN)
                .args(extra)
                .arg("--force")
                .arg("--out")
                .arg(&dir);
            c.stderr(std::process::Stdio::piped()).spawn().unwrap()
        };
        let (a, b) = (spawn(&[]), spawn(&["--set", "u=0.1"]));
        let results = [a.wait_with_output().unwrap(), b.wait_with_output().unwrap()];
        let ok = results.iter().filter(|r| r.status.success()).count();
        assert!(ok >= 1, "rep {rep}: neither run finished");
        for r in &results {
            let err = String::from_utf8_lossy(&r.stderr);
            let refused = r.status.code() == Some(2)
                && (err.contains("in use by") || err.contains("meanwhile"));
            assert!(r.status.success() || refused, "rep {rep}: {err}");
        }
        let got = std::fs::read(dir.join("summary.csv")).unwrap();
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("scan.json")).unwrap()).unwrap();
        let u = json["plan"]["params"]["u"].as_f64().unwrap();
        let want = if u == 0.1 { &reference_b } else { &reference };
        assert!(
            &got == want,
            "rep {rep}: summary.csv does not match its scan.json's plan"
        );
        let info = common::rotorsweep(&["info", dir.join("hits.mcap").to_str().unwrap()]);
        assert!(
            info.status.success(),
            "rep {rep}: {}",
            String::from_utf8_lossy(&info.stdout)
        );
    }
    // Two resumes of one interrupted scan at once: one finishes it, the other is refused.
    for rep in 0..5 {
        let dir = root.path().join(format!("resume{rep}"));
        copy_dir(&f.partial, &dir);
        let spawn = || {
            Command::new(common::BIN)
                .args(["scan", "--resume", dir.to_str().unwrap(), "--quiet"])
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        };
        let (a, b) = (spawn(), spawn());
        let results = [a.wait_with_output().unwrap(), b.wait_with_output().unwrap()];
        for r in &results {
            let err = String::from_utf8_lossy(&r.stderr);
            let refused = r.status.code() == Some(2) && err.contains("in use by");
            assert!(r.status.success() || refused, "resume rep {rep}: {err}");
        }
        assert!(results.iter().any(|r| r.status.success()));
        assert!(std::fs::read(dir.join("summary.csv")).unwrap() == reference);
        let info = common::rotorsweep(&["info", dir.join("hits.mcap").to_str().unwrap()]);
        assert!(info.status.success(), "resume rep {rep}");
    }
}
