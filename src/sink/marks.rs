//! The markers of located bifurcations (`bifurcations.csv`, [`crate::bifurcation`]) on
//! period maps and bifurcation diagrams, one shape per type so that they read over any
//! class colour and in grey: period doubling a black dot, fold a white triangle,
//! Neimark–Sacker a black cross, grazing a white square, other a white ring.

use plotters::coord::CoordTranslate;
use plotters::prelude::*;

use super::figure::{err, Px};
use crate::bifurcation::Kind;

/// The legend's words for a type.
pub fn label(kind: Kind) -> &'static str {
    match kind {
        Kind::PeriodDoubling => "period doubling",
        Kind::Fold => "fold",
        Kind::NeimarkSacker => "Neimark–Sacker",
        Kind::Grazing => "grazing",
        Kind::Other => "other change",
    }
}

/// A marker's radius in pixels at 1x: 5, or half a map cell on dense maps (a row of them then
/// reads as a curve, not a band).
pub fn radius(cells: u32) -> i32 {
    (450 / cells.max(1) as i32).clamp(2, 5)
}

/// Draw `kind`'s marker of radius `r` (at 1x) centred at `at` (in `area`'s coordinates).
pub fn draw_mark<DB, CT>(
    area: &DrawingArea<DB, CT>,
    kind: Kind,
    (at, r): (CT::From, i32),
    px: Px,
) -> anyhow::Result<()>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
    CT: CoordTranslate,
    CT::From: Clone,
{
    let r = px.i(r);
    let ink = BLACK.stroke_width(px.n(1));
    let o = || EmptyElement::at(at.clone());
    match kind {
        Kind::PeriodDoubling => area.draw(&(o() + Circle::new((0, 0), r, BLACK.filled()))),
        Kind::Fold => {
            let tri = vec![(0, -r), (r, r), (-r, r)];
            let outline = vec![(0, -r), (r, r), (-r, r), (0, -r)];
            area.draw(&(o() + Polygon::new(tri, WHITE.filled()) + PathElement::new(outline, ink)))
        }
        Kind::NeimarkSacker => {
            let bold = BLACK.stroke_width(px.n(2));
            area.draw(
                &(o()
                    + PathElement::new(vec![(-r, -r), (r, r)], bold)
                    + PathElement::new(vec![(-r, r), (r, -r)], bold)),
            )
        }
        Kind::Grazing => {
            let q = (r - 1).max(1);
            let sq = [(-q, -q), (q, q)];
            area.draw(&(o() + Rectangle::new(sq, WHITE.filled()) + Rectangle::new(sq, ink)))
        }
        Kind::Other => {
            let q = (r - 1).max(1);
            area.draw(&(o() + Circle::new((0, 0), q, WHITE.filled()) + Circle::new((0, 0), q, ink)))
        }
    }
    .map_err(err)
}

/// The legend of the types among `kinds` (with their counts), from height `y` of a side
/// panel; returns the height below it.
pub fn draw_legend<DB>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    px: Px,
    kinds: &[Kind],
    mut y: i32,
) -> anyhow::Result<i32>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    for k in Kind::ALL {
        let n = kinds.iter().filter(|&&x| x == k).count();
        if n == 0 {
            continue;
        }
        draw_mark(area, k, ((px.i(20), px.i(y + 9)), 5), px)?;
        let text = format!("{} ({n})", label(k));
        area.draw(&Text::new(text, (px.i(38), px.i(y + 2)), px.font(15.0)))
            .map_err(err)?;
        y += 26;
    }
    Ok(y)
}
