//! What every figure shares: the look a user chooses ([`Look`]: `--size`, `--dpi`,
//! `--classes`), the class palette ([`Palette`]), math labels ([`symbol`]), tick labels
//! ([`tick`]), and [`save`], which draws a [`Figure`] twice, as PNG and SVG, each written
//! durably (`.partial`, fsync, rename).
//!
//! Sizes are in pixels at 100 dpi. `--dpi 300` renders the PNG three times as large with
//! every font, margin and line scaled with it (the same layout, sharper), and records the
//! resolution in the PNG's `pHYs` chunk; the SVG keeps the 100-dpi size (it is vector).
//!
//! Class colours are a colour-blind-safe palette (Okabe & Ito, "Color Universal Design",
//! 2008, then Paul Tol's wine), then light grey for the periods not listed, black for
//! non-synchronous and dark red for diverged points.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::outputs::write_durable;
use crate::plan::Coverage;
use crate::InputError;

static FONTS: Once = Once::new();

/// The figures' font, embedded (DejaVu Sans), and the family an SVG names: a viewer without
/// it falls back to its own sans-serif.
pub const FONT: &str = "DejaVu Sans, sans-serif";

/// Register the embedded font as plotters' [`FONT`] (once per process).
pub fn init_fonts() {
    FONTS.call_once(|| {
        for (style, bytes) in [
            (FontStyle::Normal, dejavu::sans::regular()),
            (FontStyle::Bold, dejavu::sans::bold()),
            (FontStyle::Oblique, dejavu::sans::oblique()),
            (FontStyle::Italic, dejavu::sans::oblique()),
        ] {
            // The font is compiled in: failing to parse it is a build defect.
            plotters::style::register_font(FONT, style, bytes)
                .unwrap_or_else(|_| panic!("embedded DejaVu font does not parse"));
        }
    });
}

/// Colours of the listed period groups, in order (Okabe–Ito). The default groups make P1,
/// P2, P4, P8 and P16 (a period-doubling cascade's neighbours) sky blue, orange, blue,
/// reddish purple and vermillion: apart under protan, deutan and tritan vision too
/// (`tests/palette.rs` measures it).
pub const GROUP_COLORS: [RGBColor; 8] = [
    RGBColor(0x56, 0xB4, 0xE9), // sky blue
    RGBColor(0xE6, 0x9F, 0x00), // orange
    RGBColor(0x00, 0x9E, 0x73), // bluish green
    RGBColor(0x00, 0x72, 0xB2), // blue
    RGBColor(0xF0, 0xE4, 0x42), // yellow
    RGBColor(0xCC, 0x79, 0xA7), // reddish purple
    RGBColor(0xD5, 0x5E, 0x00), // vermillion
    RGBColor(0x88, 0x22, 0x55), // wine
];
/// The backward sweep's hits (the forward ones are black): wine, the one colour the default
/// groups leave free.
pub const BACKWARD_COLOR: RGBColor = RGBColor(0x88, 0x22, 0x55);
/// Periods not listed by `--classes`.
pub const OTHER_COLOR: RGBColor = RGBColor(0xBB, 0xBB, 0xBB);
pub const NONSYNC_COLOR: RGBColor = RGBColor(0x00, 0x00, 0x00);
pub const DIVERGED_COLOR: RGBColor = RGBColor(0x7F, 0x00, 0x00);

/// Which periods get their own colour: groups of periods `lo..=hi`, in legend order; every
/// other period shares one grey.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Palette {
    groups: Vec<(u32, u32)>,
}

impl Default for Palette {
    /// P1, P2, P3, P4, P5–P7, P8, P16: the seed paper's classes.
    fn default() -> Self {
        Palette {
            groups: vec![(1, 1), (2, 2), (3, 3), (4, 4), (5, 7), (8, 8), (16, 16)],
        }
    }
}

impl std::str::FromStr for Palette {
    type Err = InputError;

