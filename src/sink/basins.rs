//! Figures of multi-start scans, from `starts.csv` and `attractors.csv`:
//!
//! - `basin_map.png`: two initial-state axes at one parameter point; each cell is a start,
//!   coloured by the attractor it reached, legend "A0: P1" (id and class), diverged in its
//!   own colour; `basin_family_map.png` the same coloured by family ("F0: 4 × P1": the
//!   attractors that are images of one another under the model's symmetries share a colour);
//! - `coexistence_map.png`: over two parameter axes, the number of distinct attractors found
//!   at each point; `family_map.png` the number of families;
//! - `basin_stability_map.png`: over two parameter axes, the fraction of starts reaching the
//!   dominant attractor, or (`--stability-class P1`) an attractor of that class.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use plotters::prelude::*;

use crate::outputs::{
    self, ATTRACTORS, BASIN_FAMILY_MAP, BASIN_MAP, BASIN_STABILITY_MAP, COEXISTENCE_MAP,
    FAMILY_MAP, STARTS,
};
use crate::plan::Plan;

use super::figure::{symbol, Look, Swatch};
use super::map::{green_ramp, grid_figure, ColorBar, Grid, SidePanel};
use super::png::fixed_params_caption;

/// Colours of attractor ids in a basin map (Okabe & Ito, then Paul Tol's muted scheme); ids
/// from the last (grey) on share it, and the legend groups them.
pub(crate) const ATTRACTOR_COLORS: [RGBColor; 12] = [
    RGBColor(0x00, 0x72, 0xB2),
    RGBColor(0xE6, 0x9F, 0x00),
    RGBColor(0x00, 0x9E, 0x73),
    RGBColor(0xCC, 0x79, 0xA7),
    RGBColor(0x56, 0xB4, 0xE9),
    RGBColor(0xD5, 0x5E, 0x00),
    RGBColor(0xF0, 0xE4, 0x42),
    RGBColor(0x33, 0x22, 0x88),
    RGBColor(0x88, 0xCC, 0xEE),
    RGBColor(0x11, 0x77, 0x33),
    RGBColor(0x99, 0x99, 0x33),
    RGBColor(0xBB, 0xBB, 0xBB),
];
const DIVERGED: RGBColor = RGBColor(0x7F, 0x00, 0x00);

/// A table's named columns, every row as strings.
struct Table {
    header: Vec<String>,
    rows: Vec<csv::StringRecord>,
}

impl Table {
    fn read(path: &Path) -> anyhow::Result<Table> {
        let mut r =
            csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
        let header = r.headers()?.iter().map(String::from).collect();
        let rows = r.records().collect::<Result<_, _>>()?;
        Ok(Table { header, rows })
    }

    /// Column `name` of every row as text (forward rows only for both-way plans).
    fn strings(&self, name: &str) -> anyhow::Result<Vec<String>> {
        let c = self.col(name)?;
        let dir = self.col("direction").ok();
        Ok(self
            .rows
            .iter()
            .filter(|r| dir.is_none_or(|d| &r[d] == "forward"))
            .map(|r| r[c].to_string())
            .collect())
    }

    fn col(&self, name: &str) -> anyhow::Result<usize> {
        self.header
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("no '{name}' column"))
    }

    /// Column `name` per point of `plan` (forward rows for both-way plans), `missing` for
    /// points without a row (another shard's).
    fn by_point<T: std::str::FromStr + Clone>(
        &self,
        plan: &Plan,
        name: &str,
        missing: T,
    ) -> anyhow::Result<Vec<T>> {
        let points: Vec<u64> = self.numbers("point")?;
        let values: Vec<T> = self.numbers(name)?;
        let mut out = vec![missing; plan.n_points() as usize];
        for (p, v) in points.into_iter().zip(values) {
            if let Some(slot) = out.get_mut(p as usize) {
                *slot = v;
            }
        }
        Ok(out)
    }

    /// Column `name` of every row (forward rows only for both-way plans).
    fn numbers<T: std::str::FromStr>(&self, name: &str) -> anyhow::Result<Vec<T>> {
        let c = self.col(name)?;
        let dir = self.col("direction").ok();
        self.rows
            .iter()
            .filter(|r| dir.is_none_or(|d| &r[d] == "forward"))
            .map(|r| {
                r[c].parse()
                    .map_err(|_| anyhow::anyhow!("{name}: bad value '{}'", &r[c]))
            })
            .collect()
    }
}

