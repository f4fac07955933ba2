//! Every figure type renders from a small scan: the PNG decodes, has the expected size, is not
//! blank, and the period map's colours are exactly the classes of the summary.

use std::collections::HashMap;
use std::path::Path;

use rotorsweep::sink::figure::Palette;

mod common;
use common::Scan;

/// Run the binary; it must succeed.
fn rotorsweep(args: &[&str]) {
    common::rotorsweep_ok(args);
}

/// (width, height, pixel -> count) of an RGB(A) PNG.
fn decode(path: &Path) -> (u32, u32, HashMap<[u8; 3], u64>) {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size()];
    let info = r.next_frame(&mut buf).unwrap();
    let ch = info.color_type.samples();
    assert!(ch >= 3, "{:?}", info.color_type);
    let mut hist = HashMap::new();
    for px in buf[..info.buffer_size()].chunks_exact(ch) {
        *hist.entry([px[0], px[1], px[2]]).or_insert(0) += 1;
    }
    (info.width, info.height, hist)
}

fn codes(dir: &Path) -> Vec<i32> {
    rotorsweep::sink::csv::read_summary_periods(&dir.join("summary.csv"))
        .unwrap()
        .into_iter()
        .map(|(_, c)| c)
        .collect()
}

#[test]
fn bifurcation_diagram_renders() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("b");
    let o = out.to_str().unwrap();
    Scan::over(&["k=0:5:40"])
        .set(&["omega=0.75"])
        .switch("--continuation")
        .run(&out);
    let (w, h, hist) = decode(&out.join("bifurcation_xj.png"));
    assert_eq!((w, h), (1400, 850));
    let white = hist.get(&[255, 255, 255]).copied().unwrap_or(0);
    assert!(white < (w * h) as u64 * 97 / 100, "the diagram is blank");
    // The class strip shows every class of the summary.
    for c in codes(&out) {
        let color = Palette::default().color(c);
        assert!(
            hist.contains_key(&[color.0, color.1, color.2]),
            "class {c} missing from the strip"
        );
    }
    assert!(out.join("bifurcation_xj.svg").exists());
    // Re-made from the files, with an enlargement and another coordinate.
    rotorsweep(&["plot", o, "--coord", "yd", "--zoom", "1:2.5"]);
    let (w2, _, _) = decode(&out.join("bifurcation_yd_1_2.5.png"));
    assert_eq!(w2, 1400);
}

#[test]
fn period_map_colours_are_the_summary_classes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m");
    Scan::over(&["omega=0.3:3:24", "k=0:5:20"]).run(&out);
    let (w, h, hist) = decode(&out.join("period_map.png"));
    assert!(w > 400 && h > 400);
    let palette = Palette::default();
    let mut per_bucket = vec![0u64; palette.len()];
    for c in codes(&out) {
        per_bucket[palette.bucket(c)] += 1;
    }
    assert!(
        per_bucket.iter().filter(|&&n| n > 0).count() >= 3,
        "want several classes: {per_bucket:?}"
    );
    // Cells are 900 / 24 = 37 -> clamped to 24 px square; the legend's swatch is under 400 px.
    for (k, n) in per_bucket.iter().enumerate() {
        let c = palette.colors()[k];
        let px = hist.get(&[c.0, c.1, c.2]).copied().unwrap_or(0);
        if *n > 0 {
            assert!(
                px >= n * 24 * 24 * 9 / 10,
                "bucket {k}: {n} cells but {px} px"
            );
        } else {
            assert!(px <= 400, "bucket {k}: no cells but {px} px");
        }
    }
}

#[test]
fn period_maps_for_each_slice_of_a_4_axis_scan_named_by_value() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m4");
    Scan::over(&["omega=0.5:2:6", "k=0:4:5", "mu=0:0.4:2", "u=0.05,0.1"])
        .periods(50, 40)
        .run(&out);
    for (mu, u) in [("0", "0.05"), ("0.4", "0.05"), ("0", "0.1"), ("0.4", "0.1")] {
        let (w, _, _) = decode(&out.join(format!("period_map_mu={mu}_u={u}.png")));
        assert!(w > 300);
    }
    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let header: Vec<&str> = summary.lines().next().unwrap().split(',').collect();
    assert!(
        header.contains(&"u") && header.contains(&"mu"),
        "{header:?}"
    );
    assert_eq!(summary.lines().count(), 1 + 6 * 5 * 2 * 2);
}