    /// `1,2,4,8,16` or with ranges `1,2,3,4,5-7,8,16`: ascending, not overlapping, at most
    /// as many groups as [`GROUP_COLORS`].
    fn from_str(text: &str) -> Result<Self, InputError> {
        let bad = |why: &str| {
            InputError::new(format!(
                "--classes '{text}': {why}; allowed: up to {} ascending periods or ranges \
                 LO-HI of periods >= 1, e.g. 1,2,4,8,16 or 1,2,3-7",
                GROUP_COLORS.len()
            ))
        };
        let mut groups: Vec<(u32, u32)> = Vec::new();
        for part in text.split(',') {
            let part = part.trim().trim_start_matches(['P', 'p']);
            let (lo, hi) = match part.split_once('-') {
                Some((a, b)) => (a.trim().parse::<u32>(), b.trim().parse::<u32>()),
                None => (part.parse::<u32>(), part.parse::<u32>()),
            };
            let (Ok(lo), Ok(hi)) = (lo, hi) else {
                return Err(bad(&format!("'{part}' is not a period or range")));
            };
            if lo == 0 || hi < lo {
                return Err(bad(&format!("'{part}' is not a range of periods >= 1")));
            }
            if groups.last().is_some_and(|g| g.1 >= lo) {
                return Err(bad(&format!("'{part}' is not above the one before it")));
            }
            groups.push((lo, hi));
        }
        if groups.len() > GROUP_COLORS.len() {
            return Err(bad(&format!("{} groups", groups.len())));
        }
        Ok(Palette { groups })
    }
}

/// A legend entry: colour and label.
pub type Swatch = (RGBColor, String);

impl Palette {
    /// Number of legend buckets: the groups, other periods, non-synchronous, diverged.
    pub fn len(&self) -> usize {
        self.groups.len() + 3
    }

    pub fn is_empty(&self) -> bool {
        false
    }

    /// The bucket of a period code (p, 0 non-synchronous, -1 diverged).
    pub fn bucket(&self, code: i32) -> usize {
        let n = self.groups.len();
        match code {
            c if c > 0 => self
                .groups
                .iter()
                .position(|&(lo, hi)| (lo..=hi).contains(&(c as u32)))
                .unwrap_or(n),
            0 => n + 1,
            _ => n + 2,
        }
    }

    pub fn color(&self, code: i32) -> RGBColor {
        self.colors()[self.bucket(code)]
    }

    /// Colours of the buckets, in bucket order.
    pub fn colors(&self) -> Vec<RGBColor> {
        let mut c = GROUP_COLORS[..self.groups.len()].to_vec();
        c.extend([OTHER_COLOR, NONSYNC_COLOR, DIVERGED_COLOR]);
        c
    }

    /// Labels of the buckets: `P1`, `P5–P7`, `other periodic`, `non-synchronous`,
    /// `diverged`.
    pub fn labels(&self) -> Vec<String> {
        let mut l: Vec<String> = self.groups.iter().map(|&g| group_label(g)).collect();
        l.extend([
            "other periodic".into(),
            "non-synchronous".into(),
            "diverged".into(),
        ]);
        l
    }

    /// What the grey "other periodic" bucket holds, for periods up to `max_period`: `P3,
    /// P5–P7, P9–P32`, or `none` when the groups cover them all.
    pub fn others(&self, max_period: u32) -> String {
        let mut parts = Vec::new();
        let mut next = 1;
        for &(lo, hi) in self
            .groups
            .iter()
            .chain([(max_period + 1, max_period + 1)].iter())
        {
            let end = lo.min(max_period + 1);
            if next < end {
                parts.push(group_label((next, end - 1)));
            }
            next = next.max(hi + 1);
        }
        if parts.is_empty() {
            "none".into()
        } else {
            parts.join(", ")
        }
    }

    /// The legend of a figure: each bucket's swatch and label; with `counts` (per bucket)
    /// only the buckets that occur, each with its count.
    pub fn legend(&self, counts: Option<&[u64]>) -> Vec<Swatch> {
        self.colors()
            .into_iter()
            .zip(self.labels())
            .enumerate()
            .filter_map(|(k, (c, l))| match counts {
                Some(n) if n[k] == 0 => None,
                Some(n) => Some((c, format!("{l} ({})", n[k]))),
                None => Some((c, l)),
            })
            .collect()
    }

    /// Per bucket, how many of `codes` fall in it.
    pub fn counts(&self, codes: impl Iterator<Item = i32>) -> Vec<u64> {
        let mut n = vec![0u64; self.len()];
        for c in codes {
            n[self.bucket(c)] += 1;
        }
        n
    }

