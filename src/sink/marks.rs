//! The marks of located bifurcations (`bifurcations.csv`, [`crate::bifurcation`]): on
//! bifurcation diagrams a marker, one shape per type (period doubling a black dot, fold a
//! white triangle, Neimark–Sacker a black cross, grazing a white square, other a white
//! ring); on period maps a segment through the located value, one colour per type, cased in
//! black like a road on a map so that it reads over any class colour (period doubling white,
//! fold magenta, Neimark–Sacker gold, grazing cyan: light against dark, and apart in hue
//! for the common colour-vision deficiencies), other a thin grey line.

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

/// A segment in a chart's coordinates.
pub type Segment = [(f64, f64); 2];

/// A type's line colour on a map; `None` for an uncased thin line (other).
fn line_color(kind: Kind) -> Option<RGBColor> {
    match kind {
        Kind::PeriodDoubling => Some(WHITE),
        Kind::Fold => Some(RGBColor(0xFF, 0x00, 0xFF)),
        Kind::NeimarkSacker => Some(RGBColor(0xFF, 0xC8, 0x00)),
        Kind::Grazing => Some(RGBColor(0x00, 0xE5, 0xFF)),
        Kind::Other => None,
    }
}

/// Draw `kind`'s segment `seg`: its black casing (`casing`), or its line.
pub fn draw_segment<DB, CT>(
    area: &DrawingArea<DB, CT>,
    kind: Kind,
    seg: &[CT::From],
    casing: bool,
    px: Px,
) -> anyhow::Result<()>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
    CT: CoordTranslate,
    CT::From: Clone,
{
    let style = match (line_color(kind), casing) {
        (Some(_), true) => BLACK.stroke_width(px.n(4)),
        (Some(c), false) => c.stroke_width(px.n(2)),
        (None, true) => return Ok(()),
        (None, false) => RGBColor(0x80, 0x80, 0x80).stroke_width(px.n(1)),
    };
    area.draw(&PathElement::new(seg.to_vec(), style))
        .map_err(err)
}

/// `segments` joined into polylines, kind by kind, where one ends at another's end (a
/// boundary along cell edges is one line, not a segment an edge: one SVG element each).
pub fn chains(segments: &[(Segment, Kind)]) -> Vec<(Vec<(f64, f64)>, Kind)> {
    use std::collections::HashMap;
    let key = |p: (f64, f64)| (p.0.to_bits(), p.1.to_bits());
    let mut out = Vec::new();
    for kind in Kind::ALL {
        let segs: Vec<&Segment> = segments
            .iter()
            .filter(|s| s.1 == kind)
            .map(|s| &s.0)
            .collect();
        let mut at: HashMap<(u64, u64), Vec<usize>> = HashMap::new();
        for (i, s) in segs.iter().enumerate() {
            for p in s.iter() {
                at.entry(key(*p)).or_default().push(i);
            }
        }
        let mut used = vec![false; segs.len()];
        // The unused segment at `p`, and its other end.
        let next = |p: (f64, f64), used: &mut [bool]| {
            let i = *at.get(&key(p))?.iter().find(|&&i| !used[i])?;
            used[i] = true;
            let s = segs[i];
            Some(if key(s[0]) == key(p) { s[1] } else { s[0] })
        };
        for i in 0..segs.len() {
            if used[i] {
                continue;
            }
            used[i] = true;
            let mut line = std::collections::VecDeque::from(segs[i].to_vec());
            while let Some(p) = next(*line.back().expect("two points"), &mut used) {
                line.push_back(p);
            }
            while let Some(p) = next(*line.front().expect("two points"), &mut used) {
                line.push_front(p);
            }
            out.push((line.into(), kind));
        }
    }
    out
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

/// The legend of the map segments of the types among `kinds` (with their counts), from
/// height `y` of a side panel; returns the height below it.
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
        let seg = [(px.i(10), px.i(y + 9)), (px.i(30), px.i(y + 9))];
        for casing in [true, false] {
            draw_segment(area, k, &seg, casing, px)?;
        }
        let text = format!("{} ({n})", label(k));
        super::rich::draw_at(area, &text, (px.i(38), px.i(y + 2)), &px.font(15.0))?;
        y += 26;
    }
    Ok(y)
}
