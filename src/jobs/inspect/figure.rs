//! `inspect.png` / `inspect.svg`: a title with the class and the exponent, a legend row,
//! and six panels: the journal and disk orbits and the Poincaré map at equal aspect (a
//! circle stays a circle), the spectrum of xJ, the contact force over the recorded periods
//! and the shaft's bending in the frame rotating with it (with the orbit metrics).
//!
//! Each orbit panel is fitted to its data, padded, then widened along the shorter side so
//! that one unit is as many pixels across as up; the clearance circle is drawn where it
//! falls, so a small orbit fills its panel instead of a corner of the circle. Legends sit in
//! the title rows, never over data.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::point::Inspection;
use crate::classify::{refined_class, Class};
use crate::engine::metrics::rotating_bending;
use crate::model::{Params, State, PARAM_NAMES};
use crate::sink::figure::{draw_axes, err, symbol, tick, Figure, Px};

/// The figure of one inspection.
pub struct InspectFigure<'a> {
    pub params: &'a Params,
    pub ins: &'a Inspection,
    pub transient: u32,
    /// Where the point comes from (a scan's cell), if anywhere.
    pub origin: Option<&'a str>,
    /// Splits a non-synchronous point with an exponent into chaotic and quasi-periodic.
    pub chaos_threshold: f64,
}

const ORANGE: RGBColor = RGBColor(0xD5, 0x5E, 0x00);
/// Orbit lines: dark grey, so the clearance circle stands out.
const ORBIT: RGBColor = RGBColor(0x55, 0x55, 0x55);
/// Height (100 dpi) of the title rows, and of a row of two panels.
const HEAD_H: u32 = 104;
const ROW_H: u32 = 598;

impl Figure for InspectFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1400, HEAD_H + 3 * ROW_H)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, px: Px) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let (top, bottom) = root.split_vertically(px.n(HEAD_H));
        self.draw_head(&top, px)?;
        let panels = bottom.split_evenly((3, 2));
        let (ins, c) = (self.ins, self.params.clearance);
        // One pixel at 100 dpi: plotters' wider lines break up along an orbit's short
        // segments (tried at 2: dashes), so a column-width figure wants `--dpi 300`.
        let line = Mark::Line(1);
        let j = "Journal orbit (x_J, y_J)";
        orbit_panel(&panels[0], px, j, &coords(&ins.series, 2, 3), line, Some(c))?;
        // The clearance bounds the journal, not the disk: no circle there.
        let d = "Disk orbit (x_D, y_D)";
        orbit_panel(&panels[1], px, d, &coords(&ins.series, 0, 1), line, None)?;
        let p = "Poincaré map: section hits (x_J, y_J)";
        orbit_panel(
            &panels[2],
            px,
            p,
            &coords(&ins.hits, 2, 3),
            Mark::Dots,
            Some(c),
        )?;
        spectrum_panel(&panels[3], px, &ins.spectrum)?;
        contact_panel(&panels[4], px, self.params, ins)?;
        let bent = bending_series(ins);
        let r = ins.metrics.map_or(String::new(), |m| {
            format!(", reversal {}", tick(m.bending_reversal))
        });
        let b = format!("Shaft bending, rotating frame (b_x, b_y){r}");
        let bent = Orbit {
            xy: bent,
            axes: ("b_x (rotating)".into(), "b_y (rotating)".into()),
        };
        orbit_panel(&panels[5], px, &b, &bent, line, None)
    }
}

/// How an orbit panel draws its points: dots (section hits), or a line this wide at 100 dpi.
#[derive(Debug, Clone, Copy)]
enum Mark {
    Dots,
    Line(u32),
}

/// Points of an orbit panel and its axis labels.
struct Orbit {
    xy: Vec<(f64, f64)>,
    axes: (String, String),
}

/// State components `(ix, iy)` of `pts`, labelled by their symbols.
fn coords(pts: &[State<f64>], ix: usize, iy: usize) -> Orbit {
    let name = |i: usize| symbol(crate::model::STATE_NAMES[i]);
    Orbit {
        xy: pts.iter().map(|s| (s[ix], s[iy])).collect(),
        axes: (name(ix), name(iy)),
    }
}

