//! Maps over two axes: the grid of cells ([`Grid`], zoomed by `--zoom`), a figure of it
//! with its side panel (swatches or a colour bar, notes, the fixed parameters), and the
//! period and Lyapunov maps of 2- and more-axis scans; the multi-start maps
//! ([`super::basins`]) and `reduce`'s map are drawn on the same grid.

use std::ops::Range;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use super::bifurcations::Drawn;
use super::figure::{
    draw_axes, draw_swatches, draw_wrapped, err, save, symbol, Figure, Look, Px, Swatch,
    NOT_IN_VIEW,
};
use super::marks::{chains, draw_legend, draw_segment, Segment};
use super::png::fixed_params_caption;
use crate::bifurcation::Kind;
use crate::plan::{Axis, Plan};

/// The cells of a map: two axes, the index of its first cell (cell `(i, j)` is
/// `base + j nx + i`), its title, and the window of cells shown.
pub struct Grid<'a> {
    pub ax: &'a Axis,
    pub ay: &'a Axis,
    pub base: u64,
    pub title: String,
    /// The indices shown along each axis: all of them, or those `--zoom` keeps.
    pub xs: Range<u32>,
    pub ys: Range<u32>,
    /// Cell indices are the plan's points (a parameter map), so a `--partial` view blanks
    /// those it does not hold.
    pub by_point: bool,
}

impl<'a> Grid<'a> {
    /// Every cell of `ax` x `ay`.
    pub fn new(ax: &'a Axis, ay: &'a Axis, base: u64, title: String) -> Grid<'a> {
        Grid {
            ax,
            ay,
            base,
            title,
            xs: 0..ax.count,
            ys: 0..ay.count,
            by_point: false,
        }
    }

    /// The map of a plan's first two parameter axes (slice `slice` of the others).
    pub fn of_plan(plan: &'a Plan, slice: u32, title: &str) -> anyhow::Result<Grid<'a>> {
        anyhow::ensure!(plan.axes.len() >= 2, "a map needs at least 2 axes");
        let (ax, ay) = (&plan.axes[0], &plan.axes[1]);
        let mut title = format!("{title}: {} × {}", symbol(&ax.name), symbol(&ay.name));
        let mut rest = slice as u64;
        for (k, a) in plan.axes[2..].iter().enumerate() {
            let v = a.value((rest % a.count as u64) as u32);
            rest /= a.count as u64;
            let sep = if k == 0 { " at" } else { "," };
            title += &format!("{sep} {} = {v}", symbol(&a.name));
        }
        let base = slice as u64 * ax.count as u64 * ay.count as u64;
        Ok(Grid {
            by_point: true,
            ..Grid::new(ax, ay, base, title)
        })
    }

    /// Only the cells whose values lie in `ranges` (axis name, low, high); an axis not
    /// named keeps all its cells. A range holding no value of its axis is an error naming
    /// the data's span.
    pub fn zoom(mut self, ranges: &[(String, f64, f64)]) -> Result<Self, crate::InputError> {
        for (name, lo, hi) in ranges {
            let (axis, window) = if *name == self.ax.name {
                (self.ax, &mut self.xs)
            } else if *name == self.ay.name {
                (self.ay, &mut self.ys)
            } else {
                continue;
            };
            *window = index_window(axis, *lo, *hi)?;
        }
        Ok(self)
    }

    fn shown(&self) -> (u32, u32) {
        (self.xs.len() as u32, self.ys.len() as u32)
    }
}

/// The indices of `axis` whose values lie in `lo..=hi` (a contiguous run: values are
/// monotone), or an error naming the axis's span.
pub fn index_window(axis: &Axis, lo: f64, hi: f64) -> Result<Range<u32>, crate::InputError> {
    let slack = (hi - lo).abs() * 1e-9;
    let inside: Vec<u32> = (0..axis.count)
        .filter(|&i| {
            let v = axis.value(i);
            v >= lo - slack && v <= hi + slack
        })
        .collect();
    match (inside.first(), inside.last()) {
        (Some(&a), Some(&b)) => Ok(a..b + 1),
        _ => {
            let (s0, s1) = axis.extent();
            Err(crate::InputError::new(format!(
                "--zoom {}={lo}:{hi}: no value of {} in it (the data span {s0}..{s1})",
                axis.name, axis.name
            )))
        }
    }
}

