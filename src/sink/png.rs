//! Drawing figures: bifurcation diagrams (1-axis scans) and the pairs figure of a sample,
//! each a [`Figure`] saved as PNG and SVG by [`super::figure::save`]; maps are
//! [`super::map`]'s.
//!
//! Plots are always made from a scan directory's files ([`crate::jobs::plot`]), never from engine
//! memory, so `rotorsweep plot DIR` re-makes exactly what `scan` made. The DejaVu Sans font
//! is compiled in (crate `dejavu`) and registered with plotters' ab_glyph backend: no system
//! fontconfig, same pixels everywhere ([`super::figure::init_fonts`]). Layout: title on top, panels stacked on one x scale,
//! the parameter footer last, so it never sits between panels.

use std::ops::Range;
use std::path::{Path, PathBuf};

use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::figure::{
    draw_axes, draw_descs, draw_swatches, draw_wrapped, err, save, symbol, tick, Figure, Look, Px,
    BACKWARD_COLOR,
};
use super::marks::{draw_mark, label};
use crate::bifurcation::Kind;
use crate::model::{PARAM_NAMES, STATE_NAMES};
use crate::plan::{Axis, Plan, StartMode};

/// The fixed parameters and how points start, for footers: every parameter not on an axis
/// or in a point list, as symbols, then the start mode with the sweep direction.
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
        .map(|(i, n)| format!("{} = {}", symbol(n), tick(plan.params.get(i))))
        .collect();
    let sweep = |a: &Axis| {
        let (from, to) = (a.value(0), a.value(a.count - 1));
        let way = if to >= from {
            "increasing"
        } else {
            "decreasing"
        };
        format!("{} {from} → {to}, {way}", symbol(&a.name))
    };
    parts.push(match plan.start {
        StartMode::Fresh => "fresh start at every point".into(),
        StartMode::Continuation => format!("continuation: {}", sweep(&plan.axes[0])),
        StartMode::Both => format!("continuation forward ({}) and back", sweep(&plan.axes[0])),
    });
    if plan.multi_start() {
        parts.push(format!("{} starts/point", plan.n_starts()));
    }
    parts.join("  ")
}

/// What a bifurcation diagram plots: (swept value, coordinate value) pairs of the forward
/// (or only) sweep and of the backward sweep of `--continuation both`, the (swept value,
/// period code) of each point for the class strip, and the curve panels under it (the
/// exponent with `--lyapunov`, each `plot --metric`).
pub struct Series<'a> {
    pub forward: &'a [(f64, f64)],
    pub backward: &'a [(f64, f64)],
    pub band: &'a [(f64, i32)],
    /// The backward sweep's (swept value, period code) of `--continuation both`: a second
    /// class strip (empty otherwise).
    pub band_back: &'a [(f64, i32)],
    pub panels: &'a [Panel],
    /// The forward sweep's located bifurcations (`--floquet`): a line and a marker each.
    pub marks: &'a [(f64, Kind)],
}

/// A curve under a bifurcation diagram, on its x scale: (swept value, value) of each point
/// that has one, and the y label.
pub struct Panel {
    pub label: String,
    pub curve: Vec<(f64, f64)>,
}

/// The sizes in pixels of the diagram's and its panels' x and y label areas.
fn label_areas(px: Px) -> (u32, u32) {
    (px.n(44), px.n(Y_LABEL_W) - px.n(12))
}

/// Heights (100 dpi) of the bifurcation figure's fixed rows.
const STRIP_H: u32 = 34;
const STRIP_LEGEND_H: u32 = 30;
const PANEL_H: u32 = 210;
const FOOTER_H: u32 = 48;