/// The bending of every state of the series in the rotating frame: state `i` is `i` steps
/// after a section, at shaft angle 2 pi i / N.
fn bending_series(ins: &Inspection) -> Vec<(f64, f64)> {
    let n = ins.n as usize;
    ins.series
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let a = std::f64::consts::TAU * (i % n) as f64 / n as f64;
            rotating_bending(&[s[0], s[1], s[2], s[3]], (a.cos(), a.sin()))
        })
        .collect()
}

/// Recorded periods the contact panel shows.
const CONTACT_PERIODS: usize = 8;

/// The normal contact force K (rho_J - c_a)^+ over the last recorded periods, with the
/// metrics in its title.
fn contact_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    px: Px,
    p: &Params,
    ins: &Inspection,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    // The last CONTACT_PERIODS periods: over hundreds the curve is a solid band.
    let n = ins.n as usize;
    let from = ins.series.len().saturating_sub(CONTACT_PERIODS * n + 1);
    let first = (from / n.max(1)) as f64;
    let force: Vec<(f64, f64)> = (ins.series.iter().enumerate().skip(from))
        .map(|(i, s)| {
            (
                i as f64 / n as f64,
                p.k * (s[2].hypot(s[3]) - p.clearance).max(0.0),
            )
        })
        .collect();
    let top = force.iter().map(|f| f.1).fold(0.0, f64::max).max(1e-6) * 1.08;
    let end = force.last().map_or(1.0, |f| f.0.max(1e-9));
    let title = match ins.metrics {
        Some(m) => format!(
            "Contact force: share {}, whirl {}, rub {}",
            tick(m.contact_share),
            tick(m.whirl_ratio),
            m.rub_label()
        ),
        None => "Contact force (diverged: no metrics)".into(),
    };
    let body = titled(area, px, &title)?;
    let mut ch = ChartBuilder::on(&body)
        .margin(px.n(MARGIN))
        .x_label_area_size(labels(px).0)
        .y_label_area_size(labels(px).1)
        .build_cartesian_2d(first..end, 0.0..top)
        .map_err(err)?;
    let x = format!("forcing periods recorded (the last {CONTACT_PERIODS})");
    draw_axes(&mut ch, &body, px, (&x, "K (ρ_J − cₐ)⁺"), 13.0, labels(px))?;
    ch.draw_series(LineSeries::new(force, ORANGE.stroke_width(px.n(2))))
        .map_err(err)?;
    Ok(())
}

impl InspectFigure<'_> {
    /// Title (parameters, class, exponent), the fixed parameters, then the legend row.
    fn draw_head<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        px: Px,
    ) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let (p, ins) = (self.params, self.ins);
        let class = match (ins.class, ins.lyapunov) {
            (Class::Periodic(n), _) => format!("period {n}"),
            (Class::NonSync, Some(Some(l))) => format!(
                "non-synchronous, {}",
                refined_class(ins.class, Some(l), self.chaos_threshold)
            ),
            (Class::NonSync, _) => "non-synchronous".into(),
            (Class::Diverged, _) => "diverged".into(),
        };
        let lle = match ins.lyapunov {
            Some(Some(l)) => format!(", λ₁ = {l:.5} /τ"),
            Some(None) => ", λ₁: none (diverged)".into(),
            None => String::new(),
        };
        // Values to 4 significant digits, as a figure's reader reads them.
        let title = format!(
            "Ω = {}, μ = {}, K = {}: {class}{lle}",
            tick(p.omega),
            tick(p.mu),
            tick(p.k)
        );
        crate::sink::rich::draw_at(area, &title, (px.i(20), px.i(8)), &px.font(22.0))?;
        let mut sub = format!(
            "{} RK4, N = {} steps/period, {} periods recorded after {} transient",
            ins.precision,
            ins.n,
            ins.hits.len(),
            self.transient
        );
        if let Some(o) = self.origin {
            sub = format!("{o};  {sub}");
        }
        crate::sink::rich::draw_at(area, &sub, (px.i(20), px.i(38)), &px.font(13.0))?;
        crate::sink::rich::draw_at(area, &fixed_params(p), (px.i(20), px.i(58)), &px.font(12.0))?;
        let y = px.i(86);
        let line = |x: i32, c: RGBColor| {
            PathElement::new([(px.i(x), y), (px.i(x + 24), y)], c.stroke_width(px.n(2)))
        };
        area.draw(&line(20, ORANGE)).map_err(err)?;
        let label = format!(
            "auxiliary bearing clearance {} = {}",
            symbol("clearance"),
            p.clearance
        );
        crate::sink::rich::draw_at(area, &label, (px.i(50), y - px.i(8)), &px.font(13.0))?;
        area.draw(&line(380, ORBIT)).map_err(err)?;
        crate::sink::rich::draw_at(area, "orbit", (px.i(410), y - px.i(8)), &px.font(13.0))?;
        area.draw(&Circle::new((px.i(492), y), px.n(3), BLACK.filled()))
            .map_err(err)?;
        crate::sink::rich::draw_at(
            area,
            "section hit (one per forcing period)",
            (px.i(502), y - px.i(8)),
            &px.font(13.0),
        )?;
        Ok(())
    }
}

