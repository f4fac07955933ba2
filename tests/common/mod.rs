//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::sync::{Mutex, MutexGuard, OnceLock};

use rotorsweep::engine::gpu::GpuEngine;
use rotorsweep::plan::Plan;

pub mod floquet_cases;
pub mod harness;

/// One GPU engine for the whole test binary, behind a lock: lavapipe shares the two cores
/// with the test threads, and one device keeps its buffers warm across tests. Beside it,
/// why none opened.
type SharedGpu = (Mutex<Option<GpuEngine>>, Option<String>);
static GPU: OnceLock<SharedGpu> = OnceLock::new();

fn gpu_cell() -> &'static SharedGpu {
    GPU.get_or_init(|| {
        quiet_mesa();
        match GpuEngine::open(None) {
            Ok(e) => {
                eprintln!("GPU tests use adapter {}", e.adapter().label());
                (Mutex::new(Some(e)), None)
            }
            Err(e) => (Mutex::new(None), Some(e.to_string())),
        }
    })
}

/// Why no GPU adapter opened, or `None` when one did ([`harness::Need::Gpu`]).
pub fn gpu_missing() -> Option<String> {
    gpu_cell().1.clone()
}

/// The shared GPU engine. The tests that call it run under [`harness`] with
/// [`harness::Need::Gpu`], which ignores them (or, with `ROTORSWEEP_REQUIRE_GPU=1`, fails
/// them) where no adapter exists, so here a missing adapter is a failure.
pub fn gpu(test: &str) -> Option<MutexGuard<'static, Option<GpuEngine>>> {
    let (engine, missing) = gpu_cell();
    if let Some(e) = missing {
        panic!("{test}: no GPU adapter ({e})");
    }
    Some(engine.lock().unwrap_or_else(|e| e.into_inner()))
}

/// Mesa complains on stderr without `XDG_RUNTIME_DIR`; the binary gives itself a private one
/// (`main.rs`), and the in-process GPU tests do the same here.
fn quiet_mesa() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        let dir = std::env::temp_dir().join(format!("rotorsweep-tests-{}", std::process::id()));
        if std::fs::create_dir_all(&dir).is_ok() {
            use std::os::unix::fs::PermissionsExt;
            let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
            // SAFETY: set once, while the first GPU test opens the device; no test reads it.
            unsafe { std::env::set_var("XDG_RUNTIME_DIR", &dir) };
        }
    }
}

/// Largest max-norm difference of the position parts of two hit sequences of equal length.
pub fn max_position_diff(a: &[[f64; 8]], b: &[[f64; 8]]) -> f64 {
    assert_eq!(a.len(), b.len(), "hit counts differ");
    a.iter()
        .zip(b)
        .map(|(x, y)| rotorsweep::section::position_distance(x, y))
        .fold(0.0, f64::max)
}

/// A plan small enough to scan in a second, with every output a reader checks: 6 x 2
/// points in 3 tiles, hits recorded (the adversarial, harm and fuzz fixtures).
pub const SMALL_PLAN: &[&str] = &[
    "--axis",
    "k=0:2:6",
    "--axis",
    "mu=0.1:0.2:2",
    "--set",
    "omega=0.9",
    "--transient",
    "30",
    "--record",
    "8",
    "--max-period",
    "4",
    "--engine",
    "cpu",
    "--tile",
    "4",
    "--quiet",
    "--no-plots",
];

/// The `rotorsweep` binary under test.
pub const BIN: &str = env!("CARGO_BIN_EXE_rotorsweep");

/// Run the binary with `args` and return its output, whatever its exit code.
pub fn rotorsweep(args: &[&str]) -> std::process::Output {
    std::process::Command::new(BIN)
        .args(args)
        .output()
        .expect("run rotorsweep")
}

/// Run the binary with `args`; it must succeed.
pub fn rotorsweep_ok(args: &[&str]) -> std::process::Output {
    let o = rotorsweep(args);
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// Every hit of a hits file, bit for bit, by (point, period); the file must be undamaged.
pub fn stored_hits(path: &std::path::Path) -> std::collections::BTreeMap<(u64, u32), Vec<u64>> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut m = std::collections::BTreeMap::new();
    let fs = rotorsweep::jobs::hits::read_batches(
        &bytes,
        |b| {
            for (i, s) in b.hits() {
                m.insert((i, b.period), s.iter().map(|x| x.to_bits()).collect());
            }
            Ok(())
        },
        |_, _| Ok(()),
    );
    assert!(fs.error.is_none(), "{}: {:?}", path.display(), fs.error);
    m
}

