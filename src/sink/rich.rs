//! Labels with real subscripts. A figure's labels write a subscript as [`super::figure::symbol`]
//! does, `x_J`: an underscore, then one letter or digit not followed by another letter or
//! digit (so `x_J′`, `x_J(0)`, `ρ_J − cₐ`, `b_x`; never `bending_reversal`). Unicode has no capital
//! subscripts and plotters draws a string in one size, so [`draw`] lays a label out in runs:
//! the base text at its size, each subscript at [`SUB_SCALE`] of it and lowered by
//! [`SUB_DROP`] of it, one text element a run in the SVG as in the PNG.
//!
//! Plain text is one run, drawn exactly as plotters' `Text` would.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::FontTransform;

/// A drawing error as an `anyhow` error (`figure` re-exports it for every figure).
pub fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("drawing: {e:?}")
}

/// A subscript's size, as a fraction of the label's.
pub const SUB_SCALE: f64 = 0.72;
/// How much narrower a run is in a browser than plotters measures it: plotters lays text out
/// at a pixel height of `size` (DejaVu Sans: 1.1641 em from ascent to descent) but writes an
/// SVG's `font-size` as `size / 1.24` em; measured in chromium, "Journal orbit (x" is 101.3
/// px there against 108 measured.
const SVG_ADVANCE: f64 = 1.1641 / 1.24;
/// The space after a subscript, as a fraction of the label's size.
pub const SUB_GAP: f64 = 0.12;
/// How far a subscript's top sits below the base text's, as a fraction of the label's size.
pub const SUB_DROP: f64 = 0.42;

/// The runs of `text`: (text, whether it is a subscript).
pub fn runs(text: &str) -> Vec<(String, bool)> {
    let chars: Vec<char> = text.chars().collect();
    let mut out: Vec<(String, bool)> = Vec::new();
    let mut base = String::new();
    let mut k = 0;
    while k < chars.len() {
        let sub = chars[k] == '_'
            && chars.get(k + 1).is_some_and(|c| c.is_alphanumeric())
            && !chars.get(k + 2).is_some_and(|c| c.is_alphanumeric());
        if sub {
            if !base.is_empty() {
                out.push((std::mem::take(&mut base), false));
            }
            out.push((chars[k + 1].to_string(), true));
            k += 2;
        } else {
            base.push(chars[k]);
            k += 1;
        }
    }
    if !base.is_empty() || out.is_empty() {
        out.push((base, false));
    }
    out
}

/// `text` as it reads with its subscripts in line: `x_J` is `xJ`, for measuring and for
/// places (an HTML title, a CSV) that show plain text.
pub fn plain(text: &str) -> String {
    runs(text).into_iter().map(|r| r.0).collect()
}

/// Which way a label reads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Direction {
    /// Left to right.
    Across,
    /// Bottom to top (a y axis's description).
    Up,
}

/// Draw `text` on `area` at `at` in `font` and `color`, anchored at `pos` of its box (as
/// plotters anchors a `Text`), reading `dir`.
pub fn draw<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    at: (i32, i32),
    (font, color): (&FontDesc<'static>, RGBColor),
    pos: Pos,
    dir: Direction,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let runs = runs(text);
    let size = font.get_size();
    let sub_font = FontDesc::new(font.get_family(), size * SUB_SCALE, font.get_style());
    let width = |t: &str, f: &FontDesc| {
        let style = TextStyle::from(f.clone());
        area.estimate_text_size(t, &style).map(|d| d.0 as i32)
    };
    // Widths are of the ink: a subscript gets back the side bearing the next glyph needs.
    let mut widths = Vec::with_capacity(runs.len());
    for (t, sub) in &runs {
        let w = match sub {
            true => width(t, &sub_font).map_err(err)? + (size * SUB_GAP).round() as i32,
            false => width(t, font).map_err(err)?,
        };
        widths.push(w);
    }
    if std::any::type_name::<DB>().contains("SVGBackend") {
        for w in &mut widths {
            *w = (*w as f64 * SVG_ADVANCE).round() as i32;
        }
    }
    let total: i32 = widths.iter().sum();
    let h = size.round() as i32;
    // The box's top-left corner in text space (x along the text, y down across it).
    let start = match pos.h_pos {
        HPos::Left => 0,
        HPos::Center => -total / 2,
        HPos::Right => -total,
    };
    let top = match pos.v_pos {
        VPos::Top => 0,
        VPos::Center => -h / 2,
        VPos::Bottom => -h,
    };
    let mut along = start;
    for ((t, sub), w) in runs.iter().zip(&widths) {
        let (f, down) = match sub {
            true => (&sub_font, top + (size * SUB_DROP).round() as i32),
            false => (font, top),
        };
        let (x, y, transform) = match dir {
            Direction::Across => (at.0 + along, at.1 + down, FontTransform::None),
            Direction::Up => (at.0 + down, at.1 - along, FontTransform::Rotate270),
        };
        let style = TextStyle::from(f.clone())
            .color(&color)
            .transform(transform)
            .pos(Pos::new(HPos::Left, VPos::Top));
        area.draw(&Text::new(t.clone(), (x, y), style))
            .map_err(err)?;
        along += w;
    }
    Ok(())
}

/// Draw `text` with its top-left corner at `at`, in black: the common case.
pub fn draw_at<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    at: (i32, i32),
    font: &FontDesc<'static>,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let pos = Pos::new(HPos::Left, VPos::Top);
    draw(area, text, at, (font, BLACK), pos, Direction::Across)
}

/// `area` with `title` drawn centred along its top at `font`, and the area below it: what
/// a chart's caption does (plotters' `titled` after the chart's margin), with subscripts.
pub fn titled<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    font: &FontDesc<'static>,
) -> anyhow::Result<DrawingArea<DB, Shift>>
where
    DB::ErrorType: 'static,
{
    let style = TextStyle::from(font.clone());
    let (_, h) = area
        .estimate_text_size(&plain(title), &style)
        .map_err(err)?;
    let pad = (h / 2) as i32;
    let (w, _) = area.dim_in_pixel();
    let pos = Pos::new(HPos::Center, VPos::Top);
    let at = (w as i32 / 2, pad);
    draw(area, title, at, (font, BLACK), pos, Direction::Across)?;
    Ok(area.split_vertically(pad * 2 + h as i32).1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subscripts_are_one_letter_or_digit_after_an_underscore() {
        let r = |t: &str| runs(t);
        assert_eq!(r("x_J"), [("x".into(), false), ("J".into(), true)]);
        assert_eq!(
            r("y_D′ vs x_J(0)"),
            [
                ("y".into(), false),
                ("D".into(), true),
                ("′ vs x".into(), false),
                ("J".into(), true),
                ("(0)".into(), false)
            ]
        );
        // Column names stay as they are.
        assert_eq!(r("bending_reversal"), [("bending_reversal".into(), false)]);
        assert_eq!(r("max:coil_Current"), [("max:coil_Current".into(), false)]);
        assert_eq!(r("b_x (rotating)")[1], ("x".into(), true));
        assert_eq!(r(""), [(String::new(), false)]);
        assert_eq!(plain("K (ρ_J − cₐ)⁺"), "K (ρJ − cₐ)⁺");
    }
}
