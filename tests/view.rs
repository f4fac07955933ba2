//! `rotorsweep view` in a real browser: Debian's chromium, headless, driven through the
//! DevTools protocol by `tests/browser/view_check.mjs` (puppeteer-core). The page's hover
//! readout is checked against summary.csv, its click panel against hits.mcap, and the
//! command it prints for a zoomed region is run and must scan that region. Screenshots are
//! kept under `target/tmp/view-screens/` (test artefacts).
//!
//! Needs node, `npm ci` in tests/browser and /usr/bin/chromium (or `CHROMIUM`); without
//! them the tests are reported ignored, with the reason (`common::harness`), and
//! `ROTORSWEEP_REQUIRE_BROWSER=1` (CI) makes that a failure.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

mod common;
use common::Scan;

const BROWSER_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/browser");

/// The page driver; the harness runs these tests only where chromium, node and
/// puppeteer-core are there ([`common::harness::Need::Browser`]).
fn browser(_test: &str) -> Option<PathBuf> {
    Some(Path::new(BROWSER_DIR).join("view_check.mjs"))
}

/// Drive `page` with `plan` (hover cells, click cell, zoom cell); what the page showed.
fn drive(driver: &Path, page: &Path, shots: &Path, plan: serde_json::Value) -> serde_json::Value {
    let o = std::process::Command::new("node")
        .arg(driver)
        .arg(page)
        .arg(shots)
        .arg(plan.to_string())
        .current_dir(BROWSER_DIR)
        .output()
        .expect("node runs");
    assert!(
        o.status.success(),
        "view_check.mjs: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let out: serde_json::Value = serde_json::from_slice(&o.stdout).expect("driver prints JSON");
    assert_eq!(out["errors"], serde_json::json!([]), "page errors");
    assert_eq!(
        out["requests"],
        serde_json::json!([]),
        "the page reached out"
    );
    out
}

/// summary.csv as rows of column -> text.
fn summary(dir: &Path) -> Vec<BTreeMap<String, String>> {
    common::csv_rows(&dir.join("summary.csv"))
}

/// A summary.parquet's rows, each cell as text.
fn summary_parquet(path: &Path) -> Vec<BTreeMap<String, String>> {
    use parquet::file::reader::{FileReader, SerializedFileReader};
    let r = SerializedFileReader::new(std::fs::File::open(path).unwrap()).unwrap();
    r.get_row_iter(None)
        .unwrap()
        .map(|row| {
            row.unwrap()
                .get_column_iter()
                .map(|(name, v)| (name.clone(), v.to_string()))
                .collect()
        })
        .collect()
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs() + 1e-7
}

/// The first recorded hit (x_J, y_J) of each point, from hits.mcap.
fn first_hits(dir: &Path) -> BTreeMap<u64, (f64, f64)> {
    let mut first = BTreeMap::new();
    for ((p, _), s) in common::stored_hits(&dir.join("hits.mcap")) {
        first
            .entry(p)
            .or_insert((f64::from_bits(s[2]), f64::from_bits(s[3])));
    }
    first
}

fn screens(test: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("view-screens")
        .join(test)
}

/// The `--axis NAME=LO:HI:N` of a command: (LO, HI, N).
fn axis_of(command: &str, name: &str) -> (f64, f64, u32) {
    let prefix = format!("{name}=");
    let text = command
        .split(" --axis ")
        .skip(1)
        .find_map(|a| a.split(' ').next().and_then(|a| a.strip_prefix(&prefix)))
        .unwrap_or_else(|| panic!("no --axis {name} in {command}"));
    let v: Vec<&str> = text.split(':').collect();
    (
        v[0].parse().unwrap(),
        v[1].parse().unwrap(),
        v[2].parse().unwrap(),
    )
}

/// Run a printed `rotorsweep scan ...` command with its `--out` replaced by `out`.
fn run_printed(command: &str, out: &Path) {
    let mut args: Vec<String> = command
        .strip_prefix("rotorsweep ")
        .expect("a rotorsweep command")
        .split(' ')
        .map(String::from)
        .collect();
    let o = args.iter().position(|a| a == "--out").expect("--out");
    args[o + 1] = out.display().to_string();
    args.push("--quiet".into());
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    common::rotorsweep_ok(&refs);
}

fn view_of_a_map_reads_like_its_files_in_a_real_browser() {
    let Some(driver) = browser("view_of_a_map_reads_like_its_files_in_a_real_browser") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("m");
    let d = dir.to_str().unwrap();
    Scan::over(&["omega=0.3:3:24", "k=0:5:20"])
        .switch("--lyapunov")
        .run(&dir);
    common::rotorsweep_ok(&["view", d]);
    let html = std::fs::read_to_string(dir.join("view.html")).unwrap();
    assert!(!html.contains("src=\"http") && !html.contains("href=\"http"));
    let rows = summary(&dir);
    // Cells of every class in the map, and two corners.
    let mut cells: BTreeMap<String, u64> = BTreeMap::new();
    for (p, r) in rows.iter().enumerate() {
        cells.entry(r["period"].clone()).or_insert(p as u64);
    }
    let mut points: Vec<u64> = cells.values().copied().collect();
    points.extend([0, 24 * 20 - 1]);
    assert!(cells.len() >= 4, "want several classes: {cells:?}");
    let ij = |p: u64| serde_json::json!([p % 24, p / 24]);
    let clicked = rows.iter().position(|r| r["period"] == "0").unwrap() as u64;
    let zoom_at = 7 * 24 + 12;
    let plan = serde_json::json!({
        "hover": points.iter().map(|&p| ij(p)).collect::<Vec<_>>(),
        "click": ij(clicked),
        "zoom": ij(zoom_at),
    });
    let shots = screens("map");
    let out = drive(&driver, &dir.join("view.html"), &shots, plan);
    for (h, &p) in out["hover"].as_array().unwrap().iter().zip(&points) {
        let r = &rows[p as usize];
        assert_eq!(h["point"], p, "{h}");
        assert_eq!(h["period"].to_string(), r["period"], "point {p}: {h}");
        let shown = |k: &str| h["rows"][k].as_str().unwrap().parse::<f64>().unwrap();
        assert!(close(shown("Ω"), r["omega"].parse().unwrap(), 1e-5), "{h}");
        assert!(close(shown("K"), r["k"].parse().unwrap(), 1e-5), "{h}");
        assert!(
            close(shown("λ₁"), r["lyapunov"].parse().unwrap(), 1e-5),
            "{h}"
        );
        // The orbit metrics, every one, as summary.csv has them (f32 in the page).
        for m in rotorsweep::engine::metrics::METRIC_NAMES {
            let want: f64 = r[m].parse().unwrap();
            assert!(close(shown(m), want, 1e-5), "{m}: {h}");
        }
    }
    // The click panel: the first 32 of 48 hits, the first one as hits.mcap has it.
    let c = &out["click"];
    assert_eq!(
        (c["point"].as_u64(), c["count"].as_u64()),
        (Some(clicked), Some(32)),
        "{c}"
    );
    assert!(
        c["head"].as_str().unwrap().contains("first 32 of 48"),
        "{c}"
    );
    let line0 = c["list"].as_str().unwrap().lines().next().unwrap();
    let xy: Vec<f64> = line0[3..].split(", ").map(|v| v.parse().unwrap()).collect();
    let (x, y) = first_hits(&dir)[&clicked];
    assert!(
        close(xy[0], x, 1e-6) && close(xy[1], y, 1e-6),
        "{line0} vs {x}, {y}"
    );
    // Zoomed in around a cell: a smaller region holding it, which the printed command scans.
    let cmd = out["zoom"]["command"].as_str().unwrap();
    let (o0, o1, no) = axis_of(cmd, "omega");
    let (k0, k1, nk) = axis_of(cmd, "k");
    let (zo, zk): (f64, f64) = (
        rows[zoom_at as usize]["omega"].parse().unwrap(),
        rows[zoom_at as usize]["k"].parse().unwrap(),
    );
    assert!(o0 <= zo && zo <= o1 && k0 <= zk && zk <= k1, "{cmd}");
    assert!(no < 24 && nk < 20 && no > 1 && nk > 1, "{cmd}");
    for flag in [
        "--lyapunov",
        "--engine cpu",
        "--transient 150",
        "--record 48",
    ] {
        assert!(cmd.contains(flag), "{flag} missing: {cmd}");
    }
    let rescan = tmp.path().join("zoom");
    run_printed(cmd, &rescan);
    let again = summary(&rescan);
    assert_eq!(again.len() as u32, no * nk);
    let first: f64 = again[0]["omega"].parse().unwrap();
    assert!(close(first, o0, 1e-12), "{first} vs {o0}");
    for shot in [
        "view.png",
        "view-click.png",
        "view-zoom.png",
        "view-lyapunov.png",
        "view-whirl_ratio.png",
        "view-coil_current_min.png",
    ] {
        assert!(shots.join(shot).exists(), "{shot}");
    }
}

fn view_of_a_continuation_sweep_draws_the_diagram_in_a_real_browser() {
    let test = "view_of_a_continuation_sweep_draws_the_diagram_in_a_real_browser";
    let Some(driver) = browser(test) else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("b");
    let d = dir.to_str().unwrap();
    Scan::over(&["k=0:5:30"])
        .set(&["omega=0.75"])
        .switch("--continuation")
        .switch("--floquet")
        .periods(150, 20)
        .with("--max-period", "8")
        .run(&dir);
    common::rotorsweep_ok(&["view", d]);
    let rows = summary(&dir);
    let plan = serde_json::json!({ "hover": [[3, 0], [17, 0]], "click": [17, 0], "zoom": [10, 0] });
    let out = drive(&driver, &dir.join("view.html"), &screens("sweep"), plan);
    // Every located bifurcation is marked, and the toggle hides them.
    let found = std::fs::read_to_string(dir.join("bifurcations.csv")).unwrap();
    let n = found.lines().count() - 1;
    assert!(n > 0, "{found}");
    assert_eq!(
        out["marks"],
        serde_json::json!({ "on": n, "off": 0 }),
        "{found}"
    );
    for (h, p) in out["hover"].as_array().unwrap().iter().zip([3usize, 17]) {
        assert_eq!(h["point"], p);
        assert_eq!(h["period"].to_string(), rows[p]["period"]);
    }
    assert_eq!(out["click"]["count"], 20);
    let cmd = out["zoom"]["command"].as_str().unwrap();
    // omega = 0.75 is the seed value, so no --set is needed for it.
    assert!(
        cmd.contains("--continuation") && cmd.contains("--max-period 8"),
        "{cmd}"
    );
    let (k0, k1, n) = axis_of(cmd, "k");
    assert!(k0 > 0.0 && k1 < 5.0 && n < 30, "{cmd}");
    run_printed(cmd, &tmp.path().join("zoom"));
}

/// A both-way K 3.6 .. 4 sweep: the page shows both directions (hits of each, a strip
/// each, the backward class in the readout), and its sweep toggle shows one at a time.
fn view_of_a_both_way_sweep_shows_both_directions_in_a_real_browser() {
    let test = "view_of_a_both_way_sweep_shows_both_directions_in_a_real_browser";
    let Some(driver) = browser(test) else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("both");
    Scan::over(&["k=3.6:4:17"])
        .set(&["omega=0.75", "mu=0.2"])
        .with("--continuation", "both")
        .periods(200, 40)
        .run(&dir);
    common::rotorsweep_ok(&["view", dir.to_str().unwrap()]);
    let rows = summary(&dir);
    let plan = serde_json::json!({ "hover": [[2, 0], [9, 0]] });
    let out = drive(&driver, &dir.join("view.html"), &screens("both"), plan);
    for (h, p) in out["hover"].as_array().unwrap().iter().zip([2usize, 9]) {
        // summary.csv: a point's forward row, then its backward one.
        let (f, b) = (&rows[2 * p], &rows[2 * p + 1]);
        assert_eq!(h["period"].to_string(), f["period"]);
        let label = |r: &BTreeMap<String, String>| match r["period"].parse::<i32>().unwrap() {
            c if c > 0 => format!("P{c}"),
            0 => "non-synchronous".to_string(),
            _ => "diverged".to_string(),
        };
        assert_eq!(h["rows"]["backward"], label(b), "{h}");
    }
    let s = &out["sweeps"];
    let n = |k: &str, d: &str| s[k][d].as_u64().unwrap_or(0);
    assert!(n("both", "forward") > 0 && n("both", "backward") > 0, "{s}");
    assert_eq!(n("initial", "backward"), n("both", "backward"), "{s}");
    assert!(
        n("forward", "forward") > 0 && n("forward", "backward") == 0,
        "{s}"
    );
    assert!(
        n("backward", "backward") > 0 && n("backward", "forward") == 0,
        "{s}"
    );
}

/// The committed 256 x 256 map of `results/map-omega-k` (scanned with --no-hits): its
/// committed page opens, every hovered cell reads as its summary says (`summary.parquet`: git
/// keeps only the parquet twin of this study's table), the click panel says there are no
/// hits, and the zoomed command covers the zoomed cell.
fn view_of_the_results_map_omega_k_in_a_real_browser() {
    let test = "view_of_the_results_map_omega_k_in_a_real_browser";
    let Some(driver) = browser(test) else {
        return;
    };
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("results/map-omega-k");
    let rows = summary_parquet(&dir.join("summary.parquet"));
    assert_eq!(rows.len(), 256 * 256);
    let mut cells: BTreeMap<String, u64> = BTreeMap::new();
    for (p, r) in rows.iter().enumerate() {
        cells.entry(r["period"].clone()).or_insert(p as u64);
    }
    let mut points: Vec<u64> = cells.values().copied().take(12).collect();
    points.extend([0, 255, 256 * 255, 256 * 256 - 1, 128 * 256 + 77]);
    let ij = |p: u64| serde_json::json!([p % 256, p / 256]);
    let zoom_at = 128 * 256 + 77;
    let plan = serde_json::json!({
        "hover": points.iter().map(|&p| ij(p)).collect::<Vec<_>>(),
        "click": ij(zoom_at),
        "zoom": ij(zoom_at),
    });
    let out = drive(
        &driver,
        &dir.join("view.html"),
        &screens("map-omega-k"),
        plan,
    );
    eprintln!("results/map-omega-k view ready in {} ms", out["ready_ms"]);
    for (h, &p) in out["hover"].as_array().unwrap().iter().zip(&points) {
        assert_eq!(h["point"], p, "{h}");
        assert_eq!(h["period"].to_string(), rows[p as usize]["period"], "{h}");
        let omega: f64 = h["rows"]["Ω"].as_str().unwrap().parse().unwrap();
        assert!(close(
            omega,
            rows[p as usize]["omega"].parse().unwrap(),
            1e-5
        ));
    }
    assert_eq!(out["click"]["count"], 0);
    assert!(out["click"]["head"].as_str().unwrap().contains("--no-hits"));
    let cmd = out["zoom"]["command"].as_str().unwrap();
    let (o0, o1, n) = axis_of(cmd, "omega");
    let zo: f64 = rows[zoom_at as usize]["omega"].parse().unwrap();
    assert!(o0 <= zo && zo <= o1 && n > 1 && n < 256, "{cmd}");
    // mu = 0.2 is the seed value: no --set for it.
    assert!(
        cmd.contains("--engine gpu") && !cmd.contains("--set"),
        "{cmd}"
    );
}

/// Hostile data cannot script the page or the shell: a directory name with `<!--`, a tag
/// and a command substitution, an engine string edited into `scan.json` (in a directory
/// without file records, as older versions wrote), a listed axis, and an output directory
/// typed into the page. No element is injected, no script runs, and the printed rescan
/// command, read back by bash, runs nothing and names the listed values as a list.
fn hostile_names_inject_nothing_in_a_real_browser() {
    let Some(driver) = browser("hostile_names_inject_nothing_in_a_real_browser") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp
        .path()
        .join("v<!--<script>window.PWNED=1<img src=x onerror=window.PWNED=2>'$(touch PWNED)");
    let d = dir.to_str().unwrap();
    Scan::over(&["k=0,1,3", "mu=0.1:0.3:3"])
        .set(&["omega=0.9"])
        .periods(20, 8)
        .with("--max-period", "4")
        .run(&dir);
    let man = dir.join("manifest.json");
    let mut m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&man).unwrap()).unwrap();
    m.as_object_mut().unwrap().remove("files");
    std::fs::write(&man, m.to_string()).unwrap();
    let sj = dir.join("scan.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&sj).unwrap()).unwrap();
    v["engine"]["name"] = "cpu $(touch PWNED)<img src=x onerror=window.PWNED=3>".into();
    std::fs::write(&sj, v.to_string()).unwrap();
    common::rotorsweep_ok(&["view", d]);
    let typed = "o'; touch PWNED2; echo '$(touch PWNED3)";
    let out = drive(
        &driver,
        &dir.join("view.html"),
        &screens("hostile"),
        serde_json::json!({ "hover": [[0, 0]], "outdir": typed }),
    );
    let inj = &out["injected"];
    assert_eq!(inj["pwned"], serde_json::Value::Null, "a script ran: {out}");
    assert_eq!(inj["img"], 0, "an element was injected: {out}");
    assert_eq!(inj["scripts"], 2, "{out}");
    assert!(
        inj["title"].as_str().unwrap().contains("<!--<script>"),
        "{out}"
    );
    assert_eq!(out["errors"], serde_json::json!([]), "{out}");
    // bash reads the command back as its words, running nothing.
    let cmd = out["command"].as_str().unwrap();
    let sh = tmp.path().join("sh");
    std::fs::create_dir(&sh).unwrap();
    let o = std::process::Command::new("bash")
        .arg("-c")
        .arg(format!("printf '%s\\n' {cmd}"))
        .current_dir(&sh)
        .output()
        .unwrap();
    let words: Vec<String> = String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    assert_eq!(
        std::fs::read_dir(&sh).unwrap().count(),
        0,
        "the command ran something: {cmd}"
    );
    assert!(!tmp.path().join("PWNED").exists());
    let at = |flag: &str| {
        words
            .iter()
            .position(|w| w == flag)
            .map(|i| words[i + 1].as_str())
    };
    assert_eq!(at("--engine"), Some("auto"), "{words:?}");
    assert_eq!(at("--out"), Some(typed), "{words:?}");
    assert!(
        words.iter().any(|w| w == "k=0,1,3"),
        "the listed axis: {words:?}"
    );
}