/// Unbalance 0.05 .. 0.5 in 10 points at Omega 1 without a catcher bearing: the large ones
/// reach a magnet pole (diverge), the small ones do not.
pub fn diverging_plan(transient: u32, record: u32) -> Plan {
    let mut plan = Plan::new(vec!["u=0.05:0.5:10".parse().unwrap()]);
    plan.params = rotorsweep::model::Params {
        omega: 1.0,
        mu: 0.0,
        k: 0.0,
        ..rotorsweep::model::Params::SEED
    };
    plan.numerics.transient = transient;
    plan.numerics.record = record;
    plan
}

/// A fresh-start map over two axes (`NAME=LO:HI:COUNT` each), seed parameters, with
/// `transient`, `record` and `max_period`.
pub fn grid_plan(axes: [&str; 2], (transient, record, max_period): (u32, u32, u32)) -> Plan {
    let mut plan = Plan::new(axes.iter().map(|a| a.parse().unwrap()).collect());
    plan.numerics.transient = transient;
    plan.numerics.record = record;
    plan.numerics.max_period = max_period;
    plan
}

/// A `scan` command line: the axes, sets and flags a test varies over the tests' usual small
/// numerics (`--transient 150 --record 48 --engine cpu --quiet`, each replaced where the
/// test gives its own), so a test states only what its scan is about.
#[derive(Debug, Clone)]
pub struct Scan {
    flags: Vec<(String, Option<String>)>,
}

impl Scan {
    /// A scan over these axes (`NAME=START:STOP:COUNT`).
    pub fn over(axes: &[&str]) -> Scan {
        let mut s = Scan { flags: Vec::new() };
        for a in axes {
            s = s.add("--axis", a);
        }
        s
    }

    /// With `--set` for each `NAME=VALUE`.
    pub fn set(mut self, sets: &[&str]) -> Scan {
        for v in sets {
            self = self.add("--set", v);
        }
        self
    }

    /// With `flag value` (replacing an earlier value of the same flag, except for the flags
    /// that repeat: `--axis`, `--set`, `--range`, `--start-range`).
    pub fn with(mut self, flag: &str, value: &str) -> Scan {
        if !matches!(flag, "--axis" | "--set" | "--range" | "--start-range") {
            self.flags.retain(|(f, _)| f != flag);
        }
        self.add(flag, value)
    }

    /// With a switch (`--continuation`, `--lyapunov`, ...).
    pub fn switch(mut self, flag: &str) -> Scan {
        self.flags.push((flag.to_string(), None));
        self
    }

    /// `--transient` and `--record`.
    pub fn periods(self, transient: u32, record: u32) -> Scan {
        self.with("--transient", &transient.to_string())
            .with("--record", &record.to_string())
    }

    fn add(mut self, flag: &str, value: &str) -> Scan {
        self.flags.push((flag.to_string(), Some(value.to_string())));
        self
    }

    /// The command line writing into `out`.
    pub fn args(&self, out: &std::path::Path) -> Vec<String> {
        let mut v = vec!["scan".to_string()];
        let given = |f: &str| self.flags.iter().any(|(g, _)| g == f);
        for (flag, value) in [
            ("--transient", "150"),
            ("--record", "48"),
            ("--engine", "cpu"),
        ] {
            if !given(flag) {
                v.extend([flag.to_string(), value.to_string()]);
            }
        }
        for (flag, value) in &self.flags {
            v.push(flag.clone());
            v.extend(value.clone());
        }
        v.extend(["--quiet".into(), "--out".into(), out.display().to_string()]);
        v
    }

    /// Run it into `out`; it must succeed.
    pub fn run(&self, out: &std::path::Path) -> std::process::Output {
        let args = self.args(out);
        rotorsweep_ok(&args.iter().map(String::as_str).collect::<Vec<_>>())
    }
}

/// The rows of a CSV file (a `summary.csv`), each as column -> text.
pub fn csv_rows(path: &std::path::Path) -> Vec<std::collections::BTreeMap<String, String>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    r.records()
        .map(|rec| {
            h.iter()
                .cloned()
                .zip(rec.unwrap().iter().map(String::from))
                .collect()
        })
        .collect()
}
