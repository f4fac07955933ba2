//! hits.mcap: round trip (bitwise for the stored precision), corruption and truncation
//! detection, recovery, reclassification, and the documented Python loader.

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use rotorsweep::engine::cpu::CpuEngine;
use rotorsweep::engine::Engine;
use rotorsweep::jobs::hits::read_batches;
use rotorsweep::jobs::scan::{run_scan, ScanOptions, ScanOutcome};
use rotorsweep::jobs::scandir::prepare_out_dir;
use rotorsweep::model::State;
use rotorsweep::outputs::Compression;
use rotorsweep::plan::Plan;

/// A plan of 512 points (several CPU tiles), with diverging points among them.
fn plan() -> Plan {
    let mut p = Plan::new(vec![
        "omega=0.6:2.5:16".parse().unwrap(),
        "u=0.05:0.45:32".parse().unwrap(),
    ]);
    p.params.k = 0.0;
    p.params.mu = 0.0;
    p.numerics.transient = 30;
    p.numerics.record = 40;
    p.numerics.max_period = 8;
    p
}

fn scan(engine: &mut dyn Engine, plan: &Plan, dir: &Path, c: Compression) {
    let _lock = prepare_out_dir(dir, false, "test", &[]).unwrap();
    // Tiles of 128 points: several batches and chunks in the file.
    let opts = ScanOptions {
        mcap: Some(c),
        lanes: Some(128),
        ..Default::default()
    };
    run_scan(plan, engine, dir, &opts).unwrap();
}

/// Hits per point as stored in the file.
fn stored(path: &Path) -> BTreeMap<u64, Vec<(u32, State<f64>)>> {
    let bytes = std::fs::read(path).unwrap();
    let mut m: BTreeMap<u64, Vec<(u32, State<f64>)>> = BTreeMap::new();
    let fs = read_batches(
        &bytes,
        |b| {
            for (i, s) in b.hits() {
                m.entry(i).or_default().push((b.period, *s));
            }
            Ok(())
        },
        |_, _| Ok(()),
    );
    assert!(fs.complete, "{:?}", fs.error);
    m
}

fn round_trip(engine: &mut dyn Engine, c: Compression) {
    let plan = plan();
    let dir = tempfile::tempdir().unwrap();
    scan(engine, &plan, dir.path(), c);
    let runs = engine.run(&plan, 0..plan.n_points()).unwrap();
    let got = stored(&dir.path().join("hits.mcap"));
    let mut diverged = 0;
    for (i, run) in runs.iter().enumerate() {
        let hits = got.get(&(i as u64)).cloned().unwrap_or_default();
        assert_eq!(hits.len(), run.hits.len(), "point {i}");
        for (k, ((period, s), want)) in hits.iter().zip(&run.hits).enumerate() {
            assert_eq!(*period, plan.numerics.transient + k as u32);
            // Bitwise: f64 as written; f32 widened exactly both ways.
            assert!(
                s.iter().zip(want).all(|(a, b)| a.to_bits() == b.to_bits()),
                "point {i} hit {k}"
            );
        }
        diverged += run.diverged_at.is_some() as usize;
    }
    assert!(
        diverged > 0 && diverged < runs.len(),
        "want a mix of diverged points, got {diverged}"
    );
}

fn round_trip_f64_zstd_and_f32_lz4() {
    round_trip(&mut CpuEngine::<f64>::new(), Compression::Zstd);
    round_trip(&mut CpuEngine::<f32>::new(), Compression::Lz4);
}

fn round_trip_gpu_uncompressed() {
    let Some(mut g) = common::gpu("round_trip_gpu_uncompressed") else {
        return;
    };
    round_trip(g.as_mut().unwrap(), Compression::None);
}

use common::rotorsweep;

fn overhead_is_small_and_info_reports_it() {
    // No diverged points here: their `missing` entries are the only per-point overhead.
    let mut plan = plan();
    plan.axes[1] = "k=0:5:32".parse().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let _lock = prepare_out_dir(dir.path(), false, "test", &[]).unwrap();
    let opts = ScanOptions {
        mcap: Some(Compression::None),
        ..Default::default()
    };
    let ScanOutcome::Finished(rep) =
        run_scan(&plan, &mut CpuEngine::<f32>::new(), dir.path(), &opts).unwrap()
    else {
        panic!("interrupted")
    };
    let m = rep.mcap.unwrap();
    let per_hit = m.hit_payload_bytes as f64 / m.hits as f64;
    assert!(per_hit <= 32.0 * 1.10, "{per_hit} B/hit for 32 B of state");
    let o = rotorsweep(&["info", dir.path().join("hits.mcap").to_str().unwrap()]);
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{s}");
    assert!(s.contains(&format!("hits:        {} in", m.hits)), "{s}");
    assert!(s.contains("integrity:   complete"), "{s}");
    assert!(s.contains("rotorsweep/msg/HitBatch32"), "{s}");
}