fn partial_view_of_a_shard_blanks_the_other_points_in_a_real_browser() {
    let Some(driver) = browser("partial_view_of_a_shard_blanks_the_other_points_in_a_real_browser")
    else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("shards");
    let mut args: Vec<&str> = vec!["scan"];
    args.extend(common::SMALL_PLAN);
    args.extend(["--shard", "1/2", "--out", root.to_str().unwrap()]);
    common::rotorsweep_ok(&args);
    let shard = root.join("shard-0001-of-0002");
    let s = shard.to_str().unwrap();
    let refused = common::rotorsweep(&["view", s]);
    assert_eq!(refused.status.code(), Some(2));
    let o = common::rotorsweep_ok(&["view", s, "--partial"]);
    let label = "partial: 6 of 12 points (points 6-11)";
    assert!(String::from_utf8_lossy(&o.stdout).contains(label));
    // Shard 1 of the 6 x 2 grid holds its second row (mu = 0.2): points 6-11.
    let rows = summary(&shard);
    let out = drive(
        &driver,
        &shard.join("view.html"),
        &screens("partial"),
        serde_json::json!({ "hover": [[0, 0], [5, 0], [0, 1], [5, 1]] }),
    );
    let shown = out["partial"]
        .as_str()
        .expect("the page says it is partial");
    assert!(shown.starts_with(label), "{shown}");
    for (h, point) in out["hover"]
        .as_array()
        .unwrap()
        .iter()
        .zip([0u64, 5, 6, 11])
    {
        assert_eq!(h["point"], point, "{out}");
        let period = h["rows"]["period"].as_str().unwrap();
        match point {
            0..6 => assert_eq!(period, "not in this shard", "{out}"),
            _ => {
                let row = rows
                    .iter()
                    .find(|r| r["point"] == point.to_string())
                    .unwrap();
                assert_eq!(h["period"].to_string(), row["period"], "{out}");
            }
        }
    }
}

fn main() -> std::process::ExitCode {
    use common::harness::Need;
    common::harness::main(harness_tests![
        Need::Browser => [
            view_of_a_map_reads_like_its_files_in_a_real_browser,
            view_of_a_continuation_sweep_draws_the_diagram_in_a_real_browser,
            view_of_a_both_way_sweep_shows_both_directions_in_a_real_browser,
            view_of_the_results_map_omega_k_in_a_real_browser,
            hostile_names_inject_nothing_in_a_real_browser,
            partial_view_of_a_shard_blanks_the_other_points_in_a_real_browser,
        ],
    ])
}