/// Every parameter but the three in the title, as symbols.
fn fixed_params(p: &Params) -> String {
    PARAM_NAMES
        .iter()
        .enumerate()
        .skip(3)
        .map(|(i, n)| format!("{} = {}", symbol(n), tick(p.get(i))))
        .collect::<Vec<_>>()
        .join("   ")
}

/// A panel's title row drawn; the area under it.
fn titled<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    px: Px,
    title: &str,
) -> anyhow::Result<DrawingArea<DB, Shift>>
where
    DB::ErrorType: 'static,
{
    let (head, body) = area.split_vertically(px.n(TITLE_H));
    let at = (px.i(Y_LABELS as i32), px.i(6));
    crate::sink::rich::draw_at(&head, title, at, &px.font(17.0))?;
    Ok(body)
}

/// Chart layout of a panel (100 dpi): title row, margin, label areas.
const TITLE_H: u32 = 30;
const MARGIN: u32 = 10;
const X_LABELS: u32 = 40;
const Y_LABELS: u32 = 64;

/// The label areas' sizes in pixels, for [`draw_axes`].
fn labels(px: Px) -> (u32, u32) {
    (px.n(X_LABELS), px.n(Y_LABELS))
}

/// Ranges of `(x, y)` points at equal aspect for a plot of `w x h` pixels: the data's box,
/// padded by 8 % (a single point gets a box of 5 % of `c`), widened along the short side.
pub fn equal_aspect(pts: &[(f64, f64)], c: f64, (w, h): (u32, u32)) -> ((f64, f64), (f64, f64)) {
    let fold = |f: fn(&(f64, f64)) -> f64| {
        pts.iter()
            .map(f)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            })
    };
    let (mut x, mut y) = (fold(|p| p.0), fold(|p| p.1));
    if !x.0.is_finite() || !y.0.is_finite() {
        (x, y) = ((-c, c), (-c, c));
    }
    let span = ((x.1 - x.0).max(y.1 - y.0) * 0.08).max(c * 0.05);
    let (x, y) = ((x.0 - span, x.1 + span), (y.0 - span, y.1 + span));
    // Units per pixel: the larger of the two, then both axes get it.
    let upp = ((x.1 - x.0) / w.max(1) as f64).max((y.1 - y.0) / h.max(1) as f64);
    let widen = |(a, b): (f64, f64), px: u32| {
        let mid = (a + b) / 2.0;
        let half = upp * px as f64 / 2.0;
        (mid - half, mid + half)
    };
    (widen(x, w), widen(y, h))
}

