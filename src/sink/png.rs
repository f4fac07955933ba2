//! Drawing figures: bifurcation diagrams (1-axis scans) and period and Lyapunov maps (2- and
//! 3-axis scans), as PNG (and SVG for the bifurcation diagram), with plotters; the map grid
//! and its side panel are shared with [`super::basins`].
//!
//! Plots are always made from a scan directory's files ([`super::plot`]), never from engine
//! memory, so `rotorsweep plot DIR` re-makes exactly what `scan` made. The DejaVu Sans font is compiled in (crate `dejavu`) and registered with
//! plotters' ab_glyph backend: no system fontconfig, same pixels everywhere.
//!
//! Class colours are a fixed colour-blind-safe palette (Okabe & Ito, "Color Universal
//! Design", 2008, plus greys), one per class bucket of [`CLASS_LABELS`].

use std::path::Path;
use std::sync::Once;

use anyhow::Context;
use plotters::prelude::*;

use crate::model::{PARAM_NAMES, STATE_NAMES};
use crate::plan::{Axis, Plan, StartMode};

/// Class buckets of the period map legend, in legend order.
pub const CLASS_LABELS: [&str; 10] = [
    "P1",
    "P2",
    "P3",
    "P4",
    "P5-P7",
    "P8",
    "P16",
    "other periodic",
    "non-synchronous",
    "diverged",
];

/// Colours of [`CLASS_LABELS`].
pub const CLASS_COLORS: [RGBColor; 10] = [
    RGBColor(0x56, 0xB4, 0xE9), // sky blue
    RGBColor(0xE6, 0x9F, 0x00), // orange
    RGBColor(0x00, 0x9E, 0x73), // bluish green
    RGBColor(0xF0, 0xE4, 0x42), // yellow
    RGBColor(0x00, 0x72, 0xB2), // blue
    RGBColor(0xD5, 0x5E, 0x00), // vermillion
    RGBColor(0xCC, 0x79, 0xA7), // reddish purple
    RGBColor(0xBB, 0xBB, 0xBB), // light grey
    RGBColor(0x00, 0x00, 0x00), // black
    RGBColor(0x7F, 0x00, 0x00), // dark red
];

/// The legend bucket of a period code (p, 0 non-synchronous, -1 diverged).
pub fn class_bucket(code: i32) -> usize {
    match code {
        1 => 0,
        2 => 1,
        3 => 2,
        4 => 3,
        5..=7 => 4,
        8 => 5,
        16 => 6,
        c if c > 0 => 7,
        0 => 8,
        _ => 9,
    }
}

static FONTS: Once = Once::new();

/// Register the embedded font as plotters' "sans-serif" (once per process).
pub fn init_fonts() {
    FONTS.call_once(|| {
        for (style, bytes) in [
            (FontStyle::Normal, dejavu::sans::regular()),
            (FontStyle::Bold, dejavu::sans::bold()),
            (FontStyle::Oblique, dejavu::sans::oblique()),
            (FontStyle::Italic, dejavu::sans::oblique()),
        ] {
            // The font is compiled in: failing to parse it is a build defect.
            plotters::style::register_font("sans-serif", style, bytes)
                .unwrap_or_else(|_| panic!("embedded DejaVu font does not parse"));
        }
    });
}

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("drawing: {e:?}")
}

/// The fixed parameters, for titles: every parameter not on an axis or in a point list.
pub fn fixed_params_caption(plan: &Plan) -> String {
    let listed = plan
        .points
        .as_ref()
        .map(|p| p.param_indices())
        .unwrap_or_default();
    let mut parts: Vec<String> = PARAM_NAMES
        .iter()
        .enumerate()
        .filter(|(i, n)| !plan.axes.iter().any(|a| a.name == **n) && !listed.contains(i))
        .map(|(i, n)| format!("{n}={}", plan.params.get(i)))
        .collect();
    parts.push(match plan.start {
        StartMode::Fresh => "fresh starts".into(),
        StartMode::Continuation => format!("continuation along {}", plan.axes[0].name),
        StartMode::Both => format!("continuation along {} forward and back", plan.axes[0].name),
    });
    if plan.multi_start() {
        parts.push(format!("{} starts/point", plan.n_starts()));
    }
    parts.join("  ")
}