/// A bifurcation diagram of `series`, optionally enlarged to `range` of the swept axis;
/// written as `path` (PNG) and its SVG. An enlargement with no point in it is an error.
pub fn bifurcation(
    plan: &Plan,
    coord: usize,
    series: &Series,
    range: Option<(f64, f64)>,
    look: &Look,
    path: &Path,
) -> anyhow::Result<Vec<PathBuf>> {
    let axis = &plan.axes[0];
    let (lo, hi) = (axis.start.min(axis.stop), axis.start.max(axis.stop));
    let (x0, x1) = range.unwrap_or((lo, hi));
    if let Some((a, b)) = range {
        if !series.band.iter().any(|(x, _)| *x >= a && *x <= b) {
            return Err(crate::InputError::new(format!(
                "--zoom {a}:{b}: no point of {} in it (the data span {lo}..{hi})",
                axis.name
            ))
            .into());
        }
    }
    let pad_x = if x1 > x0 { 0.0 } else { 0.5 };
    let (x0, x1) = (x0 - pad_x, x1 + pad_x);
    let inside = |x: f64| x >= x0 && x <= x1;
    let (mut y0, mut y1) = series
        .forward
        .iter()
        .chain(series.backward)
        .filter(|(x, _)| inside(*x))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &(_, y)| {
            (a.min(y), b.max(y))
        });
    if !y0.is_finite() {
        (y0, y1) = (-1.0, 1.0);
    }
    let pad = ((y1 - y0) * 0.04).max(1e-3);
    let dx = if axis.count > 1 {
        (axis.stop - axis.start).abs() / (axis.count - 1) as f64
    } else {
        1.0
    };
    let fig = Bifurcation {
        plan,
        coord,
        s: series,
        x: x0..x1,
        y: (y0 - pad)..(y1 + pad),
        dx,
        look,
    };
    save(&fig, look, path)
}

/// A bifurcation diagram, resolved: data, ranges, cell width of the class strip.
struct Bifurcation<'a> {
    plan: &'a Plan,
    coord: usize,
    s: &'a Series<'a>,
    x: Range<f64>,
    y: Range<f64>,
    dx: f64,
    look: &'a Look,
}

impl Figure for Bifurcation<'_> {
    fn size(&self) -> (u32, u32) {
        (1400, 850 + PANEL_H * self.s.panels.len() as u32)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, px: Px) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let h = root.dim_in_pixel().1;
        let panel_h = px.n(PANEL_H);
        let panels_h = panel_h * self.s.panels.len() as u32;
        let strips = 1 + !self.s.band_back.is_empty() as u32;
        let fixed = px.n(STRIP_H) * strips + px.n(STRIP_LEGEND_H) + panels_h + px.n(FOOTER_H);
        let (main, rest) = root.split_vertically(h.saturating_sub(fixed).max(px.n(200)));
        let (strip, mut rest) = rest.split_vertically(px.n(STRIP_H));
        self.draw_main(&main, px)?;
        let both = !self.s.band_back.is_empty();
        let label = if both { "class (fwd)" } else { "class" };
        self.draw_strip(&strip, (self.s.band, label), px)?;
        if both {
            let (back, below) = rest.split_vertically(px.n(STRIP_H));
            self.draw_strip(&back, (self.s.band_back, "class (bwd)"), px)?;
            rest = below;
        }
        let (legend, mut rest) = rest.split_vertically(px.n(STRIP_LEGEND_H));
        self.draw_strip_legend(&legend, px)?;
        for panel in self.s.panels {
            let (area, below) = rest.split_vertically(panel_h);
            self.draw_panel(&area, panel, px)?;
            rest = below;
        }
        let footer = rest;
        draw_wrapped(
            &footer,
            px,
            &fixed_params_caption(self.plan),
            "  ",
            (12, 8),
            (190, 12.0),
        )?;
        Ok(())
    }
}

/// Left margin of every panel of a bifurcation figure (room for the y labels).
const Y_LABEL_W: u32 = 72;