/// Where a map draws an axis's values: log10 of them on a log axis.
fn map_coord(a: &Axis, v: f64) -> f64 {
    match a.scale {
        crate::plan::Scale::Log => v.log10(),
        crate::plan::Scale::Linear => v,
    }
}

/// The label of a map axis (`log₁₀ Ω` on a log axis).
fn axis_label(a: &Axis) -> String {
    match a.scale {
        crate::plan::Scale::Log => format!("log₁₀ {}", symbol(&a.name)),
        crate::plan::Scale::Linear => symbol(&a.name),
    }
}

/// The `count + 1` cell edges of an axis in map coordinates: midway between neighbouring
/// values (lists and log axes are not evenly spaced), half a gap beyond the ends, and a unit
/// cell around a single value.
fn cell_edges(a: &Axis) -> Vec<f64> {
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

/// A colour bar: `hi` on top, `lo` at the bottom, `color(value, lo, hi)` along it.
pub struct ColorBar {
    pub lo: f64,
    pub hi: f64,
    pub label: String,
    pub color: fn(Option<f64>, f64, f64) -> RGBColor,
}

/// What a map draws over its cells: hatching on the cells `hatched` says (of the cells
/// shown, row by row), and the cell edges between neighbours on either side of 0 of
/// `contour` (a value per cell shown).
#[derive(Default)]
pub struct Marks {
    pub hatched: Vec<bool>,
    pub contour: Vec<Option<f64>>,
    /// Located bifurcations, as segments through their located values, with a legend of
    /// their types.
    pub bifurcations: Vec<(Segment, Kind)>,
}

/// What a map's side panel shows, top to bottom: swatches or a colour bar, notes, then the
/// fixed parameters.
pub struct SidePanel {
    pub swatches: Vec<Swatch>,
    pub bar: Option<ColorBar>,
    pub notes: Vec<String>,
    pub caption: String,
}

/// A grid figure: the cells shown, coloured, and a side panel.
struct MapFigure<'a> {
    grid: &'a Grid<'a>,
    /// Colours of the cells shown, row by row.
    colors: Vec<RGBColor>,
    side: SidePanel,
    side_width: u32,
    marks: Marks,
}

/// A figure of a grid: one cell per index coloured by `color(index)`, axes at the real
/// values, and a side panel `side_width` pixels wide; written as `path` and its SVG.
pub fn grid_figure(
    g: &Grid,
    side_width: u32,
    color: impl Fn(u64) -> RGBColor,
    side: SidePanel,
    look: &Look,
    path: &Path,
) -> anyhow::Result<Vec<PathBuf>> {
    marked_grid_figure(g, side_width, color, Marks::default(), side, look, path)
}

/// The indices of the cells a grid shows, row by row.
pub fn shown_cells<'a>(g: &'a Grid) -> impl Iterator<Item = u64> + 'a {
    let nx = g.ax.count as u64;
    g.ys.clone()
        .flat_map(move |j| g.xs.clone().map(move |i| g.base + j as u64 * nx + i as u64))
}

/// [`grid_figure`] with `marks` drawn over the cells.
pub fn marked_grid_figure(
    g: &Grid,
    side_width: u32,
    color: impl Fn(u64) -> RGBColor,
    marks: Marks,
    side: SidePanel,
    look: &Look,
    path: &Path,
) -> anyhow::Result<Vec<PathBuf>> {
    let held = |k: u64| !g.by_point || look.holds(k);
    let colors = shown_cells(g)
        .map(|k| if held(k) { color(k) } else { NOT_IN_VIEW })
        .collect();
    let fig = MapFigure {
        grid: g,
        colors,
        side,
        side_width,
        marks,
    };
    save(&fig, look, path)
}