/// Every multi-start figure `dir`'s plan supports, into `out`; `stability_class` is a period
/// code.
pub fn figures(
    (dir, out_dir): (&Path, &Path),
    plan: &Plan,
    stability_class: Option<i32>,
    look: &Look,
) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    if plan.axes.is_empty() && plan.state_axes.len() == 2 {
        out.extend(basin_map(dir, plan, look, (out_dir, Colouring::Attractor))?);
        out.extend(basin_map(dir, plan, look, (out_dir, Colouring::Family))?);
    }
    if plan.axes.len() == 2 {
        let summary = Table::read(&dir.join(outputs::SUMMARY))?;
        let counts: Vec<u32> = summary.by_point(plan, "attractors", 0)?;
        let path = out_dir.join(COEXISTENCE_MAP);
        out.extend(coexistence_map(
            plan,
            &counts,
            Colouring::Attractor,
            look,
            &path,
        )?);
        // Scans from before families have no `families` column: their one map stands.
        if summary.col("families").is_ok() {
            let counts: Vec<u32> = summary.by_point(plan, "families", 0)?;
            let path = out_dir.join(FAMILY_MAP);
            out.extend(coexistence_map(
                plan,
                &counts,
                Colouring::Family,
                look,
                &path,
            )?);
        }
        let stability = match stability_class {
            None => summary.by_point(plan, "dominant_fraction", 0.0)?,
            Some(code) => class_fractions(dir, plan, code)?,
        };
        let path = out_dir.join(BASIN_STABILITY_MAP);
        out.extend(stability_map(
            plan,
            &stability,
            stability_class,
            look,
            &path,
        )?);
    }
    Ok(out)
}

/// Per point, the fraction of starts that reached an attractor of period code `code`.
fn class_fractions(dir: &Path, plan: &Plan, code: i32) -> anyhow::Result<Vec<f64>> {
    let t = Table::read(&dir.join(ATTRACTORS))?;
    let points: Vec<u64> = t.numbers("point")?;
    let periods: Vec<i32> = t.numbers("period")?;
    let fractions: Vec<f64> = t.numbers("fraction")?;
    let mut out = vec![0.0; plan.n_points() as usize];
    for ((p, c), f) in points.iter().zip(&periods).zip(&fractions) {
        if *c == code {
            if let Some(slot) = out.get_mut(*p as usize) {
                *slot += f;
            }
        }
    }
    Ok(out)
}

/// What a basin or coexistence map tells apart: attractors, or their families
/// ([`crate::family`]: images of one another under the model's symmetries).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Colouring {
    Attractor,
    Family,
}

/// The basin map of a plan of two state axes at one point, coloured by attractor
/// (`basin_map.png`) or by family (`basin_family_map.png`), into `out_dir`.
fn basin_map(
    dir: &Path,
    plan: &Plan,
    look: &Look,
    (out_dir, by): (&Path, Colouring),
) -> anyhow::Result<Vec<PathBuf>> {
    let starts = Table::read(&dir.join(STARTS))?;
    let of_start: Vec<i32> = starts.numbers("attractor")?;
    let attractors = Table::read(&dir.join(ATTRACTORS))?;
    let ids: Vec<i32> = attractors.numbers("attractor")?;
    if by == Colouring::Family && attractors.col("family").is_err() {
        return Ok(Vec::new()); // a scan from before families
    }
    let n_cells = (plan.state_axes[0].count * plan.state_axes[1].count) as usize;
    anyhow::ensure!(
        of_start.len() >= n_cells,
        "{}: {} starts, the grid has {n_cells}",
        STARTS,
        of_start.len()
    );
    let (groups, legend, title, name) = match by {
        Colouring::Attractor => (
            ids.clone(),
            attractor_legend(&attractors)?,
            "Basins of attraction",
            BASIN_MAP,
        ),
        Colouring::Family => {
            let (groups, legend) = family_legend(&attractors)?;
            (groups, legend, "Basins by family", BASIN_FAMILY_MAP)
        }
    };
    // The colour group of each attractor id (the diverged outcome -1).
    let group_of = |id: i32| match ids.iter().position(|&a| a == id) {
        Some(k) if id >= 0 => groups[k],
        _ => -1,
    };
    let color = |g: i32| match g {
        g if g < 0 => DIVERGED,
        g => ATTRACTOR_COLORS[(g as usize).min(ATTRACTOR_COLORS.len() - 1)],
    };
    // Cell (i, j) is start i + nx j: the first state axis runs fastest. With --starts too,
    // the map shows Sobol sample 0 of each cell.
    let grid = Grid::new(
        &plan.state_axes[0],
        &plan.state_axes[1],
        0,
        format!(
            "{title}: {} × {}",
            symbol(&plan.state_axes[0].name),
            symbol(&plan.state_axes[1].name)
        ),
    );
    let side = legend_panel(plan, legend, None);
    let path = out_dir.join(name);
    grid_figure(
        &grid,
        260,
        |i| color(group_of(of_start[i as usize])),
        side,
        look,
        &path,
    )
}