    /// The periods among `codes` that share the grey of "other periodic", as a legend note
    /// (`P9, P11`); `None` when none occurs.
    pub fn other_periods(&self, codes: impl Iterator<Item = i32>) -> Option<String> {
        let other = self.len() - 3;
        let found: std::collections::BTreeSet<i32> = codes
            .filter(|&c| c > 0 && self.bucket(c) == other)
            .collect();
        let names: Vec<String> = found.iter().map(|p| format!("P{p}")).collect();
        (!names.is_empty()).then(|| names.join(", "))
    }
}

fn group_label((lo, hi): (u32, u32)) -> String {
    match lo == hi {
        true => format!("P{lo}"),
        false => format!("P{lo}–P{hi}"),
    }
}

/// The math symbol of a parameter or state name, as a paper writes it: `omega` is `Ω`,
/// `xj` is `x_J`, `vxj` is `x_J′` (a velocity is the derivative in tau). Unknown names
/// come back as they are.
pub fn symbol(name: &str) -> String {
    let s = match name {
        "omega" => "Ω",
        "mu" => "μ",
        "k" => "K",
        "u" => "U",
        "w" => "W",
        "gamma" => "γ",
        "alpha" => "α",
        "zeta" => "ζ",
        // Unicode's subscript letters where it has them; no capital one exists, so x_J stays
        // as written and `sink::rich` draws it.
        "freq_ratio" => "ωₙ/ωᵣ",
        "p" => "P",
        "d" => "D",
        "clearance" => "cₐ",
        "xd" => "x_D",
        "yd" => "y_D",
        "xj" => "x_J",
        "yj" => "y_J",
        "vxd" => "x_D′",
        "vyd" => "y_D′",
        "vxj" => "x_J′",
        "vyj" => "y_J′",
        // An initial-state axis (`xj0`): the component at τ = 0.
        other => {
            return match other.strip_suffix('0') {
                Some(state) if crate::model::STATE_NAMES.contains(&state) => {
                    format!("{}(0)", symbol(state))
                }
                _ => other.to_string(),
            }
        }
    };
    s.to_string()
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
pub fn snap_tick(v: f64) -> f64 {
    if v.abs() < 1e-12 {
        return 0.0;
    }
    let p = 10f64.powi(3 - v.abs().log10().floor() as i32);
    (v * p).round() / p
}

/// How a figure looks, as the user chose.
#[derive(Debug, Clone, PartialEq)]
pub struct Look {
    /// Size in pixels at 100 dpi (each figure has its own default).
    pub size: Option<(u32, u32)>,
    /// Resolution of the PNG: its pixels are `size x dpi / 100`.
    pub dpi: u32,
    pub palette: Palette,
    /// The points a `--partial` view holds: every figure says so in a red banner (and the
    /// PNG in a `Comment` text chunk), and maps leave the other points' cells blank.
    pub coverage: Option<Coverage>,
}

/// The allowed `--dpi` and `--size` ranges.
pub const DPI_RANGE: (u32, u32) = (50, 600);
pub const SIZE_RANGE: (u32, u32) = (200, 8000);
/// Most pixels of one PNG (2^26, e.g. 8192 x 8192: a journal's full page at 600 dpi is a
/// quarter of it); an RGB canvas of more would take gigabytes.
pub const MAX_PIXELS: u64 = 1 << 26;

impl Default for Look {
    fn default() -> Self {
        Look {
            size: None,
            dpi: 100,
            palette: Palette::default(),
            coverage: None,
        }
    }
}

impl Look {
    /// Does the view hold plan point `point` (every point unless `--partial`)?
    pub fn holds(&self, point: u64) -> bool {
        self.coverage.as_ref().is_none_or(|c| c.holds(point))
    }

    /// The `--partial` label every figure carries, if any.
    pub fn banner(&self) -> Option<String> {
        self.coverage.as_ref().and_then(|c| c.label())
    }

    /// `--size WxH` and `--dpi`, checked.
    pub fn new(size: Option<&str>, dpi: u32, palette: Palette) -> Result<Look, InputError> {
        if !(DPI_RANGE.0..=DPI_RANGE.1).contains(&dpi) {
            return Err(InputError::new(format!(
                "--dpi {dpi}: allowed {}..={}",
                DPI_RANGE.0, DPI_RANGE.1
            )));
        }
        let size = size.map(parse_size).transpose()?;
        if let Some((w, h)) = size {
            let px = |s: u32| s as u64 * dpi as u64 / 100;
            if px(w) * px(h) > MAX_PIXELS {
                return Err(InputError::new(format!(
                    "--size {w}x{h} at --dpi {dpi}: a {} x {} pixel PNG; allowed at most \
                     {MAX_PIXELS} pixels (lower --size or --dpi)",
                    px(w),
                    px(h)
                )));
            }
        }
        Ok(Look {
            size,
            dpi,
            palette,
            coverage: None,
        })
    }
}

fn parse_size(text: &str) -> Result<(u32, u32), InputError> {
    let (lo, hi) = SIZE_RANGE;
    let bad = || {
        InputError::new(format!(
            "--size '{text}': expected WxH in pixels at 100 dpi, each {lo}..={hi}"
        ))
    };
    let (w, h) = text.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h) = (w.trim().parse::<u32>(), h.trim().parse::<u32>());
    match (w, h) {
        (Ok(w), Ok(h)) if (lo..=hi).contains(&w) && (lo..=hi).contains(&h) => Ok((w, h)),
        _ => Err(bad()),
    }
}

