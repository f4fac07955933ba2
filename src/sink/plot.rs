//! `rotorsweep plot DIR`: every figure a scan directory's files support, drawn from those
//! files (`scan.json`, `summary.csv`, `hits.mcap`, and for multi-start scans
//! `attractors.csv` and `starts.csv`): bifurcation diagrams of 1-axis scans, period and
//! Lyapunov maps of 2- and 3-axis scans ([`super::png`]), and the multi-start maps
//! ([`super::basins`]).

use std::path::Path;

use anyhow::Context;

use super::png::{bifurcation, lyapunov_map, period_map, Series};
use crate::model::STATE_NAMES;
use crate::outputs;
use crate::plan::Plan;

/// The plan stored in a scan directory's `scan.json`.
pub fn read_plan(dir: &Path) -> anyhow::Result<Plan> {
    let p = dir.join(outputs::SCAN_JSON);
    let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))?;
    serde_json::from_value(v["plan"].clone())
        .with_context(|| format!("{}: no valid plan", p.display()))
}

/// What `plot` draws besides what the directory holds.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotOptions {
    /// State coordinate of bifurcation diagrams (`xj`).
    pub coord: String,
    /// An enlargement of the first axis.
    pub range: Option<(f64, f64)>,
    /// Period code whose basin fraction `basin_stability_map.png` shows (default: the
    /// dominant attractor's).
    pub stability_class: Option<i32>,
}

impl Default for PlotOptions {
    fn default() -> Self {
        PlotOptions {
            coord: "xj".into(),
            range: None,
            stability_class: None,
        }
    }
}

/// Make every figure a scan directory supports; returns the files written.
pub fn plot_dir(dir: &Path, o: &PlotOptions) -> anyhow::Result<Vec<std::path::PathBuf>> {
    let coord = o.coord.as_str();
    let coord_i = STATE_NAMES
        .iter()
        .position(|n| *n == coord)
        .ok_or_else(|| {
            crate::InputError::new(format!(
                "--coord '{coord}': allowed {}",
                STATE_NAMES.join(", ")
            ))
        })?;
    let plan = read_plan(dir)?;
    let mut written = Vec::new();
    if plan.multi_start() {
        written.extend(super::basins::figures(dir, &plan, o.stability_class)?);
    }
    if plan.axes.is_empty() {
        return Ok(written);
    }
    // Per point its forward row (rows of a point come forward first).
    let periods = crate::sink::csv::read_summary_periods(&dir.join(outputs::SUMMARY))?;
    let forward: Vec<bool> = (0..periods.len())
        .map(|r| plan.directions() == 1 || r % 2 == 0)
        .collect();
    let mut codes = vec![-1i32; plan.n_points() as usize];
    for (&(i, c), _) in periods.iter().zip(&forward).filter(|(_, f)| **f) {
        if let Some(slot) = codes.get_mut(i as usize) {
            *slot = c;
        }
    }
    let lle =
        crate::sink::csv::read_summary_column(&dir.join(outputs::SUMMARY), "lyapunov")?.map(|l| {
            l.into_iter()
                .zip(&forward)
                .filter(|(_, f)| **f)
                .map(|(v, _)| v)
                .collect::<Vec<_>>()
        });
    if plan.axes.len() == 1 {
        let d = Diagram {
            dir,
            plan: &plan,
            codes: &codes,
            lle: lle.as_deref(),
            coord_i,
            range: o.range,
        };
        written.extend(d.draw(coord)?);
    } else {
        written.extend(maps_of_dir(dir, &plan, &codes, lle.as_deref())?);
    }
    Ok(written)
}

/// The bifurcation diagram of a 1-axis scan directory (PNG and SVG), from its hits: every
/// start's hits, the backward sweep of `--continuation both` in its own colour.
struct Diagram<'a> {
    dir: &'a Path,
    plan: &'a Plan,
    codes: &'a [i32],
    lle: Option<&'a [Option<f64>]>,
    coord_i: usize,
    range: Option<(f64, f64)>,
}