fn corruption_and_truncation_are_detected_and_recovered() {
    let plan = plan();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("scan");
    scan(&mut CpuEngine::<f64>::new(), &plan, &out, Compression::Zstd);
    let good = std::fs::read(out.join("hits.mcap")).unwrap();

    // A flipped byte in the middle of the data.
    let mut bad = good.clone();
    let mid = bad.len() / 2;
    bad[mid] ^= 0x40;
    let flipped = dir.path().join("flipped.mcap");
    std::fs::write(&flipped, &bad).unwrap();
    let o = rotorsweep(&["info", flipped.to_str().unwrap()]);
    assert!(!o.status.success(), "flipped byte not detected");
    assert!(String::from_utf8_lossy(&o.stdout).contains("DAMAGED"));

    // Truncated at 70%: detected, and --recover salvages the complete chunks.
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &good[..good.len() * 7 / 10]).unwrap();
    let o = rotorsweep(&["info", cut.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("truncated"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let rec = dir.path().join("recovered.mcap");
    let o = rotorsweep(&[
        "info",
        cut.to_str().unwrap(),
        "--recover",
        rec.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = rotorsweep(&["info", rec.to_str().unwrap()]);
    let report = String::from_utf8_lossy(&o.stdout);
    // Valid, but a part: info says how much and does not call it complete.
    assert_eq!(o.status.code(), Some(1), "{report}");
    assert!(
        report.contains("INCOMPLETE: 128 of 512 points") && report.contains("CRCs"),
        "recovered file: {report}"
    );
    // Salvage never overwrites: not the input, not an existing file without --force.
    for to in [cut.to_str().unwrap(), rec.to_str().unwrap()] {
        let o = rotorsweep(&["info", cut.to_str().unwrap(), "--recover", to]);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let o = rotorsweep(&[
        "info",
        cut.to_str().unwrap(),
        "--recover",
        rec.to_str().unwrap(),
        "--force",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let not_mcap = dir.path().join("summary.txt");
    std::fs::write(&not_mcap, "point,omega\n").unwrap();
    let o = rotorsweep(&["info", not_mcap.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not an MCAP file"));
    // The recovered hits are exactly the original's first points.
    let full = stored(&out.join("hits.mcap"));
    let part = stored(&rec);
    assert!(
        !part.is_empty() && part.len() < full.len(),
        "{} of {}",
        part.len(),
        full.len()
    );
    for (i, h) in &part {
        assert_eq!(h, &full[i], "point {i}");
    }

    // Reclassifying the recovered file writes the complete batches only, marked incomplete.
    let rc = dir.path().join("rc");
    let o = rotorsweep(&[
        "reclassify",
        rec.to_str().unwrap(),
        "--out",
        rc.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(rc.join("summary.incomplete.csv").exists() && !rc.join("summary.csv").exists());
}

fn reclassify_reproduces_summary_and_honours_new_tolerance() {
    let plan = plan();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("scan");
    scan(&mut CpuEngine::<f64>::new(), &plan, &out, Compression::Zstd);
    let f = out.join("hits.mcap");
    let same = dir.path().join("same");
    let o = rotorsweep(&[
        "reclassify",
        f.to_str().unwrap(),
        "--out",
        same.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read(out.join("summary.csv")).unwrap(),
        std::fs::read(same.join("summary.csv")).unwrap()
    );
    // A looser tolerance can only merge periods: no point gets a longer period.
    let loose = dir.path().join("loose");
    let o = rotorsweep(&[
        "reclassify",
        f.to_str().unwrap(),
        "--tol",
        "0.05",
        "--out",
        loose.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let a = rotorsweep::sink::csv::read_summary_periods(&same.join("summary.csv")).unwrap();
    let b = rotorsweep::sink::csv::read_summary_periods(&loose.join("summary.csv")).unwrap();
    assert_eq!(a.len(), b.len());
    let mut changed = 0;
    for ((_, pa), (_, pb)) in a.iter().zip(&b) {
        if *pa > 0 {
            assert!(*pb > 0 && pb <= pa, "{pa} -> {pb}");
        }
        changed += (pa != pb) as usize;
    }
    assert!(changed > 0, "a 500x looser tolerance changed nothing");
}

fn python_loader_reads_the_file() {
    // docs/python/load_hits.py, as documented, against a file written here.
    for precision_f32 in [false, true] {
        let dir = tempfile::tempdir().unwrap();
        let plan = plan();
        if precision_f32 {
            scan(
                &mut CpuEngine::<f32>::new(),
                &plan,
                dir.path(),
                Compression::Zstd,
            );
        } else {
            scan(
                &mut CpuEngine::<f64>::new(),
                &plan,
                dir.path(),
                Compression::Zstd,
            );
        }
        let o = Command::new("python3")
            .arg(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/docs/python/load_hits.py"
            ))
            .arg(dir.path())
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(String::from_utf8_lossy(&o.stdout).starts_with("ok: "));
    }
}

fn main() -> std::process::ExitCode {
    use common::harness::Need;
    common::harness::main(harness_tests![
        Need::Nothing => [
            round_trip_f64_zstd_and_f32_lz4,
            overhead_is_small_and_info_reports_it,
            corruption_and_truncation_are_detected_and_recovered,
            reclassify_reproduces_summary_and_honours_new_tolerance,
        ],
        Need::Gpu => [
            round_trip_gpu_uncompressed,
        ],
        Need::Python("mcap, mcap_ros2, numpy", "mcap mcap-ros2-support numpy") => [
            python_loader_reads_the_file,
        ],
    ])
}