/// The scale of one rendering: every font size, margin and line width goes through it.
#[derive(Debug, Clone, Copy)]
pub struct Px(pub f64);

impl Px {
    /// A length of `n` pixels at 100 dpi.
    pub fn n(&self, n: u32) -> u32 {
        (n as f64 * self.0).round().max(1.0) as u32
    }

    /// A signed position of `n` pixels at 100 dpi.
    pub fn i(&self, n: i32) -> i32 {
        (n as f64 * self.0).round() as i32
    }

    /// The figure font at `size` points at 100 dpi.
    pub fn font(&self, size: f64) -> FontDesc<'static> {
        (FONT, size * self.0).into_font()
    }
}

/// A figure: its natural size, and how it draws itself on any backend at a scale.
pub trait Figure {
    /// Size in pixels at 100 dpi when the user gives no `--size`.
    fn size(&self) -> (u32, u32);

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, px: Px) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static;
}

/// A chart's 2-D f64 coordinates.
pub type Chart<'a, 'b, DB> = plotters::chart::ChartContext<
    'a,
    DB,
    plotters::coord::cartesian::Cartesian2d<
        plotters::coord::types::RangedCoordf64,
        plotters::coord::types::RangedCoordf64,
    >,
>;

/// The axes of every chart: no grid, [`tick`] labels at `label` points, and the two
/// descriptions at `label + 2` with real subscripts ([`super::rich`]), where plotters would
/// put them: the x one at the bottom of the x label area, the y one read upwards at the
/// left of the y label area; `on` is the area the chart was built on, `areas` the label
/// areas' sizes in pixels, as it was built with.
pub fn draw_axes<DB: DrawingBackend>(
    chart: &mut Chart<'_, '_, DB>,
    on: &DrawingArea<DB, Shift>,
    px: Px,
    descs: (&str, &str),
    label: f64,
    areas: (u32, u32),
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_mesh()
        .disable_mesh()
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .label_style(px.font(label))
        .draw()
        .map_err(err)?;
    draw_descs((chart.plotting_area(), on), px, descs, label + 2.0, areas)
}

/// An x and a y description outside `plot`, the plotting area of a chart built on `on`
/// whose label areas are `areas` (x below, y left) pixels: see [`draw_axes`]. They are
/// drawn on `on`: a drawing area keeps what it draws inside itself.
pub fn draw_descs<DB: DrawingBackend, C: plotters::coord::CoordTranslate>(
    (plot, on): (&DrawingArea<DB, C>, &DrawingArea<DB, Shift>),
    px: Px,
    (x_desc, y_desc): (&str, &str),
    size: f64,
    (x_area, y_area): (u32, u32),
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    use super::rich::{draw, Direction};
    let (x0, y0) = plot.get_base_pixel();
    let (bx, by) = on.get_base_pixel();
    let (x0, y0) = (x0 - bx, y0 - by);
    let (w, h) = plot.dim_in_pixel();
    let (w, h) = (w as i32, h as i32);
    let font = px.font(size);
    if !x_desc.is_empty() {
        let at = (x0 + w / 2, y0 + h + x_area as i32);
        let pos = Pos::new(HPos::Center, VPos::Bottom);
        draw(on, x_desc, at, (&font, BLACK), pos, Direction::Across)?;
    }
    if !y_desc.is_empty() {
        let at = (x0 - y_area as i32, y0 + h / 2);
        let pos = Pos::new(HPos::Center, VPos::Top);
        draw(on, y_desc, at, (&font, BLACK), pos, Direction::Up)?;
    }
    Ok(())
}