/// An orbit (a line through its points, or dots) at equal aspect, with the auxiliary
/// bearing's clearance circle of radius `c` if given.
fn orbit_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    px: Px,
    title: &str,
    orbit: &Orbit,
    mark: Mark,
    clearance: Option<f64>,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let c = clearance.unwrap_or(0.5);
    let body = titled(area, px, title)?;
    let (w, h) = body.dim_in_pixel();
    let plot = (
        w.saturating_sub(2 * px.n(MARGIN) + px.n(Y_LABELS)),
        h.saturating_sub(2 * px.n(MARGIN) + px.n(X_LABELS)),
    );
    let xy = &orbit.xy;
    let (xr, yr) = equal_aspect(xy, c, plot);
    let mut ch = ChartBuilder::on(&body)
        .margin(px.n(MARGIN))
        .x_label_area_size(labels(px).0)
        .y_label_area_size(labels(px).1)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        .map_err(err)?;
    draw_axes(
        &mut ch,
        &body,
        px,
        (&orbit.axes.0, &orbit.axes.1),
        13.0,
        labels(px),
    )?;
    let circle = (0..=720).map(|d| {
        let a = (d as f64 / 2.0).to_radians();
        (c * a.cos(), c * a.sin())
    });
    let inside = |(x, y): &(f64, f64)| (xr.0..=xr.1).contains(x) && (yr.0..=yr.1).contains(y);
    // Only the visible arc: plotters does not clip a path to the plot.
    let arc: Vec<(f64, f64)> = circle
        .take(if clearance.is_some() { 721 } else { 0 })
        .collect();
    for run in arc.split(|p| !inside(p)).filter(|r| r.len() > 1) {
        ch.draw_series(LineSeries::new(
            run.iter().copied(),
            ORANGE.stroke_width(px.n(2)),
        ))
        .map_err(err)?;
    }
    match mark {
        Mark::Dots => {
            let r = px.n(3);
            ch.draw_series(xy.iter().map(|&p| Circle::new(p, r, BLACK.filled())))
                .map_err(err)?;
        }
        Mark::Line(w) => {
            // Points closer than the line's width apart dropped: they add nothing to the
            // line but SVG size (100k steps an orbit).
            let near = (xr.1 - xr.0) / plot.0.max(1) as f64 * w as f64;
            let mut last = (f64::INFINITY, f64::INFINITY);
            let kept = xy.iter().copied().filter(|&(x, y)| {
                let far = (x - last.0).hypot(y - last.1) >= near;
                if far {
                    last = (x, y);
                }
                far
            });
            let style = ORBIT.stroke_width(px.n(w));
            ch.draw_series(LineSeries::new(kept, style)).map_err(err)?;
        }
    }
    Ok(())
}

/// The spectrum of xJ up to 3 times the forcing frequency, log amplitude.
fn spectrum_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    px: Px,
    spectrum: &[(f64, f64)],
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let fmax = 3.0;
    let spec: Vec<(f64, f64)> = spectrum
        .iter()
        .filter(|(f, _)| *f <= fmax)
        .map(|&(f, a)| (f, a.max(1e-12).log10()))
        .collect();
    let (lo, hi) = spec
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &(_, a)| {
            (l.min(a), h.max(a))
        });
    let (lo, hi) = if lo.is_finite() {
        ((lo - 0.5).max(hi - 9.0), hi + 0.5)
    } else {
        (-12.0, 0.0)
    };
    let body = titled(area, px, "Spectrum of x_J (Hann window)")?;
    let mut ch = ChartBuilder::on(&body)
        .margin(px.n(MARGIN))
        .x_label_area_size(labels(px).0)
        .y_label_area_size(labels(px).1)
        .build_cartesian_2d(0.0..fmax, lo..hi)
        .map_err(err)?;
    draw_axes(
        &mut ch,
        &body,
        px,
        ("frequency / forcing frequency", "log₁₀ amplitude"),
        13.0,
        labels(px),
    )?;
    ch.draw_series(LineSeries::new(
        spec.iter().copied(),
        RGBColor(0x00, 0x72, 0xB2).stroke_width(px.n(2)),
    ))
    .map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn equal_aspect_gives_both_axes_the_same_scale() {
        let pts = [(0.0, 0.0), (1.0, 0.1), (0.5, -0.1)];
        let ((x0, x1), (y0, y1)) = super::equal_aspect(&pts, 0.5, (600, 300));
        let (ux, uy) = ((x1 - x0) / 600.0, (y1 - y0) / 300.0);
        assert!((ux - uy).abs() < 1e-12 * ux, "{ux} {uy}");
        assert!(x0 < 0.0 && x1 > 1.0 && y0 < -0.1 && y1 > 0.1);
        // A single point gets a small box around it, not a zero-width one.
        let ((a, b), _) = super::equal_aspect(&[(0.2, 0.2)], 0.5, (100, 100));
        assert!(b - a > 0.04 && a < 0.2 && b > 0.2);
    }
}