impl Figure for MapFigure<'_> {
    fn size(&self) -> (u32, u32) {
        let (nx, ny) = self.grid.shown();
        let cell = (900 / nx.max(ny)).clamp(1, 24);
        // At least 420 pixels of map, and as wide as the title needs (about 11 pixels a
        // character at its 21-pixel font), so a title fits over a few wide cells.
        let title = 11 * self.grid.title.chars().count() as u32 + 40;
        (
            (cell * nx + 110).max(420).max(title) + self.side_width,
            (cell * ny + 150).max(520),
        )
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, px: Px) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let g = self.grid;
        let w = root.dim_in_pixel().0;
        let (main, panel) = root.split_horizontally(w.saturating_sub(px.n(self.side_width)));
        let (ex, ey) = (cell_edges(g.ax), cell_edges(g.ay));
        let span = |e: &[f64], r: &Range<u32>| {
            let (a, b) = (e[r.start as usize], e[r.end as usize]);
            a.min(b)..a.max(b)
        };
        let main = super::rich::titled(&main, &g.title, &px.font(21.0))?;
        let labels = (px.n(44), px.n(64));
        let mut chart = ChartBuilder::on(&main)
            .margin(px.n(12))
            .x_label_area_size(labels.0)
            .y_label_area_size(labels.1)
            .build_cartesian_2d(span(&ex, &g.xs), span(&ey, &g.ys))
            .map_err(err)?;
        let descs = (&axis_label(g.ax)[..], &axis_label(g.ay)[..]);
        draw_axes(&mut chart, &main, px, descs, 14.0, labels)?;
        let nx = g.xs.len();
        let (ex, ey) = (&ex, &ey);
        // The cells as one raster at the plotting area's pixels (one image in the SVG, not a
        // rectangle a cell: 6 MB for 256 x 256 cells), each pixel the cell its centre falls
        // in through the cells' edges.
        let (xr, yr) = (span(ex, &g.xs), span(ey, &g.ys));
        let (pw, ph) = chart.plotting_area().dim_in_pixel();
        let cols = cells_of_pixels(ex, &g.xs, &xr, (pw, false));
        let rows = cells_of_pixels(ey, &g.ys, &yr, (ph, true));
        let mut raster = Vec::with_capacity(pw as usize * ph as usize * 3);
        for r in &rows {
            for c in &cols {
                let RGBColor(red, green, blue) = match (r, c) {
                    (Some(j), Some(i)) => self.colors[j * nx + i],
                    _ => WHITE,
                };
                raster.extend([red, green, blue]);
            }
        }
        let image = BitMapElement::with_owned_buffer((xr.start, yr.end), (pw, ph), raster)
            .expect("a buffer of the plotting area's pixels");
        chart.draw_series(std::iter::once(image)).map_err(err)?;
        let cell = |k: usize| (g.xs.start as usize + k % nx, g.ys.start as usize + k / nx);
        let ink = BLACK.stroke_width(px.n(1));
        // Hatching: three diagonals across each flagged cell.
        let hatch = self.marks.hatched.iter().enumerate().filter(|(_, h)| **h);
        chart
            .draw_series(hatch.flat_map(|(k, _)| {
                let (i, j) = cell(k);
                let (x0, x1, y0, y1) = (ex[i], ex[i + 1], ey[j], ey[j + 1]);
                let (w, h) = (x1 - x0, y1 - y0);
                [0.5, 1.0, 1.5].map(|f: f64| {
                    let seg = match f <= 1.0 {
                        true => vec![(x0 + f * w, y0), (x0, y0 + f * h)],
                        false => vec![(x1, y0 + (f - 1.0) * h), (x0 + (f - 1.0) * w, y1)],
                    };
                    PathElement::new(seg, ink)
                })
            }))
            .map_err(err)?;
        chart
            .draw_series(
                contour_edges(&self.marks.contour, nx)
                    .into_iter()
                    .map(|(b, vertical)| {
                        let (i, j) = cell(b);
                        let seg = match vertical {
                            true => vec![(ex[i], ey[j]), (ex[i], ey[j + 1])],
                            false => vec![(ex[i], ey[j]), (ex[i + 1], ey[j])],
                        };
                        PathElement::new(seg, BLACK.stroke_width(px.n(2)))
                    }),
            )
            .map_err(err)?;
        // Casings first, so that where segments meet no casing covers a line.
        let lines = chains(&self.marks.bifurcations);
        for casing in [true, false] {
            for (line, kind) in &lines {
                draw_segment(chart.plotting_area(), *kind, line, casing, px)?;
            }
        }
        let kinds: Vec<Kind> = self.marks.bifurcations.iter().map(|b| b.1).collect();
        draw_side(&panel, px, &self.side, &kinds)
    }
}