impl Bifurcation<'_> {
    fn inside(&self, x: f64) -> bool {
        self.x.contains(&x) || x == self.x.end
    }

    fn draw_main<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        px: Px,
    ) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let axis = &self.plan.axes[0];
        let coord = symbol(STATE_NAMES[self.coord]);
        let title = format!(
            "Bifurcation diagram: {coord} at the Poincaré section vs {}",
            symbol(&axis.name)
        );
        let area = &super::rich::titled(area, &title, &px.font(22.0))?;
        let mut chart = ChartBuilder::on(area)
            .margin(px.n(12))
            .margin_bottom(px.n(4))
            .x_label_area_size(label_areas(px).0)
            .y_label_area_size(label_areas(px).1)
            .build_cartesian_2d(self.x.clone(), self.y.clone())
            .map_err(err)?;
        let descs = (&symbol(&axis.name)[..], &coord[..]);
        draw_axes(&mut chart, area, px, descs, 14.0, label_areas(px))?;
        let dot = px.n(1);
        chart
            .draw_series(
                self.s
                    .forward
                    .iter()
                    .filter(|(x, _)| self.inside(*x))
                    .map(|&(x, y)| Circle::new((x, y), dot, BLACK.mix(0.6).filled())),
            )
            .map_err(err)?;
        if !self.s.backward.is_empty() {
            chart
                .draw_series(
                    self.s
                        .backward
                        .iter()
                        .filter(|(x, _)| self.inside(*x))
                        .map(|&(x, y)| Circle::new((x, y), dot, BACKWARD_COLOR.mix(0.6).filled())),
                )
                .map_err(err)?;
        }
        let marks = self.s.marks.iter().filter(|(x, _)| self.inside(*x));
        let (y0, y1) = (self.y.start, self.y.end);
        for &(x, kind) in marks {
            let line = PathElement::new(vec![(x, y0), (x, y1)], BLACK.mix(0.35));
            chart.plotting_area().draw(&line).map_err(err)?;
            draw_mark(chart.plotting_area(), kind, ((x, y1), 5), px)?;
        }
        Ok(())
    }

    /// A class strip (one bar per point of `band`, on the diagram's x scale), labelled.
    fn draw_strip<DB: DrawingBackend>(
        &self,
        strip: &DrawingArea<DB, Shift>,
        (band, label): (&[(f64, i32)], &str),
        px: Px,
    ) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let palette = &self.look.palette;
        let dx = self.dx;
        super::rich::draw_at(strip, label, (px.i(4), px.i(8)), &px.font(13.0))?;
        let mut chart = ChartBuilder::on(strip)
            .margin_left(px.n(Y_LABEL_W))
            .margin_right(px.n(12))
            .margin_top(px.n(2))
            .margin_bottom(px.n(2))
            .build_cartesian_2d(self.x.clone(), 0.0..1.0)
            .map_err(err)?;
        chart
            .draw_series(band.iter().filter(|(x, _)| self.inside(*x)).map(|&(x, c)| {
                Rectangle::new(
                    [(x - dx / 2.0, 0.0), (x + dx / 2.0, 1.0)],
                    palette.color(c).filled(),
                )
            }))
            .map_err(err)?;
        Ok(())
    }

    /// The legend row under the class strip: the classes the strip shows, then (both-way
    /// sweeps) the sweeps' dot colours, in the legend row rather than over the data.
    fn draw_strip_legend<DB: DrawingBackend>(
        &self,
        legend: &DrawingArea<DB, Shift>,
        px: Px,
    ) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let palette = &self.look.palette;
        let band = self.s.band;
        let mut present = vec![0u64; palette.len()];
        for &(_, c) in band.iter().filter(|(x, _)| self.inside(*x)) {
            present[palette.bucket(c)] += 1;
        }
        let mut x = px.i(Y_LABEL_W as i32);
        let y = px.i(6);
        for (k, (c, label)) in palette.legend(None).into_iter().enumerate() {
            if present[k] == 0 {
                continue;
            }
            let r = [(x, y), (x + px.i(16), y + px.i(16))];
            legend.draw(&Rectangle::new(r, c.filled())).map_err(err)?;
            legend
                .draw(&Rectangle::new(r, BLACK.stroke_width(px.n(1))))
                .map_err(err)?;
            let label = if k == palette.len() - 3 {
                let shown = band.iter().filter(|(x, _)| self.inside(*x)).map(|b| b.1);
                let others = palette.other_periods(shown).unwrap_or_default();
                format!("{label} ({others})")
            } else {
                label
            };
            let width = label.chars().count() as i32 * 8 + 40;
            super::rich::draw_at(legend, &label, (x + px.i(21), y + px.i(1)), &px.font(13.0))?;
            x += px.i(width);
        }
        for k in Kind::ALL {
            if !self.s.marks.iter().any(|m| m.1 == k && self.inside(m.0)) {
                continue;
            }
            x += px.i(12);
            draw_mark(legend, k, ((x + px.i(6), y + px.i(8)), 5), px)?;
            let text = label(k);
            super::rich::draw_at(legend, text, (x + px.i(16), y + px.i(1)), &px.font(13.0))?;
            x += px.i(text.chars().count() as i32 * 8 + 24);
        }
        if !self.s.backward.is_empty() {
            for (c, label) in [(BLACK, "forward sweep"), (BACKWARD_COLOR, "backward sweep")] {
                x += px.i(12);
                legend
                    .draw(&Circle::new(
                        (x + px.i(6), y + px.i(8)),
                        px.n(5),
                        c.filled(),
                    ))
                    .map_err(err)?;
                super::rich::draw_at(legend, label, (x + px.i(16), y + px.i(1)), &px.font(13.0))?;
                x += px.i(label.len() as i32 * 8 + 24);
            }
        }
        Ok(())
    }

    /// A curve panel on the diagram's x scale, its y range holding 0 (drawn as a line).
    fn draw_panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        panel: &Panel,
        px: Px,
    ) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let curve = &panel.curve;
        let ys: Vec<f64> = curve
            .iter()
            .filter(|(x, _)| self.inside(*x))
            .map(|c| c.1)
            .collect();
        let lo = ys.iter().copied().fold(0.0f64, f64::min);
        let hi = ys.iter().copied().fold(0.0f64, f64::max);
        let pad = ((hi - lo) * 0.08).max(1e-4);
        let mut lc = ChartBuilder::on(area)
            .margin_left(px.n(12))
            .margin_right(px.n(12))
            .margin_top(px.n(8))
            .x_label_area_size(label_areas(px).0)
            .y_label_area_size(label_areas(px).1)
            .build_cartesian_2d(self.x.clone(), (lo - pad)..(hi + pad))
            .map_err(err)?;
        draw_axes(
            &mut lc,
            area,
            px,
            (&symbol(&self.plan.axes[0].name), &panel.label),
            12.0,
            label_areas(px),
        )?;
        let (x0, x1) = (self.x.start, self.x.end);
        lc.draw_series(LineSeries::new([(x0, 0.0), (x1, 0.0)], BLACK.mix(0.4)))
            .map_err(err)?;
        lc.draw_series(LineSeries::new(
            curve.iter().copied().filter(|(x, _)| self.inside(*x)),
            RGBColor(0xB2, 0x18, 0x2B).stroke_width(px.n(2)),
        ))
        .map_err(err)?;
        Ok(())
    }
}

