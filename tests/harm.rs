//! No harm from any input (issue 33): every case builds a workspace (a finished scan, its
//! shards, a user's files beside them, planted links), runs one command against it, and
//! checks the exit code, a piece of the message, and that every file of the workspace
//! outside what the case may change is byte-identical afterwards, a link's target included.
//!
//! Then the damage matrix: each reading command on a scan damaged in each of many ways must
//! refuse it (never a panic, never exit 0 with output that disagrees with the plan).

use std::collections::BTreeMap;
use std::os::unix::fs::symlink;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

mod common;

/// A plan small enough to scan in a second: 6 x 2 points, 3 tiles.
use common::SMALL_PLAN as PLAN;

struct Fixtures {
    _root: tempfile::TempDir,
    /// A finished scan with hits.
    scan: PathBuf,
    /// A scan stopped after 1 of 3 tiles.
    partial: PathBuf,
    /// `shard-0000-of-0002`, `shard-0001-of-0002`.
    shards: PathBuf,
}

fn fixtures() -> &'static Fixtures {
    static F: OnceLock<Fixtures> = OnceLock::new();
    F.get_or_init(|| {
        let root = tempfile::tempdir().unwrap();
        let run = |out: &Path, extra: &[&str], stop: bool| {
            let mut c = Command::new(common::BIN);
            c.arg("scan").args(PLAN).args(extra).arg("--out").arg(out);
            if stop {
                c.env("ROTORSWEEP_TEST_STOP_AFTER_TILES", "1");
            }
            c.output().unwrap()
        };
        let scan = root.path().join("scan");
        assert!(run(&scan, &[], false).status.success());
        let partial = root.path().join("partial");
        assert_eq!(run(&partial, &[], true).status.code(), Some(130));
        let shards = root.path().join("shards");
        for s in ["0/2", "1/2"] {
            let o = run(&shards, &["--shard", s], false);
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        }
        Fixtures {
            _root: root,
            scan,
            partial,
            shards,
        }
    })
}

fn copy_dir(from: &Path, to: &Path) {
    let o = Command::new("cp")
        .arg("-a")
        .arg(from)
        .arg(to)
        .output()
        .unwrap();
    assert!(o.status.success());
}

/// What a path is: a file's bytes, a link's target, or a directory.
#[derive(Debug, PartialEq)]
enum Entry {
    File(Vec<u8>),
    Link(PathBuf),
    Dir,
}

/// Every entry under `root`, by path relative to it, links not followed.
fn snapshot(root: &Path) -> BTreeMap<PathBuf, Entry> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<PathBuf, Entry>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            let rel = p.strip_prefix(root).unwrap().to_path_buf();
            let m = std::fs::symlink_metadata(&p).unwrap();
            if m.file_type().is_symlink() {
                out.insert(rel, Entry::Link(std::fs::read_link(&p).unwrap()));
            } else if m.is_dir() {
                out.insert(rel, Entry::Dir);
                walk(root, &p, out);
            } else {
                out.insert(rel, Entry::File(std::fs::read(&p).unwrap()));
            }
        }
    }
    let mut m = BTreeMap::new();
    walk(root, root, &mut m);
    m
}

/// The workspace of a case: `scan` (finished), `partial`, `shards/`, a user's `thesis.tex`
/// and `victim.txt` (what planted links point at).
fn workspace() -> tempfile::TempDir {
    let f = fixtures();
    let w = tempfile::tempdir().unwrap();
    copy_dir(&f.scan, &w.path().join("scan"));
    copy_dir(&f.partial, &w.path().join("partial"));
    copy_dir(&f.shards, &w.path().join("shards"));
    std::fs::write(w.path().join("thesis.tex"), "\\documentclass{article}\n").unwrap();
    std::fs::write(w.path().join("victim.txt"), "must not change\n").unwrap();
    w
}

struct Case {
    what: &'static str,
    /// Changes to the workspace before the run.
    prep: fn(&Path),
    /// `{w}` is the workspace.
    args: &'static [&'static str],
    code: i32,
    needle: &'static str,
    /// Workspace paths the command may change (its `--out`); all else stays byte-identical.
    may_change: &'static [&'static str],
    /// Paths under those that must stay all the same (a user's file in an output directory).
    keep: &'static [&'static str],
    /// Checks after the run.
    after: fn(&Path, &str),
}

