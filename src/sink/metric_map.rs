//! Maps of the orbit metrics over two axes (`crate::engine::metrics`): the contact share,
//! the whirl ratio (diverging about 0), the rotating-frame bending reversal and the smallest
//! coil-current factor (diverging about 0, with its 0 contour), and with `--floquet` the
//! stability margin (0 at a bifurcation, up to its 98th percentile; grey where not
//! periodic), each with a colour bar.
//! Cells where the PD law asks for a negative coil current are hatched on every one of them
//! (and on the period map), since there the force law the model uses no longer holds.

use std::path::{Path, PathBuf};

use plotters::prelude::RGBColor;

use super::figure::Look;
use super::map::{
    abs_percentile98, lyapunov_color, marked_grid_figure, shown_cells, ColorBar, Grid, Marks,
    SidePanel,
};
use super::png::fixed_params_caption;
use crate::outputs::METRIC_MAP_STEMS;
use crate::plan::Plan;

/// How a metric's values map to colours.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scale {
    /// 0 .. 1, sequential.
    Share,
    /// 0 .. the 98th percentile, sequential.
    Magnitude,
    /// Blue below 0, red above, white at 0; symmetric about 0 at the 98th percentile of |v|.
    Diverging,
    /// The same colours, fixed at -1 .. 1 (a factor that is at most 1: pale is close to 0).
    Unit,
}

/// One metric's map.
#[derive(Debug, Clone, Copy)]
pub struct MetricMap {
    /// The `summary.csv` column.
    pub column: &'static str,
    /// The file stem (`whirl_map`).
    pub stem: &'static str,
    pub title: &'static str,
    pub label: &'static str,
    pub scale: Scale,
    /// Draw the 0 contour.
    pub contour: bool,
}

/// The metric maps every 2-axis scan gets (the stability margin's with `--floquet`, the
/// scans whose summary has its column).
pub const METRIC_MAPS: [MetricMap; 5] = [
    MetricMap {
        column: "contact_share",
        stem: METRIC_MAP_STEMS[0],
        title: "Share of time in catcher-bearing contact",
        label: "contact share",
        scale: Scale::Share,
        contour: false,
    },
    MetricMap {
        column: "whirl_ratio",
        stem: METRIC_MAP_STEMS[1],
        title: "Whirl ratio (+ forward, − backward)",
        label: "whirl ratio",
        scale: Scale::Diverging,
        contour: false,
    },
    MetricMap {
        column: "bending_reversal",
        stem: METRIC_MAP_STEMS[2],
        title: "Shaft bending reversal, rotating frame",
        label: "bending reversal (g₀)",
        scale: Scale::Magnitude,
        contour: false,
    },
    MetricMap {
        column: "coil_current_min",
        stem: METRIC_MAP_STEMS[3],
        title: "Smallest coil-current factor",
        label: "1 − |P x + D x′|",
        scale: Scale::Unit,
        contour: true,
    },
    MetricMap {
        column: "stability_margin",
        stem: METRIC_MAP_STEMS[4],
        title: "Stability margin of the periodic orbits",
        label: "1 − largest |Floquet multiplier|",
        // Lightly damped orbits crowd near 0: the 98th percentile, not 1, is the top.
        scale: Scale::Magnitude,
        contour: false,
    },
];

/// How a metric's values are coloured: its map's scale, or by magnitude for the metrics
/// without a map (`view` colours every metric).
pub fn scale_of(column: &str) -> Scale {
    METRIC_MAPS
        .iter()
        .find(|m| m.column == column)
        .map_or(Scale::Magnitude, |m| m.scale)
}

/// Viridis at five stops: sequential and readable with any colour vision (`view`'s
/// `VIRIDIS` is its twin).
pub const VIRIDIS: [(u8, u8, u8); 5] = [
    (0x44, 0x01, 0x54),
    (0x3B, 0x52, 0x8B),
    (0x21, 0x91, 0x8C),
    (0x5E, 0xC9, 0x62),
    (0xFD, 0xE7, 0x25),
];

/// A colour bar's colour of a value between its ends.
type ColorFn = fn(Option<f64>, f64, f64) -> RGBColor;

/// Grey: a diverged point (no metrics).
const NO_VALUE: RGBColor = RGBColor(0x99, 0x99, 0x99);

/// The sequential colour of `v` in `lo .. hi`.
pub fn sequential(v: Option<f64>, lo: f64, hi: f64) -> RGBColor {
    let Some(v) = v.filter(|v| v.is_finite()) else {
        return NO_VALUE;
    };
    let t = ((v - lo) / (hi - lo).max(1e-300)).clamp(0.0, 1.0) * 4.0;
    let k = (t.floor() as usize).min(3);
    let f = t - k as f64;
    let (a, b) = (VIRIDIS[k], VIRIDIS[k + 1]);
    let mix = |x: u8, y: u8| (x as f64 + (y as f64 - x as f64) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// A metric's colour limit (the 98th percentile of its |values|).
fn percentile98(values: &[Option<f64>]) -> f64 {
    abs_percentile98(values, 1e-9)
}

/// One metric's map of a 2-axis grid (slice `slice` of a bigger one), zoomed to `ranges`:
/// `values` by point, `reversed[point]` where the coil current reverses (hatched).
pub fn metric_map(
    plan: &Plan,
    m: &MetricMap,
    (values, reversed): (&[Option<f64>], &[bool]),
    (slice, ranges): (u32, &[(String, f64, f64)]),
    look: &Look,
    path: &Path,
) -> anyhow::Result<Vec<PathBuf>> {
    let grid = Grid::of_plan(plan, slice, m.title)?.zoom(ranges)?;
    let cells: Vec<u64> = shown_cells(&grid).collect();
    let shown: Vec<Option<f64>> = cells.iter().map(|&k| values[k as usize]).collect();
    let (lo, hi, color): (f64, f64, ColorFn) = match m.scale {
        Scale::Share => (0.0, 1.0, sequential),
        Scale::Magnitude => (0.0, percentile98(&shown), sequential),
        Scale::Diverging => {
            let lim = percentile98(&shown);
            (-lim, lim, |v, _, hi| lyapunov_color(v, hi))
        }
        Scale::Unit => (-1.0, 1.0, |v, _, hi| lyapunov_color(v, hi)),
    };
    let grey = match m.column {
        "stability_margin" => "grey: not periodic (no multipliers)",
        _ => "grey: diverged",
    };
    let mut notes = vec![grey.to_string()];
    if matches!(m.scale, Scale::Magnitude | Scale::Diverging) {
        notes.push("colour limit: 98th percentile of |value|".into());
    }
    if cells.iter().any(|&k| reversed[k as usize]) {
        notes.push("hatched: the coil current reverses (outside the force law)".into());
    }
    if m.contour {
        notes.push("black line: 0, where it is crossed".into());
    }
    let side = SidePanel {
        swatches: Vec::new(),
        bar: Some(ColorBar {
            lo,
            hi,
            label: m.label.into(),
            color,
        }),
        notes,
        caption: fixed_params_caption(plan),
    };
    let marks = Marks {
        hatched: cells.iter().map(|&k| reversed[k as usize]).collect(),
        contour: if m.contour { shown } else { Vec::new() },
        ..Marks::default()
    };
    let paint = |k: u64| color(values[k as usize], lo, hi);
    marked_grid_figure(&grid, 220, paint, marks, side, look, path)
}