/// The pairs figure of a sample: for every pair (i < j) of `axes` (name, whether it was
/// sampled on a log scale), a panel of the points' (value i, value j) dots coloured by
/// period code, in the lower triangle; the legend of the classes that occur on the right.
/// The commonest class is drawn first and lighter, so the rarer ones stay in sight.
pub fn pairs_figure(
    axes: &[(String, bool)],
    points: &[(Vec<f64>, i32)],
    look: &Look,
    path: &Path,
) -> anyhow::Result<Vec<PathBuf>> {
    save(&Pairs { axes, points, look }, look, path)
}

/// A log axis's labels from `lo` to `hi`: 1, 2 and 5 times the decades (plotters' own
/// give only the decades, two on a one-decade sample), just the decades past three of them.
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let decades = (hi / lo).log10();
    let steps: &[f64] = if decades > 3.0 {
        &[1.0]
    } else {
        &[1.0, 2.0, 5.0]
    };
    let mut out = Vec::new();
    let mut e = lo.log10().floor() as i32;
    while 10f64.powi(e) <= hi {
        for m in steps {
            let v = super::figure::snap_tick(m * 10f64.powi(e));
            if (lo..=hi).contains(&v) {
                out.push(v);
            }
        }
        e += 1;
    }
    out
}

struct Pairs<'a> {
    axes: &'a [(String, bool)],
    points: &'a [(Vec<f64>, i32)],
    look: &'a Look,
}