/// For each of `pixels` pixels across the coordinate range `span` (from its high end when
/// `down`, as a y axis runs on screen), the shown cell (an offset into `shown`) whose edges
/// hold the pixel's centre; `None` where none does.
fn cells_of_pixels(
    edges: &[f64],
    shown: &Range<u32>,
    span: &Range<f64>,
    (pixels, down): (u32, bool),
) -> Vec<Option<usize>> {
    let width = span.end - span.start;
    (0..pixels)
        .map(|p| {
            let f = (p as f64 + 0.5) / pixels as f64;
            let v = match down {
                true => span.end - f * width,
                false => span.start + f * width,
            };
            shown.clone().position(|i| {
                let (a, b) = (edges[i as usize], edges[i as usize + 1]);
                a.min(b) <= v && v < a.max(b)
            })
        })
        .collect()
}

/// The neighbouring cells (of `nx` to a row) on either side of 0 of `v`, as `(b, vertical)`
/// with `b` the right or upper one, whose left (vertical) or lower edge they share.
fn contour_edges(v: &[Option<f64>], nx: usize) -> Vec<(usize, bool)> {
    let side = |k: usize| v[k].map(|x| x < 0.0);
    let mut out = Vec::new();
    for b in 0..v.len() {
        let differs = |a: usize| matches!((side(a), side(b)), (Some(p), Some(q)) if p != q);
        if b % nx > 0 && differs(b - 1) {
            out.push((b, true));
        }
        if b >= nx && differs(b - nx) {
            out.push((b, false));
        }
    }
    out
}

/// The side panel of a map.
fn draw_side<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    px: Px,
    side: &SidePanel,
    bifurcations: &[Kind],
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let mut y = draw_swatches(area, px, &side.swatches, 60)?;
    if !bifurcations.is_empty() {
        y = draw_legend(area, px, bifurcations, y + 4)?;
    }
    if let Some(bar) = &side.bar {
        y = draw_bar(area, px, bar, y)?;
    }
    for note in &side.notes {
        y = draw_wrapped(area, px, note, " ", (10, y + 4), (30, 12.0))?;
    }
    draw_wrapped(area, px, &side.caption, "  ", (10, y + 20), (28, 12.0))?;
    Ok(())
}

/// A vertical colour bar from height `top`; returns the height below it.
fn draw_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    px: Px,
    bar: &ColorBar,
    top: i32,
) -> anyhow::Result<i32>
where
    DB::ErrorType: 'static,
{
    let (lo, hi) = (bar.lo, bar.hi);
    // 340 px where the figure is tall enough; shorter in a small one, leaving room below
    // for the notes and the fixed parameters.
    let tall = (area.dim_in_pixel().1 as f64 / px.0) as i32;
    let (top, height) = (top + 10, (tall - top - 200).clamp(120, 340));
    super::rich::draw_at(area, &bar.label, (px.i(14), px.i(top - 30)), &px.font(15.0))?;
    for k in 0..height {
        let v = hi + (lo - hi) * k as f64 / (height - 1) as f64;
        area.draw(&Rectangle::new(
            [(px.i(20), px.i(top + k)), (px.i(50), px.i(top + k + 1))],
            (bar.color)(Some(v), lo, hi).filled(),
        ))
        .map_err(err)?;
    }
    area.draw(&Rectangle::new(
        [(px.i(20), px.i(top)), (px.i(50), px.i(top + height))],
        BLACK.stroke_width(px.n(1)),
    ))
    .map_err(err)?;
    for v in bar_ticks(lo, hi) {
        let y = top + ((hi - v) / (hi - lo) * (height - 1) as f64).round() as i32;
        area.draw(&PathElement::new(
            [(px.i(50), px.i(y)), (px.i(55), px.i(y))],
            BLACK.stroke_width(px.n(1)),
        ))
        .map_err(err)?;
        let text = match (v == 0.0, lo == -hi && v > 0.0) {
            (true, _) => "0".to_string(),
            (false, true) => format!("+{}", super::figure::tick(v)),
            (false, false) => super::figure::tick(v),
        };
        super::rich::draw_at(area, &text, (px.i(58), px.i(y - 7)), &px.font(14.0))?;
    }
    Ok(top + height + 16)
}