impl Diagram<'_> {
    fn draw(&self, coord: &str) -> anyhow::Result<Vec<std::path::PathBuf>> {
        let (plan, coord_i) = (self.plan, self.coord_i);
        let mcap = self.dir.join(outputs::HITS);
        let bytes = std::fs::read(&mcap).with_context(|| {
            format!(
                "{}: a bifurcation diagram needs the section hits (scan without --no-hits)",
                mcap.display()
            )
        })?;
        let axis = plan.axes[0].clone();
        let mut hits: Vec<(f64, f64)> = Vec::new();
        let mut back: Vec<(f64, f64)> = Vec::new();
        let fs = crate::sink::mcap::read_batches(
            &bytes,
            |b| {
                for (i, s) in b.hits() {
                    let rp = plan.run_point(i);
                    let x = axis.value(plan.coords(rp.point)[0]);
                    match rp.backward {
                        false => hits.push((x, s[coord_i])),
                        true => back.push((x, s[coord_i])),
                    }
                }
                Ok(())
            },
            |_, _| Ok(()),
        );
        if let Some(e) = fs.error {
            anyhow::bail!("{}: {e}", mcap.display());
        }
        let band: Vec<(f64, i32)> = (0..plan.n_points())
            .map(|i| (axis.value(i as u32), self.codes[i as usize]))
            .collect();
        let path = self
            .dir
            .join(outputs::bifurcation(coord, self.range) + ".png");
        let curve: Option<Vec<(f64, f64)>> = self.lle.map(|l| {
            (0..plan.n_points())
                .filter_map(|i| l[i as usize].map(|v| (axis.value(i as u32), v)))
                .collect()
        });
        let series = Series {
            forward: &hits,
            backward: &back,
            band: &band,
            lyapunov: curve.as_deref(),
        };
        bifurcation(plan, coord_i, &series, self.range, &path)?;
        Ok(vec![path.with_extension("svg"), path])
    }
}

/// The period (and Lyapunov) maps of a 2- or 3-axis scan directory.
fn maps_of_dir(
    dir: &Path,
    plan: &Plan,
    codes: &[i32],
    lle: Option<&[Option<f64>]>,
) -> anyhow::Result<Vec<std::path::PathBuf>> {
    let mut written = Vec::new();
    if plan.axes.len() == 2 {
        let path = dir.join(outputs::period_map(None));
        period_map(plan, codes, 0, &path)?;
        written.push(path);
        if let Some(l) = &lle {
            let path = dir.join(outputs::lyapunov_map(None));
            lyapunov_map(plan, l, 0, &path)?;
            written.push(path);
        }
    } else {
        let slices = slice_count(plan);
        if slices > MAX_SLICE_MAPS {
            eprintln!(
                "rotorsweep: {slices} combinations of the axes after the first two; maps drawn \
                 for the first {MAX_SLICE_MAPS} (reduce the others with `rotorsweep reduce`)"
            );
        }
        for s in 0..slices.min(MAX_SLICE_MAPS) as u32 {
            let name = slice_name(plan, s);
            let path = dir.join(outputs::period_map(Some(&name)));
            period_map(plan, codes, s, &path)?;
            written.push(path);
            if let Some(l) = &lle {
                let path = dir.join(outputs::lyapunov_map(Some(&name)));
                lyapunov_map(plan, l, s, &path)?;
                written.push(path);
            }
        }
    }
    Ok(written)
}

/// Most maps one directory gets on plans of more than 2 axes (one per combination of the
/// values of the axes after the first two).
pub const MAX_SLICE_MAPS: u64 = 64;

/// Combinations of the values of the axes after the first two.
pub fn slice_count(plan: &Plan) -> u64 {
    plan.axes[2..].iter().map(|a| a.count as u64).product()
}

/// The values of the axes after the first two at slice `s`, as `mu=0.2_u=0.1`.
pub fn slice_name(plan: &Plan, s: u32) -> String {
    let mut rest = s as u64;
    let mut parts = Vec::new();
    for a in &plan.axes[2..] {
        parts.push(format!(
            "{}={}",
            a.name,
            a.value((rest % a.count as u64) as u32)
        ));
        rest /= a.count as u64;
    }
    parts.join("_")
}