/// A basin map's legend by attractor: `A0: P1 (42.0 %)`, the ids from the last colour on
/// grouped.
fn attractor_legend(attractors: &Table) -> anyhow::Result<Vec<Swatch>> {
    let ids: Vec<i32> = attractors.numbers("attractor")?;
    let periods: Vec<i32> = attractors.numbers("period")?;
    let fractions: Vec<f64> = attractors.numbers("fraction")?;
    let last = ATTRACTOR_COLORS.len() - 1;
    let mut legend: Vec<Swatch> = Vec::new();
    let (mut rest, mut rest_f) = (0, 0.0);
    for ((&id, &p), &f) in ids.iter().zip(&periods).zip(&fractions) {
        match id {
            -1 => legend.push((DIVERGED, format!("diverged ({})", pct(f)))),
            id if (id as usize) < last => legend.push((
                ATTRACTOR_COLORS[id as usize],
                format!("A{id}: {} ({})", class_name(p), pct(f)),
            )),
            _ => (rest, rest_f) = (rest + 1, rest_f + f),
        }
    }
    if rest > 0 {
        let label = format!("A{last}..: {rest} more ({})", pct(rest_f));
        legend.insert(last.min(legend.len()), (ATTRACTOR_COLORS[last], label));
    }
    Ok(legend)
}

/// Each attractor row's family (-1 for the diverged outcome), and the legend by family:
/// `F0: 4 × P1 (100 %)`.
fn family_legend(attractors: &Table) -> anyhow::Result<(Vec<i32>, Vec<Swatch>)> {
    let fams: Vec<i32> = attractors
        .strings("family")?
        .iter()
        .map(|f| f.parse().unwrap_or(-1))
        .collect();
    let periods: Vec<i32> = attractors.numbers("period")?;
    let fractions: Vec<f64> = attractors.numbers("fraction")?;
    let last = ATTRACTOR_COLORS.len() - 1;
    // Per family: members, their classes (one, unless a family mixes them: it cannot, an
    // image has its original's period) and summed fraction.
    let mut per: BTreeMap<i32, (u32, i32, f64)> = BTreeMap::new();
    for ((&g, &p), &f) in fams.iter().zip(&periods).zip(&fractions) {
        let e = per.entry(g).or_insert((0, p, 0.0));
        e.0 += 1;
        e.2 += f;
    }
    let mut legend: Vec<Swatch> = Vec::new();
    for (&g, &(n, p, f)) in &per {
        let label = match g {
            -1 => format!("diverged ({})", pct(f)),
            g => format!("F{g}: {n} × {} ({})", class_name(p), pct(f)),
        };
        let colour = match g {
            -1 => DIVERGED,
            g => ATTRACTOR_COLORS[(g as usize).min(last)],
        };
        legend.push((colour, label));
    }
    // The diverged outcome last, as in the attractor legend.
    legend.rotate_left(per.contains_key(&-1) as usize);
    Ok((fams, legend))
}

/// A fraction as a percentage, with two decimals below 1 % (a basin of 3 starts in 4096).
fn pct(f: f64) -> String {
    match 100.0 * f {
        p if p < 1.0 => format!("{p:.2} %"),
        p => format!("{p:.1} %"),
    }
}