/// The values a colour bar from `lo` to `hi` labels: both ends (the colour limits) and the
/// round values between them at a 1, 2 or 5 step giving four to eight labels, less any
/// round value so near an end that its label would overlap the end's.
pub fn bar_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = hi - lo;
    if !(span > 0.0 && span.is_finite()) {
        return vec![lo];
    }
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * mag)
        .find(|&s| span / s <= 6.5)
        .unwrap_or(10.0 * mag);
    let mut ticks = vec![lo];
    let mut k = (lo / step).ceil();
    while k * step <= hi {
        let v = k * step;
        if v - lo > 0.3 * step && hi - v > 0.3 * step {
            ticks.push(super::figure::snap_tick(v));
        }
        k += 1.0;
    }
    ticks.push(hi);
    ticks
}

/// White at `lo` to dark green at `hi`, grey where there is no value: the ramp of maps of
/// a fraction or a reduced statistic (one hue, so lightness alone carries the value).
pub fn green_ramp(v: Option<f64>, lo: f64, hi: f64) -> RGBColor {
    let Some(v) = v.filter(|v| v.is_finite()) else {
        return RGBColor(0xB0, 0xB0, 0xB0);
    };
    let t = ((v - lo) / (hi - lo)).clamp(0.0, 1.0);
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * t).round() as u8;
    RGBColor(mix(0xFF, 0x00), mix(0xFF, 0x44), mix(0xFF, 0x1B))
}

/// A period map of a 2-axis grid (or one slice of a bigger one, at index `slice` of the
/// other axes' combinations), zoomed to `ranges`: one cell per point coloured by class, with
/// a legend of class counts in the cells shown; cells where the coil current reverses
/// (`reversed[point]`) hatched.
pub fn period_map(
    plan: &Plan,
    (codes, reversed, bifurcations): (&[i32], &[bool], &[Drawn]),
    slice: u32,
    ranges: &[(String, f64, f64)],
    look: &Look,
    path: &Path,
) -> anyhow::Result<Vec<PathBuf>> {
    let grid = Grid::of_plan(plan, slice, "Period map")?.zoom(ranges)?;
    let palette = &look.palette;
    let shown = || {
        shown_cells(&grid)
            .filter(|&k| look.holds(k))
            .map(|k| codes[k as usize])
    };
    let counts = palette.counts(shown());
    let side = SidePanel {
        swatches: palette.legend(Some(&counts)),
        bar: None,
        notes: palette
            .other_periods(shown())
            .map(|p| format!("other periodic: {p}"))
            .into_iter()
            .collect(),
        caption: fixed_params_caption(plan),
    };
    let color = |i: u64| palette.color(codes[i as usize]);
    let marks = Marks {
        hatched: shown_cells(&grid).map(|k| reversed[k as usize]).collect(),
        contour: Vec::new(),
        bifurcations: bifurcation_marks(&grid, bifurcations),
    };
    let mut side = side;
    if marks.hatched.iter().any(|h| *h) {
        side.notes.push("hatched: the coil current reverses".into());
    }
    marked_grid_figure(&grid, 240, color, marks, side, look, path)
}
/// The forward sweep's bifurcations between cells of `g` shown, as segments in map
/// coordinates through the located value: along the first axis across the row's cell at
/// x = `at`, along the second across the column's cell at y = `at`. Neighbours' segments
/// join into the boundary curve.
fn bifurcation_marks(g: &Grid, found: &[Drawn]) -> Vec<(Segment, Kind)> {
    let (nx, ny) = (g.ax.count as u64, g.ay.count as u64);
    let (ex, ey) = (cell_edges(g.ax), cell_edges(g.ay));
    let mut out = Vec::new();
    for b in found.iter().filter(|b| !b.backward) {
        let Some(k) = b.from.checked_sub(g.base).filter(|&k| k < nx * ny) else {
            continue;
        };
        let (i, j) = ((k % nx) as usize, (k / nx) as usize);
        let seg = if b.axis == g.ax.name && g.xs.contains(&(i as u32 + 1)) {
            let x = map_coord(g.ax, b.at);
            [(x, ey[j]), (x, ey[j + 1])]
        } else if b.axis == g.ay.name && g.ys.contains(&(j as u32 + 1)) {
            let y = map_coord(g.ay, b.at);
            [(ex[i], y), (ex[i + 1], y)]
        } else {
            continue;
        };
        if g.xs.contains(&(i as u32)) && g.ys.contains(&(j as u32)) {
            out.push((seg, b.kind));
        }
    }
    out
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
    abs_percentile98(values, 1e-6)
}

