//! Property-based fuzzing (proptest) of every parser that reads user or file input: axis
//! specs, `--set`, point CSV files, the manifest and scan record of a scan directory, the
//! summary rows [`ScanDir`] verifies, and the MCAP reader. Each property is "never panics,
//! and what it accepts is consistent" (an axis spec that parses prints back to itself).
//!
//! The inputs are random text and bytes, and real files (a finished scan's manifest,
//! summary and hits) with random bytes changed, cut or inserted: mutations of valid input
//! reach far deeper than noise. CI runs the default `PROPTEST_CASES` (256 a property, about
//! half a minute in all); `PROPTEST_CASES=20000 cargo test --release --test fuzz` runs a
//! longer campaign.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use proptest::prelude::*;
use rotorsweep::jobs::checkpoint::Manifest;
use rotorsweep::jobs::scandir::{ScanDir, Scope};
use rotorsweep::plan::{parse_set, Axis, PointSet};

mod common;

/// A finished scan made once: its files are the seeds of the mutation properties.
fn seed() -> &'static (tempfile::TempDir, PathBuf) {
    static S: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    S.get_or_init(|| {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("scan");
        let o = Command::new(common::BIN)
            .arg("scan")
            .args(common::SMALL_PLAN)
            .arg("--out")
            .arg(&dir)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        (root, dir)
    })
}

fn seed_file(name: &str) -> Vec<u8> {
    std::fs::read(seed().1.join(name)).unwrap()
}

/// `bytes` with a few random edits: a byte set, a range cut, bytes inserted.
fn mutated(bytes: Vec<u8>) -> impl Strategy<Value = Vec<u8>> {
    let n = bytes.len().max(1);
    proptest::collection::vec((0..3u8, 0..n, any::<u8>(), 1..16usize), 1..6).prop_map(
        move |edits| {
            let mut b = bytes.clone();
            for (kind, at, byte, len) in edits {
                let at = at.min(b.len());
                match kind {
                    0 if at < b.len() => b[at] = byte,
                    1 => {
                        let end = (at + len).min(b.len());
                        b.drain(at..end);
                    }
                    _ => b
                        .splice(at..at, std::iter::repeat_n(byte, len))
                        .for_each(drop),
                }
            }
            b
        },
    )
}

/// A copy of the seed scan with `name` replaced by `bytes`.
fn damaged_copy(name: &str, bytes: &[u8]) -> (tempfile::TempDir, PathBuf) {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("d");
    std::fs::create_dir(&d).unwrap();
    for e in std::fs::read_dir(&seed().1).unwrap() {
        let p = e.unwrap().path();
        if p.is_file() {
            std::fs::copy(&p, d.join(p.file_name().unwrap())).unwrap();
        }
    }
    std::fs::write(d.join(name), bytes).unwrap();
    (t, d)
}

fn axis_like() -> impl Strategy<Value = String> {
    let name = prop_oneof![
        Just("k".to_string()),
        Just("omega".to_string()),
        Just("mu".to_string()),
        Just("xj".to_string()),
        "[a-z]{0,6}",
    ];
    let num = prop_oneof![
        any::<f64>().prop_map(|x| x.to_string()),
        (-10.0..10.0f64).prop_map(|x| format!("{x:.3}")),
        Just("nan".to_string()),
        Just("1e400".to_string()),
        "[0-9.e+-]{0,8}",
    ];
    let count = prop_oneof![(0u32..5000).prop_map(|c| c.to_string()), "[0-9]{0,12}"];
    (
        name,
        num.clone(),
        num,
        count,
        prop_oneof![Just(""), Just(":log"), Just(":x")],
    )
        .prop_map(|(n, a, b, c, s)| format!("{n}={a}:{b}:{c}{s}"))
}

proptest! {
    #[test]
    fn axis_specs_never_panic_and_print_back(s in prop_oneof![axis_like(), ".{0,40}"]) {
        if let Ok(a) = s.parse::<Axis>() {
            let again: Axis = a.to_string().parse().expect("an axis prints as a spec that parses");
            prop_assert_eq!(again.to_string(), a.to_string());
        }
    }

    #[test]
    fn set_values_never_panic(s in prop_oneof!["[a-z]{0,6}=[0-9.e+-]{0,10}", ".{0,30}"]) {
        if let Ok((_, v)) = parse_set(&s) {
            prop_assert!(v.is_finite());
        }
    }

    #[test]
    fn point_files_never_panic(text in prop_oneof![
        "(omega|k|mu|spin)(,(omega|k|mu|#))*\n([0-9.e+-]{0,6}(,[0-9.e+-]{0,6}){0,3}\n){0,5}",
        ".{0,80}",
    ]) {
        let t = tempfile::NamedTempFile::new().unwrap();
        std::fs::write(t.path(), &text).unwrap();
        let _ = PointSet::read_csv(t.path());
    }

    #[test]
    fn damaged_manifests_never_panic(bytes in mutated(seed_file("manifest.json"))) {
        let (_t, d) = damaged_copy("manifest.json", &bytes);
        let _ = Manifest::read(&d);
        let _ = Manifest::load(&d);
        let _ = ScanDir::open(&d, "fuzz", Scope::Whole);
    }

    #[test]
    fn damaged_scan_records_never_panic(bytes in mutated(seed_file("scan.json"))) {
        let (_t, d) = damaged_copy("scan.json", &bytes);
        prop_assert!(ScanDir::open(&d, "fuzz", Scope::Whole).is_err() || bytes == seed_file("scan.json"));
    }

    #[test]
    fn damaged_summaries_are_refused_or_unchanged(bytes in mutated(seed_file("summary.csv"))) {
        let (_t, d) = damaged_copy("summary.csv", &bytes);
        let opened = ScanDir::open(&d, "fuzz", Scope::Whole);
        prop_assert!(opened.is_err() || bytes == seed_file("summary.csv"));
    }

    /// Without the manifest's file records (a directory of an older version) the row checks
    /// alone stand: never a panic, and a directory that opens has every row's identity.
    #[test]
    fn damaged_summaries_without_records_never_panic(bytes in mutated(seed_file("summary.csv"))) {
        let (_t, d) = damaged_copy("summary.csv", &bytes);
        let p = d.join("manifest.json");
        let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
        v.as_object_mut().unwrap().remove("files");
        std::fs::write(&p, v.to_string()).unwrap();
        if ScanDir::open(&d, "fuzz", Scope::Whole).is_ok() {
            let text = String::from_utf8(bytes).expect("an opened summary is text");
            prop_assert_eq!(text.lines().count(), 13);
        }
    }

    #[test]
    fn damaged_hit_files_never_panic(bytes in mutated(seed_file("hits.mcap"))) {
        let mut hits = 0usize;
        let scan = rotorsweep::jobs::hits::read_batches(
            &bytes,
            |b| { hits += b.states.len(); Ok(()) },
            |_, _| Ok(()),
        );
        // A file that reads whole holds no more hits than the seed's.
        if scan.error.is_none() {
            prop_assert!(hits <= 12 * 8);
        }
        let _ = rotorsweep::jobs::hits::recover(&bytes, &tempfile::tempdir().unwrap().path().join("r.mcap"));
    }
}

/// The seed itself opens: the properties above refuse damage, not everything.
#[test]
fn the_undamaged_seed_opens() {
    let s = ScanDir::open(Path::new(&seed().1), "fuzz", Scope::Whole).unwrap();
    assert_eq!(s.plan.n_points(), 12);
}