/// The cell colour of a point a `--partial` view does not hold.
pub const NOT_IN_VIEW: RGBColor = RGBColor(0xF2, 0xF2, 0xF2);

/// A drawing error as an `anyhow` error (defined with the label drawer, below this module).
pub use super::rich::err;

/// Draw `fig` as `png` and as the `.svg` beside it, each written durably; returns both
/// paths.
pub fn save(fig: &impl Figure, look: &Look, png: &Path) -> anyhow::Result<Vec<PathBuf>> {
    init_fonts();
    let (w, h) = look.size.unwrap_or_else(|| fig.size());
    let px = Px(look.dpi as f64 / 100.0);
    let (pw, ph) = (px.n(w), px.n(h));
    let mut rgb = vec![0u8; pw as usize * ph as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (pw, ph)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        fig.draw(&root, px)?;
        draw_banner(&root, px, look)?;
        root.present().map_err(err)?;
    }
    write_durable(png, &encode_png(&rgb, (pw, ph), look)?)?;
    let svg_path = png.with_extension("svg");
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        fig.draw(&root, Px(1.0))?;
        draw_banner(&root, Px(1.0), look)?;
        root.present().map_err(err)?;
    }
    // plotters-svg writes an embedded raster as `data:png`; the media type is `image/png`
    // (viewers stricter than a browser show nothing otherwise).
    let svg = svg.replace("href=\"data:png;base64,", "href=\"data:image/png;base64,");
    write_durable(&svg_path, svg.as_bytes())?;
    Ok(vec![png.to_path_buf(), svg_path])
}

/// The `--partial` label, in red in the bottom right corner (empty in every figure).
fn draw_banner<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    px: Px,
    look: &Look,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let Some(text) = look.banner() else {
        return Ok(());
    };
    let (w, h) = root.dim_in_pixel();
    let style = TextStyle::from(px.font(14.0))
        .color(&RED)
        .pos(Pos::new(HPos::Right, VPos::Bottom));
    let text = format!("{text}; other points blank");
    let at = (w as i32 - px.i(16), h as i32 - px.i(4));
    root.draw(&Text::new(text, at, style)).map_err(err)?;
    Ok(())
}

/// An RGB buffer as PNG bytes, with the resolution in `pHYs` (pixels per metre) and a
/// `--partial` label as a `Comment`.
fn encode_png(rgb: &[u8], (w, h): (u32, u32), look: &Look) -> anyhow::Result<Vec<u8>> {
    let dpi = look.dpi;
    let mut bytes = Vec::new();
    let mut enc = png::Encoder::new(&mut bytes, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let ppm = (dpi as f64 / 0.0254).round() as u32;
    enc.set_pixel_dims(Some(png::PixelDimensions {
        xppu: ppm,
        yppu: ppm,
        unit: png::Unit::Meter,
    }));
    if let Some(text) = look.banner() {
        enc.add_text_chunk("Comment".into(), text)?;
    }
    let mut w = enc.write_header()?;
    w.write_image_data(rgb)?;
    w.finish()?;
    Ok(bytes)
}

/// Swatches with labels from height `y` down, then `notes` (wrapped to `chars`), in a
/// side panel; returns the height below the last line.
pub fn draw_swatches<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    px: Px,
    items: &[Swatch],
    mut y: i32,
) -> anyhow::Result<i32>
where
    DB::ErrorType: 'static,
{
    for (c, label) in items {
        let r = [(px.i(10), px.i(y)), (px.i(30), px.i(y + 18))];
        area.draw(&Rectangle::new(r, c.filled())).map_err(err)?;
        area.draw(&Rectangle::new(r, BLACK.stroke_width(px.n(1))))
            .map_err(err)?;
        super::rich::draw_at(area, label, (px.i(38), px.i(y + 2)), &px.font(15.0))?;
        y += 28;
    }
    Ok(y)
}