#[test]
fn inspect_renders_and_writes_the_series() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("i");
    rotorsweep(&[
        "inspect",
        "--set",
        "omega=0.75",
        "--set",
        "k=1.75",
        "--transient",
        "200",
        "--record",
        "64",
        "--timeseries",
        "--out",
        out.to_str().unwrap(),
    ]);
    let (w, h, hist) = decode(&out.join("inspect.png"));
    assert_eq!((w, h), (1400, 104 + 3 * 598));
    assert!(out.join("inspect.svg").exists());
    assert!(hist.len() > 20, "too few colours: blank?");
    let series = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    // 419 steps per period at Omega = 0.75: 64 periods plus the start state, plus the header.
    assert_eq!(series.lines().count(), 64 * 419 + 2);
    assert!(series.starts_with("tau,xd,yd,xj,yj,vxd,vyd,vxj,vyj"));
}

#[test]
fn lyapunov_map_and_curve_render() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("l");
    Scan::over(&["omega=0.6:2.2:8", "k=0:5:6"])
        .switch("--lyapunov")
        .run(&out);
    let lle = rotorsweep::sink::csv::read_summary_column(&out.join("summary.csv"), "lyapunov")
        .unwrap()
        .unwrap();
    let (w, _, hist) = decode(&out.join("lyapunov_map.png"));
    assert!(w > 300);
    let lim = rotorsweep::sink::map::lyapunov_limit(&lle);
    // Every cell's colour is in the picture.
    for l in &lle {
        let c = rotorsweep::sink::map::lyapunov_color(*l, lim);
        assert!(
            hist.contains_key(&[c.0, c.1, c.2]),
            "colour of exponent {l:?} missing"
        );
    }
    assert!(
        lle.iter().flatten().any(|&l| l < 0.0) && lle.iter().flatten().any(|&l| l > 0.0),
        "{lle:?}"
    );
    // A 1-axis scan with exponents draws the curve panel under the diagram.
    let b = dir.path().join("b");
    Scan::over(&["k=0:5:12"])
        .set(&["omega=0.75"])
        .periods(100, 40)
        .switch("--lyapunov")
        .run(&b);
    let (w, h, _) = decode(&b.join("bifurcation_xj.png"));
    assert_eq!((w, h), (1400, 1060));
}

/// The pHYs resolution of a PNG in pixels per metre, and its size.
fn resolution(path: &Path) -> (u32, u32, u32) {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let r = dec.read_info().unwrap();
    let info = r.info();
    let dims = info.pixel_dims.expect("pHYs chunk");
    (info.width, info.height, dims.xppu)
}