/// What a bifurcation diagram plots: (swept value, coordinate value) pairs of the forward
/// (or only) sweep and of the backward sweep of `--continuation both`, the (swept value,
/// period code) of each point for the class strip, and the exponent curve.
pub struct Series<'a> {
    pub forward: &'a [(f64, f64)],
    pub backward: &'a [(f64, f64)],
    pub band: &'a [(f64, i32)],
    pub lyapunov: Option<&'a [(f64, f64)]>,
}

/// Colour of the backward sweep's hits (the forward ones are black).
const BACKWARD: RGBColor = RGBColor(0xD5, 0x5E, 0x00);

/// A bifurcation diagram of `series`, optionally enlarged to `range`.
pub fn bifurcation(
    plan: &Plan,
    coord: usize,
    series: &Series,
    range: Option<(f64, f64)>,
    path: &Path,
) -> anyhow::Result<()> {
    init_fonts();
    let (hits, band, lyapunov) = (series.forward, series.band, series.lyapunov);
    let axis = &plan.axes[0];
    let (x0, x1) = range.unwrap_or((axis.start.min(axis.stop), axis.start.max(axis.stop)));
    let pad_x = if x1 > x0 { 0.0 } else { 0.5 };
    let (x0, x1) = (x0 - pad_x, x1 + pad_x);
    let inside = |x: f64| x >= x0 && x <= x1;
    let ys: Vec<f64> = hits
        .iter()
        .chain(series.backward)
        .filter(|(x, _)| inside(*x))
        .map(|h| h.1)
        .collect();
    let (mut y0, mut y1) = ys
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &y| {
            (a.min(y), b.max(y))
        });
    if !y0.is_finite() {
        (y0, y1) = (-1.0, 1.0);
    }
    let pad = ((y1 - y0) * 0.04).max(1e-3);
    let (y0, y1) = (y0 - pad, y1 + pad);
    let dx = if axis.count > 1 {
        (axis.stop - axis.start).abs() / (axis.count - 1) as f64
    } else {
        1.0
    };

    let frame = Frame {
        plan,
        coord,
        hits,
        backward: series.backward,
        band,
        lyapunov,
        x0,
        x1,
        y0,
        y1,
        dx,
    };
    let size = (1400, if lyapunov.is_some() { 1000 } else { 800 });
    draw_bifurcation(&frame, BitMapBackend::new(path, size).into_drawing_area())
        .with_context(|| format!("writing {}", path.display()))?;
    let svg = path.with_extension("svg");
    draw_bifurcation(&frame, SVGBackend::new(&svg, size).into_drawing_area())
        .with_context(|| format!("writing {}", svg.display()))?;
    Ok(())
}

/// What a bifurcation diagram shows, resolved.
struct Frame<'a> {
    plan: &'a Plan,
    coord: usize,
    hits: &'a [(f64, f64)],
    backward: &'a [(f64, f64)],
    band: &'a [(f64, i32)],
    lyapunov: Option<&'a [(f64, f64)]>,
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    dx: f64,
}