fn none(_: &Path) {}
fn no_check(_: &Path, _: &str) {}

fn link(w: &Path, at: &str) {
    symlink(w.join("victim.txt"), w.join(at)).unwrap();
}

fn cases() -> Vec<Case> {
    let c = |what, prep, args, code, needle| Case {
        what,
        prep,
        args,
        code,
        needle,
        may_change: &[],
        keep: &[],
        after: no_check,
    };
    vec![
        // --force removes only what rotorsweep wrote, never an input.
        c(
            "export --out PARENT --force",
            none,
            &["export", "{w}/scan", "--out", "{w}", "--force"],
            2,
            "contains the input",
        ),
        c(
            "export --hits parquet --out DIR/summary.parquet --force",
            none,
            &[
                "export",
                "{w}/scan",
                "--hits",
                "parquet",
                "--out",
                "{w}/scan/summary.parquet",
                "--force",
            ],
            2,
            "is not a hits Parquet file",
        ),
        c(
            "export --out a user's directory --force",
            |w| std::fs::create_dir(w.join("mine")).unwrap(),
            &["export", "{w}/scan", "--out", "{w}/mine", "--force"],
            2,
            "is not a Zarr store rotorsweep exported",
        ),
        c(
            "reduce DIR --out DIR --force",
            none,
            &[
                "reduce",
                "{w}/scan",
                "--over",
                "k",
                "--stat",
                "fraction:P1",
                "--out",
                "{w}/scan",
                "--force",
            ],
            2,
            "is the input",
        ),
        c(
            "reduce --out inside DIR --force",
            none,
            &[
                "reduce",
                "{w}/scan",
                "--over",
                "k",
                "--stat",
                "fraction:P1",
                "--out",
                "{w}/scan/r",
                "--force",
            ],
            2,
            "lies inside the input",
        ),
        c(
            "inspect DIR --point 3 --out DIR --force",
            none,
            &[
                "inspect", "{w}/scan", "--point", "3", "--out", "{w}/scan", "--force",
            ],
            2,
            "is the input",
        ),
        c(
            "reclassify DIR/hits.mcap --out DIR --force",
            none,
            &[
                "reclassify",
                "{w}/scan/hits.mcap",
                "--out",
                "{w}/scan",
                "--force",
            ],
            2,
            "contains the input",
        ),
        c(
            "merge --out one of the shards --force",
            none,
            &[
                "merge",
                "{w}/shards/shard-0000-of-0002",
                "{w}/shards/shard-0001-of-0002",
                "--out",
                "{w}/shards/shard-0000-of-0002",
                "--force",
            ],
            2,
            "is the input",
        ),
        c(
            "reclassify a broken file --out EXISTING --force",
            |w| {
                let p = w.join("broken.mcap");
                let b = std::fs::read(w.join("scan/hits.mcap")).unwrap();
                std::fs::write(&p, &b[..b.len() * 2 / 3]).unwrap();
                copy_dir(&w.join("scan"), &w.join("existing"));
            },
            &[
                "reclassify",
                "{w}/broken.mcap",
                "--out",
                "{w}/existing",
                "--force",
            ],
            2,
            "nothing was written",
        ),
        c(
            "info --recover DIR/summary.csv --force",
            none,
            &[
                "info",
                "{w}/scan/hits.mcap",
                "--recover",
                "{w}/scan/summary.csv",
                "--force",
            ],
            2,
            "is not an MCAP file",
        ),
        c(
            "scan --force into a user's directory",
            |w| {
                std::fs::create_dir(w.join("mine")).unwrap();
                std::fs::write(w.join("mine/period_map.png"), "my own figure").unwrap();
            },
            &[
                "scan", "--axis", "k=0:1:2", "--engine", "cpu", "--quiet", "--out", "{w}/mine",
                "--force",
            ],
            2,
            "holds files rotorsweep did not write",
        ),
        Case {
            may_change: &["scan"],
            keep: &["scan/tiles/notes.txt", "scan/notes.md"],
            after: |w, _| {
                assert!(w.join("scan/tiles/notes.txt").exists());
                assert!(
                    !w.join("scan/scan.zarr").exists(),
                    "a stale scan.zarr stayed"
                );
            },
            ..c(
                "scan --force over a scan with a user's tiles/ file and an old scan.zarr",
                |w| {
                    let o = common::rotorsweep(&["export", w.join("scan").to_str().unwrap()]);
                    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
                    std::fs::create_dir(w.join("scan/tiles")).unwrap();
                    std::fs::write(w.join("scan/tiles/notes.txt"), "mine").unwrap();
                    std::fs::write(w.join("scan/notes.md"), "mine too").unwrap();
                },
                &[
                    "scan",
                    "--axis",
                    "k=0:1:2",
                    "--engine",
                    "cpu",
                    "--quiet",
                    "--no-plots",
                    "--out",
                    "{w}/scan",
                    "--force",
                ],
                0,
                "",
            )
        },
        // No write through a planted link.
        c(
            "plot through a period_map.png.partial link",
            |w| link(w, "scan/period_map.png.partial"),
            &["plot", "{w}/scan"],
            2,
            "period_map.png.partial: is a symbolic link",
        ),
        c(
            "view through a view.html.partial link",
            |w| link(w, "scan/view.html.partial"),
            &["view", "{w}/scan"],
            2,
            "view.html.partial: is a symbolic link",
        ),
        c(
            "resume through a summary.csv.partial link",
            |w| link(w, "partial/summary.csv.partial"),
            &["scan", "--resume", "{w}/partial", "--quiet"],
            2,
            "summary.csv.partial: is a symbolic link",
        ),
        c(
            "resume through a scan.json.partial link",
            |w| link(w, "partial/scan.json.partial"),
            &["scan", "--resume", "{w}/partial", "--quiet"],
            2,
            "scan.json.partial: is a symbolic link",
        ),
        c(
            "resume through a tiles link",
            |w| {
                std::fs::rename(w.join("partial/tiles"), w.join("elsewhere")).unwrap();
                symlink(w.join("elsewhere"), w.join("partial/tiles")).unwrap();
            },
            &["scan", "--resume", "{w}/partial", "--quiet"],
            2,
            "tiles: is a symbolic link",
        ),
        c(
            "plot with a .rotorsweep.lock link",
            |w| {
                let _ = std::fs::remove_file(w.join("scan/.rotorsweep.lock"));
                link(w, "scan/.rotorsweep.lock");
            },
            &["plot", "{w}/scan"],
            2,
            ".rotorsweep.lock: is a symbolic link",
        ),
        c(
            "reduce into a directory with a .rotorsweep.lock link",
            |w| {
                std::fs::create_dir(w.join("r")).unwrap();
                link(w, "r/.rotorsweep.lock");
            },
            &[
                "reduce",
                "{w}/scan",
                "--over",
                "k",
                "--stat",
                "fraction:P1",
                "--out",
                "{w}/r",
                "--force",
            ],
            2,
            ".rotorsweep.lock: is a symbolic link",
        ),
        Case {
            may_change: &["scan"],
            after: |_, err| {
                assert!(
                    !err.contains("root:x:0"),
                    "the lock's text was echoed: {err}"
                )
            },
            ..c(
                "a lock file with foreign text is not echoed",
                |w| {
                    std::fs::write(w.join("scan/.rotorsweep.lock"), "root:x:0:0:root:/root\n")
                        .unwrap()
                },
                &["plot", "{w}/scan"],
                0,
                "taking over from a process whose record is unreadable",
            )
        },
        // Idempotent steps, for a re-submitted job array.
        Case {
            may_change: &["scan"],
            ..c(
                "resume a finished scan",
                none,
                &["scan", "--resume", "{w}/scan"],
                0,
                "already complete; nothing to resume",
            )
        },
        c(
            "--resume with another --out",
            none,
            &["scan", "--resume", "{w}/partial", "--out", "{w}/elsewhere"],
            2,
            "a resumed scan continues in its own directory",
        ),
        Case {
            may_change: &["merged"],
            after: |w, _| assert!(w.join("merged/summary.csv").exists()),
            ..c(
                "merge again into its own output",
                |w| {
                    let s = w.join("shards");
                    let o = common::rotorsweep(&[
                        "merge",
                        s.join("shard-0000-of-0002").to_str().unwrap(),
                        s.join("shard-0001-of-0002").to_str().unwrap(),
                        "--out",
                        w.join("merged").to_str().unwrap(),
                    ]);
                    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
                },
                &[
                    "merge",
                    "{w}/shards/shard-0000-of-0002",
                    "{w}/shards/shard-0001-of-0002",
                    "--out",
                    "{w}/merged",
                ],
                0,
                "",
            )
        },
        // Bounded reads.
        c(
            "--config /dev/zero",
            none,
            &["scan", "--config", "/dev/zero", "--out", "{w}/o"],
            2,
            "--config /dev/zero: not a regular file",
        ),
        c(
            "--points /dev/zero",
            none,
            &["scan", "--points", "/dev/zero", "--out", "{w}/o"],
            2,
            "--points /dev/zero: not a regular file",
        ),
        c(
            "info /dev/zero",
            none,
            &["info", "/dev/zero"],
            2,
            "/dev/zero: not a regular file",
        ),
        c(
            "plot --size 8000x8000 --dpi 600",
            none,
            &["plot", "{w}/scan", "--size", "8000x8000", "--dpi", "600"],
            2,
            "allowed at most 67108864 pixels",
        ),
        c(
            "bench --periods 4294967295",
            none,
            &["bench", "--periods", "4294967295", "--no-rk45"],
            2,
            "--periods 4 ..= 2097152",
        ),
        c(
            "plot --stability-class on a single-start scan",
            none,
            &["plot", "{w}/scan", "--stability-class", "P1"],
            2,
            "only for a multi-start scan",
        ),
        c(
            "inspect --direction backward on a one-way scan",
            none,
            &[
                "inspect",
                "{w}/scan",
                "--point",
                "1",
                "--direction",
                "backward",
                "--out",
                "{w}/i",
            ],
            2,
            "only a --continuation both scan has a backward run",
        ),
        c(
            "--range with --points",
            |w| std::fs::write(w.join("pts.csv"), "omega,k\n1,2\n").unwrap(),
            &[
                "scan",
                "--points",
                "{w}/pts.csv",
                "--range",
                "mu=0:1",
                "--engine",
                "cpu",
                "--out",
                "{w}/o",
            ],
            2,
            "a --points file gives its points",
        ),
        // Readers refuse what is not one whole finished scan.
        c(
            "plot of a shard",
            none,
            &["plot", "{w}/shards/shard-0000-of-0002"],
            2,
            "merge the shards first",
        ),
        c(
            "view of an unfinished scan",
            none,
            &["view", "{w}/partial"],
            2,
            "the scan is unfinished",
        ),
        c(
            "merge a hits shard beside a --no-hits shard",
            |w| {
                let s1 = w.join("shards/shard-0001-of-0002");
                std::fs::remove_dir_all(&s1).unwrap();
                let mut c = Command::new(common::BIN);
                c.arg("scan")
                    .args(PLAN)
                    .args(["--shard", "1/2", "--no-hits", "--out"]);
                assert!(c.arg(w.join("shards")).output().unwrap().status.success());
            },
            &[
                "merge",
                "{w}/shards/shard-0000-of-0002",
                "{w}/shards/shard-0001-of-0002",
                "--out",
                "{w}/merged",
            ],
            2,
            "merge shards scanned alike",
        ),
        c(
            "merge a shard whose summary was edited",
            |w| edit_value(&w.join("shards/shard-0001-of-0002/summary.csv")),
            &[
                "merge",
                "{w}/shards/shard-0000-of-0002",
                "{w}/shards/shard-0001-of-0002",
                "--out",
                "{w}/merged",
            ],
            2,
            "changed after the scan",
        ),
    ]
}