#[test]
fn plot_options_zoom_recolour_resize_and_refuse_empty_ranges() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m");
    let o = out.to_str().unwrap();
    Scan::over(&["omega=0.3:3:24", "k=0:5:20"]).run(&out);
    // Every figure has its SVG: the 480 cells one embedded PNG, not a rectangle each (the
    // legend's swatches and the frame are the only rectangles), in the stated font.
    let svg = std::fs::read_to_string(out.join("period_map.svg")).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.contains("Ω"),
        "{}",
        &svg[..80]
    );
    assert_eq!(svg.matches("<image").count(), 1, "one raster");
    assert!(svg.contains("data:image/png;base64,"));
    assert!(
        svg.matches("<rect").count() < 40,
        "{} rects",
        svg.matches("<rect").count()
    );
    assert!(svg.contains("font-family=\"DejaVu Sans, sans-serif\""));
    // --size and --dpi: the PNG is size x dpi / 100 with the resolution recorded; the SVG
    // keeps the size.
    rotorsweep(&["plot", o, "--size", "800x600", "--dpi", "200"]);
    let (w, h, ppm) = resolution(&out.join("period_map.png"));
    assert_eq!((w, h), (1600, 1200));
    assert_eq!(ppm, (200.0f64 / 0.0254).round() as u32);
    let svg = std::fs::read_to_string(out.join("period_map.svg")).unwrap();
    assert!(svg.contains("width=\"800\"") && svg.contains("height=\"600\""));
    // --classes: listed periods keep their colours, the others are the "other" grey.
    rotorsweep(&["plot", o, "--classes", "1,2,4,8,16"]);
    let palette: Palette = "1,2,4,8,16".parse().unwrap();
    let (_, _, hist) = decode(&out.join("period_map.png"));
    let c = codes(&out);
    let others = c
        .iter()
        .filter(|&&p| p > 0 && ![1, 2, 4, 8, 16].contains(&p))
        .count();
    assert!(others > 0, "want periods outside the list: {c:?}");
    let grey = rotorsweep::sink::figure::OTHER_COLOR;
    let px = hist.get(&[grey.0, grey.1, grey.2]).copied().unwrap_or(0);
    assert!(
        px >= others as u64 * 24 * 24 * 9 / 10,
        "{others} other cells, {px} grey px"
    );
    assert_eq!(palette.bucket(6), 5);
    // A zoomed map: its own file, fewer cells.
    rotorsweep(&["plot", o, "--zoom", "omega=1:2", "--zoom", "k=1:3"]);
    let (wz, _, _) = decode(&out.join("period_map_omega_1_2_k_1_3.png"));
    assert!(wz > 300);
    // An empty range is an error naming the data's span, and draws nothing.
    let before = std::fs::metadata(out.join("period_map.png"))
        .unwrap()
        .modified()
        .unwrap();
    let r = common::rotorsweep(&["plot", o, "--zoom", "k=7:9"]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    assert!(
        err.contains("no value of k in it (the data span 0..5)"),
        "{err}"
    );
    let after = std::fs::metadata(out.join("period_map.png"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(before, after);
}

#[test]
fn plot_works_on_a_reclassify_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("b");
    Scan::over(&["k=0:5:20"])
        .switch("--continuation")
        .periods(100, 40)
        .run(&out);
    let again = dir.path().join("re");
    let hits = out.join("hits.mcap");
    rotorsweep(&[
        "reclassify",
        hits.to_str().unwrap(),
        "--tol",
        "1e-3",
        "--out",
        again.to_str().unwrap(),
    ]);
    assert!(again.join("scan.json").exists());
    rotorsweep(&["plot", again.to_str().unwrap()]);
    let (w, _, _) = decode(&again.join("bifurcation_xj.png"));
    assert_eq!(w, 1400);
    rotorsweep(&["view", again.to_str().unwrap()]);
    assert!(again.join("view.html").exists());
}

#[test]
fn a_design_study_draws_its_pairs_or_says_why_not() {
    let dir = tempfile::tempdir().unwrap();
    let two = dir.path().join("two");
    let o = Scan::over(&[])
        .with("--sample", "sobol:64")
        .with("--range", "omega=0.5:3")
        .with("--range", "d=0.01:0.3:log")
        .switch("--no-hits")
        .periods(100, 40)
        .run(&two);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("figure:   ") && stdout.contains("pairs.png"),
        "{stdout}"
    );
    let (w, h, hist) = decode(&two.join("pairs.png"));
    assert!(
        w > 300 && h > 200 && hist.len() > 3,
        "{w}x{h}, {} colours",
        hist.len()
    );
    // D was sampled on a log scale and is drawn on one: labels at 2 and 5 times a decade,
    // which a linear axis from 0.01 to 0.3 (0, 0.1, 0.2, 0.3) never has.
    let svg = std::fs::read_to_string(two.join("pairs.svg")).unwrap();
    for label in ["\n0.02\n", "\n0.05\n", "\n0.1\n", "\n0.2\n"] {
        assert!(svg.contains(label), "no tick {label:?} on the log axis");
    }
    // One varied parameter: nothing to pair, and both scan and plot say so.
    let one = dir.path().join("one");
    let o = Scan::over(&[])
        .with("--sample", "sobol:16")
        .with("--range", "k=0:5")
        .switch("--no-hits")
        .periods(100, 40)
        .run(&one);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("figure:   none (a point set varying k"),
        "{stdout}"
    );
    let o = common::rotorsweep_ok(&["plot", one.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.starts_with("no figure: a point set varying k"),
        "{stdout}"
    );
}