fn draw_bifurcation<DB: DrawingBackend>(
    f: &Frame,
    root: DrawingArea<DB, plotters::coord::Shift>,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let (plan, coord, hits, band, lyapunov) = (f.plan, f.coord, f.hits, f.band, f.lyapunov);
    let (x0, x1, y0, y1, dx) = (f.x0, f.x1, f.y0, f.y1, f.dx);
    let axis = &plan.axes[0];
    let inside = |x: f64| x >= x0 && x <= x1;
    {
        root.fill(&WHITE).map_err(err)?;
        let (upper, lower) = match lyapunov {
            Some(_) => root.split_vertically(root.dim_in_pixel().1 - 200),
            None => root.split_vertically(root.dim_in_pixel().1),
        };
        if let Some(curve) = lyapunov {
            // The exponent under the diagram, on the same x scale, with its zero line.
            let ys: Vec<f64> = curve
                .iter()
                .filter(|(x, _)| inside(*x))
                .map(|c| c.1)
                .collect();
            let lo = ys.iter().copied().fold(0.0f64, f64::min);
            let hi = ys.iter().copied().fold(0.0f64, f64::max);
            let pad = ((hi - lo) * 0.08).max(1e-4);
            let mut lc = ChartBuilder::on(&lower)
                .margin_left(12)
                .margin_right(12)
                .margin_bottom(8)
                .x_label_area_size(30)
                .y_label_area_size(64)
                .build_cartesian_2d(x0..x1, (lo - pad)..(hi + pad))
                .map_err(err)?;
            lc.configure_mesh()
                .disable_mesh()
                .y_desc("LLE (1/tau)")
                .label_style(("sans-serif", 12))
                .axis_desc_style(("sans-serif", 14))
                .draw()
                .map_err(err)?;
            lc.draw_series(LineSeries::new([(x0, 0.0), (x1, 0.0)], BLACK.mix(0.4)))
                .map_err(err)?;
            lc.draw_series(LineSeries::new(
                curve.iter().copied().filter(|(x, _)| inside(*x)),
                RGBColor(0xB2, 0x18, 0x2B).stroke_width(2),
            ))
            .map_err(err)?;
        }
        let (main, strip) = upper.split_vertically(upper.dim_in_pixel().1 - 70);
        let mut chart = ChartBuilder::on(&main)
            .caption(
                format!(
                    "Bifurcation diagram: {} at the section vs {}",
                    STATE_NAMES[coord], axis.name
                ),
                ("sans-serif", 22),
            )
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(64)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(axis.name.as_str())
            .y_desc(STATE_NAMES[coord])
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .draw()
            .map_err(err)?;
        let forward = chart
            .draw_series(
                hits.iter()
                    .filter(|(x, _)| inside(*x))
                    .map(|&(x, y)| Circle::new((x, y), 1, BLACK.mix(0.6).filled())),
            )
            .map_err(err)?;
        if !f.backward.is_empty() {
            forward
                .label("forward sweep")
                .legend(|(x, y)| Circle::new((x, y), 4, BLACK.filled()));
            chart
                .draw_series(
                    f.backward
                        .iter()
                        .filter(|(x, _)| inside(*x))
                        .map(|&(x, y)| Circle::new((x, y), 1, BACKWARD.mix(0.6).filled())),
                )
                .map_err(err)?
                .label("backward sweep")
                .legend(|(x, y)| Circle::new((x, y), 4, BACKWARD.filled()));
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 14))
                .draw()
                .map_err(err)?;
        }
        // The class strip: one coloured bar per point, on the same x scale.
        let mut band_chart = ChartBuilder::on(&strip)
            .margin_left(12 + 64)
            .margin_right(12)
            .margin_bottom(20)
            .build_cartesian_2d(x0..x1, 0.0..1.0)
            .map_err(err)?;
        band_chart
            .draw_series(band.iter().filter(|(x, _)| inside(*x)).map(|&(x, c)| {
                Rectangle::new(
                    [(x - dx / 2.0, 0.0), (x + dx / 2.0, 1.0)],
                    CLASS_COLORS[class_bucket(c)].filled(),
                )
            }))
            .map_err(err)?;
        strip
            .draw(&Text::new(
                fixed_params_caption(plan),
                (12, 52),
                ("sans-serif", 12).into_font().color(&BLACK),
            ))
            .map_err(err)?;
        root.present().map_err(err)?;
    }
    Ok(())
}

pub type Side<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// The cells of a map: two axes, the index of its first cell (cell `(i, j)` is
/// `base + j nx + i`) and its title.
pub struct Grid<'a> {
    pub ax: &'a Axis,
    pub ay: &'a Axis,
    pub base: u64,
    pub title: String,
}