impl Pairs<'_> {
    /// The value range of column `k`, padded by 3 % (of its logarithm on a log axis).
    fn extent(&self, k: usize) -> Range<f64> {
        let v = self.points.iter().map(|p| p.0[k]);
        let lo = v.clone().fold(f64::INFINITY, f64::min);
        let hi = v.fold(f64::NEG_INFINITY, f64::max);
        if self.axes[k].1 && lo > 0.0 {
            let pad = ((hi / lo).powf(0.03)).max(1.0 + 1e-9);
            return (lo / pad)..(hi * pad);
        }
        let pad = ((hi - lo) * 0.03).max(1e-9);
        (lo - pad)..(hi + pad)
    }

    /// The points in drawing order: the buckets by count, commonest first.
    fn in_drawing_order(&self) -> Vec<&(Vec<f64>, i32)> {
        let palette = &self.look.palette;
        let counts = palette.counts(self.points.iter().map(|(_, c)| *c));
        let mut order: Vec<&(Vec<f64>, i32)> = self.points.iter().collect();
        order.sort_by_key(|(_, c)| std::cmp::Reverse(counts[palette.bucket(*c)]));
        order
    }

    /// One panel: column `col` across, `row` up, each on its own scale.
    fn panel<DB: DrawingBackend, X, Y>(
        &self,
        area: &DrawingArea<DB, Shift>,
        px: Px,
        (col, row): (usize, usize),
        (x, y): (X, Y),
    ) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
        X: AsRangedCoord<Value = f64>,
        Y: AsRangedCoord<Value = f64>,
        X::CoordDescType: ValueFormatter<f64>,
        Y::CoordDescType: ValueFormatter<f64>,
    {
        let d = self.axes.len();
        let x_area = px.n(if row == d - 1 { 34 } else { 14 });
        let y_area = px.n(if col == 0 { 48 } else { 14 });
        let mut chart = ChartBuilder::on(area)
            .margin(px.n(6))
            .x_label_area_size(x_area)
            .y_label_area_size(y_area)
            .build_cartesian_2d(x, y)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .label_style(px.font(11.0))
            .x_labels(4)
            .y_labels(4)
            .x_label_formatter(&|v| tick(*v))
            .y_label_formatter(&|v| tick(*v))
            .draw()
            .map_err(err)?;
        let desc = |k: usize, shown: bool| {
            if shown {
                symbol(&self.axes[k].0)
            } else {
                String::new()
            }
        };
        let descs = (desc(col, row == d - 1), desc(row, col == 0));
        let plot = (chart.plotting_area(), area);
        draw_descs(plot, px, (&descs.0, &descs.1), 13.0, (x_area, y_area))?;
        let palette = &self.look.palette;
        let order = self.in_drawing_order();
        let first = order.first().map(|(_, c)| palette.bucket(*c));
        let r = px.n(2);
        chart
            .draw_series(order.iter().map(|(v, c)| {
                let colour = palette.color(*c);
                let style = match Some(palette.bucket(*c)) == first {
                    true => colour.mix(0.45).filled(),
                    false => colour.filled(),
                };
                Circle::new((v[col], v[row]), r, style)
            }))
            .map_err(err)?;
        Ok(())
    }
}

impl Figure for Pairs<'_> {
    fn size(&self) -> (u32, u32) {
        let d = self.axes.len() as u32;
        (220 * (d - 1) + 220, 220 * (d - 1) + 50)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, px: Px) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let (axes, points) = (self.axes, self.points);
        let d = axes.len();
        let w = root.dim_in_pixel().0;
        let (plots, legend) = root.split_horizontally(w.saturating_sub(px.n(220)));
        let cells = plots.margin(px.n(20), 0, 0, 0).split_evenly((d - 1, d - 1));
        for row in 1..d {
            for col in 0..row {
                let area = &cells[(row - 1) * (d - 1) + col];
                let (x, y) = (self.extent(col), self.extent(row));
                let log = |r: Range<f64>| {
                    let keys = log_ticks(r.start, r.end);
                    r.log_scale().with_key_points(keys)
                };
                let at = (col, row);
                match (axes[col].1, axes[row].1) {
                    (false, false) => self.panel(area, px, at, (x, y))?,
                    (true, false) => self.panel(area, px, at, (log(x), y))?,
                    (false, true) => self.panel(area, px, at, (x, log(y)))?,
                    (true, true) => self.panel(area, px, at, (log(x), log(y)))?,
                }
            }
        }
        let palette = &self.look.palette;
        let counts = palette.counts(points.iter().map(|(_, c)| *c));
        draw_swatches(&legend, px, &palette.legend(Some(&counts)), 30)?;
        Ok(())
    }
}