#[test]
fn plot_out_writes_elsewhere_and_leaves_the_scans_figures_alone() {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("m");
    Scan::over(&["omega=0.3:3:12", "k=0:5:10"]).run(&scan);
    let own = std::fs::read(scan.join("period_map.png")).unwrap();
    let s = scan.to_str().unwrap();
    let big = dir.path().join("big");
    let b = big.to_str().unwrap();
    let o = common::rotorsweep_ok(&["plot", s, "--dpi", "300", "--out", b]);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains(b),
        "wrote elsewhere"
    );
    let (_, _, ppm) = resolution(&big.join("period_map.png"));
    assert_eq!(ppm, (300.0f64 / 0.0254).round() as u32);
    assert_eq!(std::fs::read(scan.join("period_map.png")).unwrap(), own);
    // Again into it: refused without --force, replaced with it; never into the scan itself.
    let again = common::rotorsweep(&["plot", s, "--out", b]);
    assert_eq!(again.status.code(), Some(2));
    common::rotorsweep_ok(&["plot", s, "--out", b, "--force"]);
    let onto = common::rotorsweep(&["plot", s, "--out", s, "--force"]);
    assert_eq!(
        onto.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&onto.stderr)
    );
    assert!(scan.join("summary.csv").exists() && scan.join("hits.mcap").exists());
    assert_eq!(std::fs::read(scan.join("period_map.png")).unwrap(), own);
}

#[test]
fn metric_maps_show_the_summary_values_and_panels_stack_under_a_diagram() {
    use rotorsweep::sink::metric_map::{sequential, METRIC_MAPS};
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m");
    // With --floquet, so that the stability margin's map is drawn too.
    Scan::over(&["omega=0.6:3:8", "k=0:5:6"])
        .switch("--floquet")
        .run(&out);
    for m in &METRIC_MAPS {
        let (w, _, _) = decode(&out.join(format!("{}.png", m.stem)));
        assert!(w > 300, "{}", m.stem);
        assert!(out.join(format!("{}.svg", m.stem)).exists());
    }
    // The contact share's 0..1 colours: every cell's is in the picture.
    let share =
        rotorsweep::sink::csv::read_summary_column(&out.join("summary.csv"), "contact_share")
            .unwrap()
            .unwrap();
    let (_, _, hist) = decode(&out.join("contact_share_map.png"));
    for v in &share {
        let c = sequential(*v, 0.0, 1.0);
        assert!(hist.contains_key(&[c.0, c.1, c.2]), "share {v:?} missing");
    }
    assert!(share.iter().flatten().any(|&s| s == 0.0) && share.iter().flatten().any(|&s| s > 0.5));
    // Two --metric panels under a 1-axis diagram: two panel heights more (and no margin
    // panel or map without --floquet).
    let b = dir.path().join("b");
    Scan::over(&["omega=0.5:2:12"]).periods(100, 40).run(&b);
    assert!(!b.join("stability_margin_map.png").exists());
    let bs = b.to_str().unwrap();
    rotorsweep(&[
        "plot",
        bs,
        "--metric",
        "whirl_ratio",
        "--metric",
        "contact_share",
    ]);
    let (w, h, _) = decode(&b.join("bifurcation_xj.png"));
    assert_eq!((w, h), (1400, 850 + 2 * 210));
}

/// The README shows one figure of every kind, each a file in the tree (regenerated by its
/// study's COMMAND), and names no figure that is missing.
#[test]
fn the_readme_shows_every_figure_kind_and_each_exists() {
    use rotorsweep::outputs as o;
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let shown: Vec<&str> = readme
        .split("](")
        .skip(1)
        .filter_map(|s| s.split(')').next())
        .filter(|p| p.ends_with(".png"))
        .collect();
    for path in &shown {
        assert!(
            root.join(path).is_file(),
            "README shows {path}, which is not in the tree"
        );
    }
    let kinds = [
        "bifurcation_xj.png",
        "period_map.png",
        "lyapunov_map.png",
        "whirl_map.png",
        o::BASIN_MAP,
        o::BASIN_FAMILY_MAP,
        o::COEXISTENCE_MAP,
        o::FAMILY_MAP,
        o::BASIN_STABILITY_MAP,
        o::BASIN_FRACTION,
        o::INSPECT_PNG,
        o::REDUCED_MAP,
        o::PAIRS,
    ];
    for kind in kinds {
        assert!(
            shown.iter().any(|p| p.ends_with(&format!("/{kind}"))),
            "the README shows no {kind}"
        );
    }
}
