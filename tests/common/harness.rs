//! The harness of the test binaries whose tests need something beyond the build (a GPU
//! adapter, a browser, Python modules, strace, the Vulkan loader): libtest-mimic, so that a
//! test that cannot run is reported as ignored in the summary with its reason, never as `ok`.
//! With the need's `ROTORSWEEP_REQUIRE_*` variable set (CI sets them all) a missing need is
//! a failure instead.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, ExitCode};

use libtest_mimic::{Arguments, Failed, Trial};

/// What a test needs to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Need {
    /// Nothing beyond the build.
    Nothing,
    /// A wgpu adapter (lavapipe: `mesa-vulkan-drivers`).
    Gpu,
    /// The Vulkan loader, seen through its own log.
    VulkanLoader,
    /// Chromium, node and puppeteer-core (`tests/browser`).
    Browser,
    /// python3 importing these modules (comma-separated), with the pip packages to install.
    Python(&'static str, &'static str),
    /// strace.
    Strace,
}

impl Need {
    /// The variable that turns a missing need into a failure.
    fn require_var(self) -> &'static str {
        match self {
            Need::Nothing => "",
            Need::Gpu | Need::VulkanLoader => "ROTORSWEEP_REQUIRE_GPU",
            Need::Browser => "ROTORSWEEP_REQUIRE_BROWSER",
            Need::Python(..) => "ROTORSWEEP_REQUIRE_PYTHON",
            Need::Strace => "ROTORSWEEP_REQUIRE_STRACE",
        }
    }

    /// Why it cannot run here, with how to install what is missing; `None` when it can.
    fn missing(self) -> Option<String> {
        let runs = |cmd: &str, args: &[&str]| {
            Command::new(cmd)
                .args(args)
                .output()
                .is_ok_and(|o| o.status.success())
        };
        match self {
            Need::Nothing => None,
            Need::Gpu => super::gpu_missing().map(|e| {
                format!("no GPU adapter ({e}; apt-get install mesa-vulkan-drivers for the software one)")
            }),
            Need::VulkanLoader => {
                let o = Command::new(super::BIN)
                    .arg("adapters")
                    .env("VK_LOADER_DEBUG", "info")
                    .output();
                let logged = o.is_ok_and(|o| String::from_utf8_lossy(&o.stderr).contains("Vulkan Loader"));
                (!logged).then(|| "no Vulkan loader logs a lookup (apt-get install libvulkan1)".into())
            }
            Need::Browser => browser_missing(),
            Need::Python(modules, pip) => {
                let import = format!("import {modules}");
                (!runs("python3", &["-c", &import]))
                    .then(|| format!("python3 cannot import {modules} (pip install {pip})"))
            }
            Need::Strace => {
                (!runs("strace", &["-V"])).then(|| "no strace (apt-get install strace)".into())
            }
        }
    }
}

/// Chromium (`CHROMIUM` or /usr/bin/chromium), node and puppeteer-core, or what is missing.
fn browser_missing() -> Option<String> {
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    let browser = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/browser"));
    let node = Command::new("node").arg("--version").output();
    if !Path::new(&chromium).exists() {
        Some(format!(
            "no browser at {chromium} (apt-get install chromium)"
        ))
    } else if !node.is_ok_and(|o| o.status.success()) {
        Some("no node (apt-get install nodejs)".to_string())
    } else if !browser.join("node_modules/puppeteer-core").exists() {
        Some("no puppeteer-core (npm ci in tests/browser)".to_string())
    } else {
        None
    }
}

/// One test of a binary: its name, what it needs, and its body (which panics to fail).
pub struct Test {
    pub name: &'static str,
    pub needs: Need,
    pub run: fn(),
}

/// Run `tests` as libtest does (filters, `--list`, `--test-threads`, `--ignored`): a test
/// whose need is missing is ignored with the reason on stderr, or fails where its need is
/// required.
pub fn main(tests: Vec<Test>) -> ExitCode {
    let args = Arguments::from_args();
    let mut checked: BTreeMap<Need, Option<String>> = BTreeMap::new();
    let mut skipped: BTreeMap<String, Vec<&str>> = BTreeMap::new();
    let mut trials = Vec::new();
    for t in tests {
        let wanted = args.filter.as_deref().is_none_or(|f| match args.exact {
            true => t.name == f,
            false => t.name.contains(f),
        });
        // Only a test that is to run pays for finding out whether it can.
        let missing = match wanted && !args.list {
            true => checked
                .entry(t.needs)
                .or_insert_with(|| t.needs.missing())
                .clone(),
            false => None,
        };
        let required = std::env::var(t.needs.require_var()).as_deref() == Ok("1");
        if let (Some(why), false) = (&missing, required) {
            skipped.entry(why.clone()).or_default().push(t.name);
        }
        trials.push(trial(t, missing, required));
    }
    for (why, names) in &skipped {
        eprintln!(
            "SKIPPED {} test{} ({}): {why}",
            names.len(),
            if names.len() == 1 { "" } else { "s" },
            names.join(", ")
        );
    }
    libtest_mimic::run(&args, trials).exit_code()
}

/// The trial of `t`, whose need is `missing` (why) or met (`None`): ignored where it is
/// missing, failed where it is also `required`.
fn trial(t: Test, missing: Option<String>, required: bool) -> Trial {
    let run = t.run;
    let Some(why) = missing else {
        return Trial::test(t.name, move || {
            run();
            Ok(())
        });
    };
    let var = t.needs.require_var();
    match required {
        true => {
            let msg = format!("{var}=1 but {why}");
            Trial::test(t.name, move || Err(Failed::from(msg)))
        }
        false => {
            let msg = format!("cannot run here: {why} (set {var}=1 to make this a failure)");
            Trial::test(t.name, move || Err(Failed::from(msg))).with_ignored_flag(true)
        }
    }
}

/// The tests of a binary by need: `harness_tests![Need::Gpu => [a, b], Need::Nothing => [c]]`
/// is the [`Test`] list, each named as its function.
#[macro_export]
macro_rules! harness_tests {
    ($($need:expr => [$($f:ident),* $(,)?]),* $(,)?) => {
        vec![$($($crate::common::harness::Test {
            name: stringify!($f),
            needs: $need,
            run: $f,
        }),*),*]
    };
}