/// Lines of text wrapped at `chars` characters on the separator `sep`, from height `y`
/// down at `size` points; returns the height below the last line.
pub fn draw_wrapped<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    px: Px,
    text: &str,
    sep: &str,
    (x, mut y): (i32, i32),
    (chars, size): (usize, f64),
) -> anyhow::Result<i32>
where
    DB::ErrorType: 'static,
{
    for line in wrap(text, sep, chars) {
        super::rich::draw_at(area, &line, (px.i(x), px.i(y)), &px.font(size))?;
        y += (size * 1.35).round() as i32;
    }
    Ok(y)
}

/// `text` split on `sep` into lines of at most `chars` characters (a longer word alone).
pub fn wrap(text: &str, sep: &str, chars: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut line = String::new();
    for word in text.split(sep).filter(|w| !w.is_empty()) {
        if !line.is_empty() && line.chars().count() + sep.len() + word.chars().count() > chars {
            lines.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line.push_str(sep);
        }
        line.push_str(word);
    }
    if !line.is_empty() {
        lines.push(line);
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_counted_legend_lists_only_what_occurs() {
        let p: Palette = "1,2,4,8,16".parse().unwrap();
        let codes = [1, 1, 3, 11, 3, 0, 2];
        let counts = p.counts(codes.iter().copied());
        assert_eq!(counts, vec![2, 1, 0, 0, 0, 3, 1, 0]);
        let labels: Vec<String> = p.legend(Some(&counts)).into_iter().map(|s| s.1).collect();
        assert_eq!(
            labels,
            [
                "P1 (2)",
                "P2 (1)",
                "other periodic (3)",
                "non-synchronous (1)"
            ]
        );
        assert_eq!(p.other_periods(codes.iter().copied()).unwrap(), "P3, P11");
        assert_eq!(p.other_periods([1, 2, 0, -1].into_iter()), None);
        // Without counts (a key to every colour) every bucket is listed.
        assert_eq!(p.legend(None).len(), p.len());
    }

    #[test]
    fn palette_parses_groups_and_names_the_rest() {
        let p: Palette = "1,2,4,8,16".parse().unwrap();
        assert_eq!(p.bucket(1), 0);
        assert_eq!(p.bucket(16), 4);
        assert_eq!(p.bucket(3), 5, "other");
        assert_eq!(p.bucket(0), 6);
        assert_eq!(p.bucket(-1), 7);
        assert_eq!(p.others(32), "P3, P5–P7, P9–P15, P17–P32");
        let d = Palette::default();
        assert_eq!(d.bucket(6), 4);
        assert_eq!(d.labels()[4], "P5–P7");
        assert_eq!(d.others(32), "P9–P15, P17–P32");
        assert_eq!("1-4".parse::<Palette>().unwrap().others(4), "none");
        for bad in [
            "",
            "0",
            "2,1",
            "1,1",
            "3-2",
            "a",
            "1,2,3,4,5,6,7,8,9",
            "1-3,2",
        ] {
            let e = bad.parse::<Palette>().unwrap_err().to_string();
            assert!(e.contains("--classes"), "{bad}: {e}");
        }
    }

    #[test]
    fn look_checks_size_and_dpi() {
        let l = Look::new(Some("800x600"), 300, Palette::default()).unwrap();
        assert_eq!(l.size, Some((800, 600)));
        for (s, d) in [
            (Some("800"), 100),
            (Some("10x10"), 100),
            (None, 20),
            (None, 601),
        ] {
            assert!(Look::new(s, d, Palette::default()).is_err(), "{s:?} {d}");
        }
    }

    #[test]
    fn ticks_and_symbols() {
        assert_eq!(tick(-0.0), "0");
        assert_eq!(tick(-1e-17), "0");
        assert_eq!(tick(0.30000000000000004), "0.3");
        assert_eq!(symbol("omega"), "Ω");
        assert_eq!(symbol("xj"), "x_J");
        assert_eq!(symbol("vyd"), "y_D′");
        assert_eq!(symbol("xj0"), "x_J(0)");
        assert_eq!(symbol("freq_ratio"), "ωₙ/ωᵣ");
        assert_eq!(symbol("clearance"), "cₐ");
        assert_eq!(wrap("a  bb  ccc", "  ", 6), ["a  bb", "ccc"]);
    }
}