/// Change one digit of the last value of the first data row (same length).
fn edit_value(p: &Path) {
    let mut text = std::fs::read_to_string(p).unwrap();
    let line = text.find('\n').unwrap() + 1;
    let end = line + text[line..].find('\n').unwrap();
    let i = (line..end)
        .rev()
        .find(|&i| text.as_bytes()[i].is_ascii_digit())
        .unwrap();
    let d = if &text[i..=i] == "7" { "3" } else { "7" };
    text.replace_range(i..=i, d);
    std::fs::write(p, text).unwrap();
}

fn run_case(c: &Case) {
    let w = workspace();
    (c.prep)(w.path());
    let before = snapshot(w.path());
    let args: Vec<String> = c
        .args
        .iter()
        .map(|a| a.replace("{w}", w.path().to_str().unwrap()))
        .collect();
    let o = Command::new(common::BIN).args(&args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(c.code), "{}: {args:?}: {err}", c.what);
    assert!(
        err.contains(c.needle),
        "{}: message lacks '{}': {err}",
        c.what,
        c.needle
    );
    assert!(!err.contains("panicked"), "{}: {err}", c.what);
    let after = snapshot(w.path());
    let free = |p: &Path| {
        c.may_change.iter().any(|m| p.starts_with(m)) && !c.keep.iter().any(|k| p == Path::new(k))
    };
    for (p, e) in &before {
        if !free(p) {
            assert_eq!(Some(e), after.get(p), "{}: {} changed", c.what, p.display());
        }
    }
    for p in after.keys() {
        assert!(
            before.contains_key(p) || free(p),
            "{}: {} was created",
            c.what,
            p.display()
        );
    }
    assert_eq!(
        std::fs::read(w.path().join("victim.txt")).unwrap(),
        b"must not change\n",
        "{}: a link's target changed",
        c.what
    );
    (c.after)(w.path(), &err);
}