/// The 98th percentile of `|v|` over the finite values, at least `floor`; 1 for none: a
/// colour limit robust to a few outliers.
pub fn abs_percentile98(values: &[Option<f64>], floor: f64) -> f64 {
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
    a[(a.len() * 98 / 100).min(a.len() - 1)].max(floor)
}

/// A Lyapunov map of a 2-axis grid (slice `slice` of a bigger one), zoomed to `ranges`,
/// with a colour bar.
pub fn lyapunov_map(
    plan: &Plan,
    lle: &[Option<f64>],
    slice: u32,
    ranges: &[(String, f64, f64)],
    look: &Look,
    path: &Path,
) -> anyhow::Result<Vec<PathBuf>> {
    let grid = Grid::of_plan(plan, slice, "Largest Lyapunov exponent")?.zoom(ranges)?;
    let shown: Vec<Option<f64>> = shown_cells(&grid).map(|k| lle[k as usize]).collect();
    let lim = lyapunov_limit(&shown);
    let side = SidePanel {
        swatches: Vec::new(),
        bar: Some(ColorBar {
            lo: -lim,
            hi: lim,
            label: "λ₁ (1/τ)".into(),
            color: |v, _, hi| lyapunov_color(v, hi),
        }),
        notes: vec![
            "grey: diverged".into(),
            "colour limit: 98th percentile of |λ₁|".into(),
        ],
        caption: fixed_params_caption(plan),
    };
    let color = |i: u64| lyapunov_color(lle[i as usize], lim);
    grid_figure(&grid, 200, color, side, look, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_colour_bar_labels_its_ends_and_round_values_between() {
        assert_eq!(bar_ticks(0.0, 1.0), [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]);
        // A colour limit at a percentile: its ends, and round values not crowding them.
        let t = bar_ticks(-0.0373, 0.0373);
        assert_eq!(t, [-0.0373, -0.02, 0.0, 0.02, 0.0373]);
        let t = bar_ticks(3.2, 41.7);
        assert_eq!(t, [3.2, 10.0, 20.0, 30.0, 41.7]);
        assert!((4..=9).contains(&bar_ticks(0.0, 7.3e-5).len()));
        assert_eq!(bar_ticks(1.0, 1.0), [1.0]);
    }

    #[test]
    fn the_green_ramp_runs_white_to_green_and_greys_a_missing_value() {
        assert_eq!(green_ramp(Some(0.0), 0.0, 1.0), RGBColor(0xFF, 0xFF, 0xFF));
        assert_eq!(green_ramp(Some(1.0), 0.0, 1.0), RGBColor(0x00, 0x44, 0x1B));
        // 0.94 is not 1: the point of a continuous ramp over swatches.
        assert_ne!(
            green_ramp(Some(0.94), 0.0, 1.0),
            green_ramp(Some(1.0), 0.0, 1.0)
        );
        assert_eq!(
            green_ramp(None, 0.0, 1.0),
            green_ramp(Some(f64::NAN), 0.0, 1.0)
        );
    }
}