impl<'a> Grid<'a> {
    /// The map of a plan's first two parameter axes (slice `slice` of the third).
    pub fn of_plan(plan: &'a Plan, slice: u32, title: &str) -> anyhow::Result<Grid<'a>> {
        anyhow::ensure!(plan.axes.len() >= 2, "a map needs at least 2 axes");
        let (ax, ay) = (&plan.axes[0], &plan.axes[1]);
        let mut title = format!("{title}: {} x {}", ax.name, ay.name);
        let mut rest = slice as u64;
        for (k, a) in plan.axes[2..].iter().enumerate() {
            let v = a.value((rest % a.count as u64) as u32);
            rest /= a.count as u64;
            title += &format!("{} {} = {v}", if k == 0 { " at" } else { "," }, a.name);
        }
        let base = slice as u64 * ax.count as u64 * ay.count as u64;
        Ok(Grid {
            ax,
            ay,
            base,
            title,
        })
    }
}

/// A tick label: at most 4 significant digits, and never "-0".
pub fn tick(v: f64) -> String {
    let s = format!("{}", snap_tick(v));
    match s.as_str() {
        "-0" => "0".into(),
        _ => s,
    }
}

/// `v` rounded to 4 significant digits (ticks fall on round values; this removes the
/// float noise of the tick arithmetic), and 0 for a value within 1e-12 of it.
fn snap_tick(v: f64) -> f64 {
    if v.abs() < 1e-12 {
        return 0.0;
    }
    let p = 10f64.powi(3 - v.abs().log10().floor() as i32);
    (v * p).round() / p
}

/// Where a map draws an axis's values: log10 of them on a log axis.
fn map_coord(a: &crate::plan::Axis, v: f64) -> f64 {
    match a.scale {
        crate::plan::Scale::Log => v.log10(),
        crate::plan::Scale::Linear => v,
    }
}

/// The label of a map axis (`log10 omega` on a log axis).
fn axis_label(a: &crate::plan::Axis) -> String {
    match a.scale {
        crate::plan::Scale::Log => format!("log10 {}", a.name),
        crate::plan::Scale::Linear => a.name.clone(),
    }
}

/// The `count + 1` cell edges of an axis in map coordinates: midway between neighbouring
/// values (lists and log axes are not evenly spaced), half a gap beyond the ends, and a unit
/// cell around a single value.
fn cell_edges(a: &crate::plan::Axis) -> Vec<f64> {
    let c: Vec<f64> = (0..a.count).map(|i| map_coord(a, a.value(i))).collect();
    if c.len() == 1 {
        return vec![c[0] - 0.5, c[0] + 0.5];
    }
    let mut e = Vec::with_capacity(c.len() + 1);
    e.push(c[0] - (c[1] - c[0]) / 2.0);
    e.extend(c.windows(2).map(|w| (w[0] + w[1]) / 2.0));
    let n = c.len();
    e.push(c[n - 1] + (c[n - 1] - c[n - 2]) / 2.0);
    e
}

/// A figure of a grid: one cell per index coloured by `color(index)`, axes at the real
/// values, and a side panel `side_width` pixels wide that `side` draws (legend, colour bar).
pub fn grid_figure(
    g: &Grid,
    side_width: u32,
    color: impl Fn(u64) -> RGBColor,
    path: &Path,
    side: impl FnOnce(&Side) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    init_fonts();
    let (ax, ay) = (g.ax, g.ay);
    let (nx, ny) = (ax.count as u64, ay.count as u64);
    let (ex, ey) = (cell_edges(ax), cell_edges(ay));
    let span = |e: &[f64]| {
        let (lo, hi) = (
            e.iter().copied().fold(f64::INFINITY, f64::min),
            e.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        );
        lo..hi
    };
    let (xr, yr) = (span(&ex), span(&ey));
    let base = g.base;
    let cell = (900 / nx.max(ny)).clamp(1, 24) as u32;
    // At least 420 pixels of map, so a title fits over a few wide cells.
    let (w, h) = (
        (cell * nx as u32 + 110).max(420) + side_width,
        (cell * ny as u32 + 150).max(520),
    );
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (main, panel) = root.split_horizontally(w - side_width);
    let mut chart = ChartBuilder::on(&main)
        .caption(g.title.as_str(), ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(xr, yr)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(axis_label(ax))
        .y_desc(axis_label(ay))
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .draw()
        .map_err(err)?;
    let color = &color;
    let (ex, ey) = (&ex, &ey);
    chart
        .draw_series((0..ny as usize).flat_map(|j| {
            (0..nx as usize).map(move |i| {
                Rectangle::new(
                    [(ex[i], ey[j]), (ex[i + 1], ey[j + 1])],
                    color(base + j as u64 * nx + i as u64).filled(),
                )
            })
        }))
        .map_err(err)?;
    side(&panel)?;
    root.present().map_err(err)?;
    Ok(())
}

/// A period map of a 2-axis grid (or one slice of a 3-axis grid at third-axis index
/// `slice`): one cell per point, coloured by class, with a legend of class counts.
pub fn period_map(plan: &Plan, codes: &[i32], slice: u32, path: &Path) -> anyhow::Result<()> {
    let n = plan.axes[0].count as u64 * plan.axes.get(1).map_or(1, |a| a.count as u64);
    let base = slice as u64 * n;
    let mut counts = [0u64; 10];
    for k in base..base + n {
        counts[class_bucket(codes[k as usize])] += 1;
    }
    let color = |i: u64| CLASS_COLORS[class_bucket(codes[i as usize])];
    let grid = Grid::of_plan(plan, slice, "Period map")?;
    grid_figure(&grid, 230, color, path, |legend| {
        for (k, label) in CLASS_LABELS.iter().enumerate() {
            let y = 60 + 28 * k as i32;
            legend
                .draw(&Rectangle::new(
                    [(10, y), (30, y + 18)],
                    CLASS_COLORS[k].filled(),
                ))
                .map_err(err)?;
            legend
                .draw(&Rectangle::new(
                    [(10, y), (30, y + 18)],
                    BLACK.stroke_width(1),
                ))
                .map_err(err)?;
            legend
                .draw(&Text::new(
                    format!("{label} ({})", counts[k]),
                    (38, y + 2),
                    ("sans-serif", 15),
                ))
                .map_err(err)?;
        }
        draw_caption(legend, plan, 60 + 28 * 10 + 20)
    })
}

/// The fixed parameters, wrapped to a side panel's width, from height `y` down.
pub fn draw_caption(panel: &Side, plan: &Plan, mut y: i32) -> anyhow::Result<()> {
    let caption = fixed_params_caption(plan);
    let mut line = String::new();
    for word in caption.split("  ") {
        if line.len() + word.len() > 26 && !line.is_empty() {
            panel
                .draw(&Text::new(line.clone(), (10, y), ("sans-serif", 12)))
                .map_err(err)?;
            y += 16;
            line.clear();
        }
        if !line.is_empty() {
            line.push_str("  ");
        }
        line.push_str(word);
    }
    panel
        .draw(&Text::new(line, (10, y), ("sans-serif", 12)))
        .map_err(err)?;
    Ok(())
}

/// Diverging colour for an exponent: blue (negative) - white (0) - red (positive), `lim` the
/// magnitude of full saturation.
pub fn lyapunov_color(l: Option<f64>, lim: f64) -> RGBColor {
    let Some(l) = l.filter(|l| l.is_finite()) else {
        return RGBColor(0x99, 0x99, 0x99);
    };
    let t = (l / lim).clamp(-1.0, 1.0);
    let mix = |a: u8, b: u8, f: f64| (a as f64 + (b as f64 - a as f64) * f).round() as u8;
    if t < 0.0 {
        let f = -t;
        RGBColor(mix(255, 0x21, f), mix(255, 0x66, f), mix(255, 0xAC, f))
    } else {
        RGBColor(mix(255, 0xB2, t), mix(255, 0x18, t), mix(255, 0x2B, t))
    }
}

/// Symmetric colour limit: the 98th percentile of |exponent| (robust to a few outliers).
pub fn lyapunov_limit(values: &[Option<f64>]) -> f64 {
    let mut a: Vec<f64> = values
        .iter()
        .flatten()
        .filter(|x| x.is_finite())
        .map(|x| x.abs())
        .collect();
    if a.is_empty() {
        return 1.0;
    }
    a.sort_by(f64::total_cmp);
    a[(a.len() * 98 / 100).min(a.len() - 1)].max(1e-6)
}

/// A Lyapunov map of a 2-axis grid (slice `slice` of a 3-axis one), with a colour bar.
pub fn lyapunov_map(
    plan: &Plan,
    lle: &[Option<f64>],
    slice: u32,
    path: &Path,
) -> anyhow::Result<()> {
    let n = plan.axes[0].count as usize * plan.axes.get(1).map_or(1, |a| a.count as usize);
    let base = slice as usize * n;
    let lim = lyapunov_limit(&lle[base..base + n]);
    let color = |i: u64| lyapunov_color(lle[i as usize], lim);
    let grid = Grid::of_plan(plan, slice, "Largest Lyapunov exponent")?;
    grid_figure(&grid, 190, color, path, |bar| {
        // Colour bar: +lim at the top, 0 in the middle, -lim at the bottom.
        let (top, height) = (60i32, 360i32);
        for k in 0..height {
            let v = lim * (1.0 - 2.0 * k as f64 / (height - 1) as f64);
            bar.draw(&Rectangle::new(
                [(20, top + k), (50, top + k + 1)],
                lyapunov_color(Some(v), lim).filled(),
            ))
            .map_err(err)?;
        }
        bar.draw(&Rectangle::new(
            [(20, top), (50, top + height)],
            BLACK.stroke_width(1),
        ))
        .map_err(err)?;
        for (frac, v) in [(0.0, lim), (0.5, 0.0), (1.0, -lim)] {
            let y = top + (frac * (height - 1) as f64) as i32;
            bar.draw(&Text::new(
                format!("{v:+.4}"),
                (56, y - 7),
                ("sans-serif", 14),
            ))
            .map_err(err)?;
        }
        bar.draw(&Text::new(
            "LLE (1/tau)",
            (14, top - 30),
            ("sans-serif", 15),
        ))
        .map_err(err)?;
        bar.draw(&Text::new(
            "grey: diverged",
            (14, top + height + 16),
            ("sans-serif", 13),
        ))
        .map_err(err)?;
        Ok(())
    })
}

/// The pairs figure of a sample: for every pair (i < j) of `names`, a panel of the points'
/// (value i, value j) dots coloured by period code, in the lower triangle; the class legend
/// on the right.
pub fn pairs_figure(
    names: &[String],
    points: &[(Vec<f64>, i32)],
    path: &Path,
) -> anyhow::Result<()> {
    init_fonts();
    let d = names.len();
    let panel = 220u32;
    let (w, h) = (panel * (d as u32 - 1) + 200, panel * (d as u32 - 1) + 40);
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (plots, legend) = root.split_horizontally(w - 200);
    let cells = plots.margin(20, 0, 0, 0).split_evenly((d - 1, d - 1));
    let extent = |k: usize| {
        let v = points.iter().map(|p| p.0[k]);
        let lo = v.clone().fold(f64::INFINITY, f64::min);
        let hi = v.fold(f64::NEG_INFINITY, f64::max);
        let pad = ((hi - lo) * 0.03).max(1e-9);
        (lo - pad)..(hi + pad)
    };
    for row in 1..d {
        for col in 0..d - 1 {
            let area = &cells[(row - 1) * (d - 1) + col];
            if col >= row {
                continue;
            }
            let mut chart = ChartBuilder::on(area)
                .margin(6)
                .x_label_area_size(if row == d - 1 { 34 } else { 14 })
                .y_label_area_size(if col == 0 { 48 } else { 14 })
                .build_cartesian_2d(extent(col), extent(row))
                .map_err(err)?;
            let mut mesh = chart.configure_mesh();
            mesh.disable_mesh()
                .label_style(("sans-serif", 11))
                .x_labels(4)
                .y_labels(4);
            mesh.x_label_formatter(&|v| tick(*v))
                .y_label_formatter(&|v| tick(*v));
            if row == d - 1 {
                mesh.x_desc(names[col].as_str());
            }
            if col == 0 {
                mesh.y_desc(names[row].as_str());
            }
            mesh.draw().map_err(err)?;
            chart
                .draw_series(points.iter().map(|(v, c)| {
                    Circle::new((v[col], v[row]), 2, CLASS_COLORS[class_bucket(*c)].filled())
                }))
                .map_err(err)?;
        }
    }
    let mut y = 30;
    for (label, c) in CLASS_LABELS.iter().zip(CLASS_COLORS) {
        legend
            .draw(&Rectangle::new([(10, y), (28, y + 16)], c.filled()))
            .map_err(err)?;
        legend
            .draw(&Text::new(
                label.to_string(),
                (36, y + 1),
                ("sans-serif", 14),
            ))
            .map_err(err)?;
        y += 24;
    }
    root.present().map_err(err)?;
    Ok(())
}