#[test]
fn no_input_harms_a_file_rotorsweep_did_not_write() {
    let cases = cases();
    for c in &cases {
        run_case(c);
    }
    eprintln!("{} harm cases", cases.len());
}

/// Ways to damage a finished scan directory. Those marked `old` also drop the manifest's
/// file records (a directory written before they were kept), so the row checks themselves
/// must catch the damage.
/// (what, without file records, how).
type Damage = (&'static str, bool, fn(&Path));

const DAMAGES: &[Damage] = &[
    ("summary.csv header only", false, |d| keep_lines(d, 1)),
    ("a row dropped", true, |d| {
        edit_lines(d, |l| {
            l.remove(3);
        })
    }),
    ("a row duplicated", true, |d| {
        edit_lines(d, |l| {
            let r = l[2].clone();
            l.insert(2, r);
        })
    }),
    ("point 99999", true, |d| {
        edit_lines(d, |l| l[1] = l[1].replacen('0', "99999", 1))
    }),
    ("two rows swapped", true, |d| {
        edit_lines(d, |l| l.swap(1, 2))
    }),
    ("a status no class has", true, |d| {
        edit_lines(d, |l| {
            l[1] = l[1]
                .replace("nonsync", "chaotic")
                .replace("periodic", "chaotic")
        })
    }),
    ("a period with the wrong status", true, |d| {
        edit_lines(d, |l| l[1] = l[1].replace(",nonsync,", ",periodic,"))
    }),
    ("a value edited", false, |d| {
        edit_value(&d.join("summary.csv"))
    }),
    ("the axis count edited in scan.json", false, |d| {
        replace_in(&d.join("scan.json"), "\"count\": 6", "\"count\": 7")
    }),
    ("the axis count edited in both records", false, |d| {
        replace_in(&d.join("scan.json"), "\"count\": 6", "\"count\": 7");
        replace_in(&d.join("manifest.json"), "\"count\": 6", "\"count\": 7");
    }),
    ("finished: false", false, |d| {
        replace_in(
            &d.join("manifest.json"),
            "\"finished\": true",
            "\"finished\": false",
        )
    }),
    ("no manifest", false, |d| {
        std::fs::remove_file(d.join("manifest.json")).unwrap()
    }),
    ("manifest not JSON", false, |d| {
        std::fs::write(d.join("manifest.json"), "{").unwrap()
    }),
    ("scan.json not JSON", false, |d| {
        std::fs::write(d.join("scan.json"), "[").unwrap()
    }),
    ("no summary.csv", false, |d| {
        std::fs::remove_file(d.join("summary.csv")).unwrap()
    }),
    ("hits.mcap cut short", false, |d| {
        let p = d.join("hits.mcap");
        let b = std::fs::read(&p).unwrap();
        std::fs::write(&p, &b[..b.len() / 2]).unwrap();
    }),
    ("a header column renamed", true, |d| {
        edit_lines(d, |l| l[0] = l[0].replace("status", "state"))
    }),
];

fn replace_in(p: &Path, from: &str, to: &str) {
    let t = std::fs::read_to_string(p).unwrap();
    assert!(t.contains(from), "{} lacks {from}", p.display());
    std::fs::write(p, t.replacen(from, to, 1)).unwrap();
}

fn edit_lines(d: &Path, f: impl Fn(&mut Vec<String>)) {
    let p = d.join("summary.csv");
    let mut lines: Vec<String> = std::fs::read_to_string(&p)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    f(&mut lines);
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
}

fn keep_lines(d: &Path, n: usize) {
    edit_lines(d, |l| l.truncate(n));
}

/// Drop `files` from the manifest (it is outside the fingerprint, as in older directories).
fn drop_file_records(d: &Path) {
    let p = d.join("manifest.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    v.as_object_mut().unwrap().remove("files");
    std::fs::write(&p, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

/// Reading commands, `{d}` the damaged directory, `{o}` a fresh output.
const READERS: &[&[&str]] = &[
    &["plot", "{d}"],
    &["view", "{d}"],
    &[
        "reduce",
        "{d}",
        "--over",
        "k",
        "--stat",
        "fraction:P1",
        "--out",
        "{o}",
    ],
    &["export", "{d}", "--out", "{o}"],
    &["export", "{d}", "--hits", "parquet", "--out", "{o}"],
    &["inspect", "{d}", "--point", "0", "--out", "{o}"],
];

#[test]
fn every_reader_refuses_every_damaged_scan() {
    let f = fixtures();
    let mut n = 0;
    for (what, old, damage) in DAMAGES {
        let w = tempfile::tempdir().unwrap();
        let d = w.path().join("d");
        copy_dir(&f.scan, &d);
        if *old {
            drop_file_records(&d);
        }
        damage(&d);
        for r in READERS {
            let o = w.path().join("o");
            let args: Vec<String> = r
                .iter()
                .map(|a| {
                    a.replace("{d}", d.to_str().unwrap())
                        .replace("{o}", o.to_str().unwrap())
                })
                .collect();
            let out = Command::new(common::BIN).args(&args).output().unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            let code = out.status.code();
            assert!(
                matches!(code, Some(1) | Some(2)) && !err.contains("panicked"),
                "{what}: {args:?} exited {code:?}: {err}"
            );
            assert!(!o.exists(), "{what}: {args:?} created its output: {err}");
            n += 1;
        }
    }
    assert!(DAMAGES.len() >= 12);
    eprintln!(
        "{n} damaged reads refused ({} damages x {} readers)",
        DAMAGES.len(),
        READERS.len()
    );
}

/// `--partial` reads one shard on purpose: every output says so (stdout, each figure's
/// pixels via its SVG twin and the PNG's `Comment`, view.html, reduce.json), and a command
/// without the flag, or one that makes a dataset, still refuses the shard.
#[test]
fn a_partial_view_of_a_shard_says_so_in_every_output() {
    let w = workspace();
    let shard = w.path().join("shards/shard-0001-of-0002");
    let s = shard.to_str().unwrap();
    let red = w.path().join("red");
    let label = "partial: 6 of 12 points (points 6-11)";
    let runs: [&[&str]; 3] = [
        &["plot", s, "--partial"],
        &["view", s, "--partial"],
        &[
            "reduce",
            s,
            "--partial",
            "--over",
            "mu",
            "--stat",
            "fraction:P1",
            "--out",
            red.to_str().unwrap(),
        ],
    ];
    for args in runs {
        let o = Command::new(common::BIN).args(args).output().unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(text.contains(label), "{args:?}: {text}");
    }
    let mut figures = 0;
    for dir in [&shard, &red] {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            let bytes = std::fs::read(&p).unwrap();
            let has = |needle: &[u8]| bytes.windows(needle.len()).any(|x| x == needle);
            match p.extension().and_then(|x| x.to_str()) {
                Some("png") => {
                    let chunk = [b"tEXtComment\0".as_slice(), label.as_bytes()].concat();
                    assert!(has(&chunk), "{}: no Comment chunk", p.display());
                    figures += 1;
                }
                Some("svg") | Some("html") => {
                    assert!(has(label.as_bytes()), "{}", p.display());
                }
                _ => {}
            }
        }
    }
    assert!(figures >= 1, "{figures} figures");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(red.join("reduce.json")).unwrap()).unwrap();
    assert_eq!(r["partial"], label);
    for args in [
        vec!["export", s, "--partial", "--out", "x"],
        vec!["inspect", s, "--partial", "--point", "6"],
        vec![
            "reduce",
            s,
            "--over",
            "mu",
            "--stat",
            "fraction:P1",
            "--out",
            "y",
        ],
    ] {
        let o = Command::new(common::BIN)
            .args(&args)
            .current_dir(w.path())
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
    }
}