/// "P1", "non-synchronous", "diverged" for a period code.
fn class_name(code: i32) -> String {
    match code {
        c if c > 0 => format!("P{c}"),
        0 => "non-synchronous".into(),
        _ => "diverged".into(),
    }
}

/// Swatches with labels, an optional note, then the plan's fixed parameters.
fn legend_panel(plan: &Plan, swatches: Vec<Swatch>, note: Option<&str>) -> SidePanel {
    SidePanel {
        swatches,
        bar: None,
        notes: note.map(|n| vec![n.to_string()]).unwrap_or_default(),
        caption: fixed_params_caption(plan),
    }
}

/// Number of attractors (or of families) per point over two parameter axes.
fn coexistence_map(
    plan: &Plan,
    counts: &[u32],
    by: Colouring,
    look: &Look,
    path: &Path,
) -> anyhow::Result<Vec<PathBuf>> {
    let max = counts.iter().copied().max().unwrap_or(0);
    let shades = |n: u32| match n {
        0 => DIVERGED,
        1 => RGBColor(0xF7, 0xF7, 0xF7),
        2 => RGBColor(0x92, 0xC5, 0xDE),
        3 => RGBColor(0x43, 0x93, 0xC3),
        4 => RGBColor(0x21, 0x66, 0xAC),
        _ => RGBColor(0x05, 0x30, 0x61),
    };
    let mut per: BTreeMap<u32, u64> = BTreeMap::new();
    for &c in counts {
        *per.entry(c.min(5)).or_default() += 1;
    }
    let title = match by {
        Colouring::Attractor => "Coexisting attractors",
        Colouring::Family => "Coexisting families (symmetric images counted once)",
    };
    let grid = Grid::of_plan(plan, 0, title)?;
    let legend: Vec<Swatch> = per
        .iter()
        .map(|(&n, &k)| {
            let label = match n {
                0 => "none (all diverged)".to_string(),
                5 => "5 or more".to_string(),
                n => n.to_string(),
            };
            (shades(n), format!("{label} ({k} points)"))
        })
        .collect();
    let note = format!("most at one point: {max}");
    let side = legend_panel(plan, legend, Some(&note));
    grid_figure(&grid, 260, |i| shades(counts[i as usize]), side, look, path)
}

/// A map of a value per cell of two axes (`reduce`'s map) labelled `label` on its colour
/// bar: `range.0` white to `range.1` dark green, grey where a cell has no value; cell
/// `(i, j)` is `values[j nx + i]`.
pub fn scalar_map(
    plan: &Plan,
    grid: &Grid,
    (values, label): (&[f64], &str),
    (lo, hi): (f64, f64),
    look: &Look,
    path: &Path,
) -> anyhow::Result<Vec<PathBuf>> {
    let side = bar_panel(plan, (lo, hi), label, "grey: no points");
    let color = |i: u64| green_ramp(Some(values[i as usize]), lo, hi);
    grid_figure(grid, 240, color, side, look, path)
}

/// Basin stability per point over two parameter axes: 0 white to 1 dark green.
fn stability_map(
    plan: &Plan,
    fraction: &[f64],
    class: Option<i32>,
    look: &Look,
    path: &Path,
) -> anyhow::Result<Vec<PathBuf>> {
    let what = match class {
        None => "starts reaching the dominant attractor".to_string(),
        Some(c) => format!("starts reaching {}", class_name(c)),
    };
    let grid = Grid::of_plan(plan, 0, "Basin stability")?;
    let side = bar_panel(plan, (0.0, 1.0), "fraction of starts", &what);
    let color = |i: u64| green_ramp(Some(fraction[i as usize]), 0.0, 1.0);
    grid_figure(&grid, 240, color, side, look, path)
}

/// A side panel with the green colour bar from `lo` to `hi` and a note.
fn bar_panel(plan: &Plan, (lo, hi): (f64, f64), label: &str, note: &str) -> SidePanel {
    SidePanel {
        swatches: Vec::new(),
        bar: Some(ColorBar {
            lo,
            hi,
            label: label.into(),
            color: green_ramp,
        }),
        notes: vec![note.to_string()],
        caption: fixed_params_caption(plan),
    }
}
