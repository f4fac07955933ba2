//! `basin_fraction.png`: the basin fraction of each attractor track against the first axis
//! of a one-axis multi-start scan, as Attractors.jl's `plot_basins_curves` draws its
//! continuation: a line per track, a filled circle where a track is born inside the sweep and
//! a cross where it ends before the sweep does. From `attractors.csv`'s `track` column
//! (`crate::jobs::tracks`).

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use anyhow::Context;

use super::basins::ATTRACTOR_COLORS;
use super::figure::{draw_axes, draw_swatches, err, save, symbol, Figure, Look, Px, Swatch};
use crate::classify::Class;
use crate::outputs::{ATTRACTORS, BASIN_FRACTION};
use crate::plan::Plan;

/// One track: its (parameter value, basin fraction) points in axis order, and its classes
/// in the order met (`P1`, `P2`).
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    pub id: u64,
    pub points: Vec<(f64, f64)>,
    pub classes: Vec<String>,
}

/// Tracks listed in the legend one by one; the rest share the last colour.
const LISTED: usize = 11;

/// `basin_fraction.png` of the one-axis multi-start scan in `dir` into `out_dir`, from its
/// `attractors.csv` (forward rows); nothing for other plans or a table without tracks.
pub fn figure(
    (dir, out_dir): (&Path, &Path),
    plan: &Plan,
    look: &Look,
) -> anyhow::Result<Vec<PathBuf>> {
    let [axis] = &plan.axes[..] else {
        return Ok(Vec::new());
    };
    if !plan.multi_start() {
        return Ok(Vec::new());
    }
    let path = dir.join(ATTRACTORS);
    let tracks = read_tracks(plan, &path).with_context(|| path.display().to_string())?;
    if tracks.is_empty() {
        return Ok(Vec::new());
    }
    let (lo, hi) = axis.extent();
    basin_fraction(
        &axis.name,
        (lo, hi),
        &tracks,
        look,
        &out_dir.join(BASIN_FRACTION),
    )
}

/// The tracks of an `attractors.csv` (forward rows), by id; empty without a `track` column.
fn read_tracks(plan: &Plan, path: &Path) -> anyhow::Result<Vec<Track>> {
    let mut r = ::csv::Reader::from_path(path)?;
    let h = r.headers()?.clone();
    let col = |n: &str| h.iter().position(|x| x == n);
    let Some(it) = col("track") else {
        return Ok(Vec::new());
    };
    let need = |n: &str| col(n).with_context(|| format!("no '{n}' column"));
    let (ip, iper, ifr) = (need("point")?, need("period")?, need("fraction")?);
    let idir = col("direction");
    let mut by_id: std::collections::BTreeMap<u64, Track> = Default::default();
    for rec in r.records() {
        let rec = rec?;
        if idir.is_some_and(|d| &rec[d] != "forward") || rec[it].is_empty() {
            continue;
        }
        let id: u64 = rec[it].parse()?;
        let point: u64 = rec[ip].parse()?;
        let x = plan.axes[0].value(plan.coords(point)[0]);
        let class = Class::from_code(rec[iper].parse()?).label();
        let t = by_id.entry(id).or_insert_with(|| Track {
            id,
            points: Vec::new(),
            classes: Vec::new(),
        });
        t.points.push((x, rec[ifr].parse()?));
        if t.classes.last() != Some(&class) {
            t.classes.push(class);
        }
    }
    let mut tracks: Vec<Track> = by_id.into_values().collect();
    for t in &mut tracks {
        t.points.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    Ok(tracks)
}

/// Draw `tracks` over the axis `name` spanning `range` into `path` (and its SVG).
pub fn basin_fraction(
    name: &str,
    range: (f64, f64),
    tracks: &[Track],
    look: &Look,
    path: &Path,
) -> anyhow::Result<Vec<PathBuf>> {
    let fig = Fractions {
        name,
        range,
        tracks,
    };
    save(&fig, look, path)
}

struct Fractions<'a> {
    name: &'a str,
    range: (f64, f64),
    tracks: &'a [Track],
}

fn colour(k: usize) -> RGBColor {
    ATTRACTOR_COLORS[k.min(ATTRACTOR_COLORS.len() - 1)]
}

impl Figure for Fractions<'_> {
    fn size(&self) -> (u32, u32) {
        (900, 520)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, px: Px) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let w = root.dim_in_pixel().0;
        let (plot, side) = root.split_horizontally(w.saturating_sub(px.n(230)));
        let (lo, hi) = self.range;
        let pad = ((hi - lo) * 0.02).max(1e-9);
        let title = "Basin fraction of each attractor track";
        let plot = super::rich::titled(&plot, title, &px.font(16.0))?;
        let labels = (px.n(40), px.n(50));
        let mut chart = ChartBuilder::on(&plot)
            .margin(px.n(10))
            .x_label_area_size(labels.0)
            .y_label_area_size(labels.1)
            .build_cartesian_2d((lo - pad)..(hi + pad), 0.0..1.02)
            .map_err(err)?;
        draw_axes(
            &mut chart,
            &plot,
            px,
            (&symbol(self.name), "basin fraction"),
            12.0,
            labels,
        )?;
        let r = px.n(4);
        let stroke = px.n(2);
        for (k, t) in self.tracks.iter().enumerate() {
            let c = colour(k);
            chart
                .draw_series(LineSeries::new(
                    t.points.iter().copied(),
                    c.stroke_width(stroke),
                ))
                .map_err(err)?;
            let (Some(&first), Some(&last)) = (t.points.first(), t.points.last()) else {
                continue;
            };
            if first.0 != lo {
                chart
                    .draw_series([Circle::new(first, r, c.filled())])
                    .map_err(err)?;
            }
            if last.0 != hi {
                chart
                    .draw_series([Cross::new(last, r, c.stroke_width(stroke))])
                    .map_err(err)?;
            }
        }
        let mut legend: Vec<Swatch> = self
            .tracks
            .iter()
            .take(LISTED)
            .enumerate()
            .map(|(k, t)| (colour(k), format!("T{}: {}", t.id, t.classes.join(" → "))))
            .collect();
        if self.tracks.len() > LISTED {
            let more = self.tracks.len() - LISTED;
            legend.push((colour(LISTED), format!("{more} more")));
        }
        let y = draw_swatches(&side, px, &legend, 30)?;
        let note = "● born inside the sweep, × ends";
        super::rich::draw_at(&side, note, (px.i(10), px.i(y + 6)), &px.font(13.0))?;
        Ok(())
    }
}
