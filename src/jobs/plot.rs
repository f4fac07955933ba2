//! `rotorsweep plot DIR`: every figure a scan directory's files support, drawn from those
//! files (`scan.json`, `summary.csv`, `hits.mcap`, and for multi-start scans
//! `attractors.csv` and `starts.csv`): bifurcation diagrams of 1-axis scans, period and
//! Lyapunov maps of 2- and 3-axis scans ([`crate::sink::png`]), and the multi-start maps
//! ([`crate::sink::basins`]).

use std::path::Path;

use anyhow::Context;

use crate::bifurcation::Kind;
use crate::engine::metrics::METRIC_NAMES;
use crate::jobs::scandir::ScanRecord;
use crate::model::STATE_NAMES;
use crate::outputs;
use crate::plan::Plan;
use crate::sink::bifurcations::Drawn;
use crate::sink::figure::Look;
use crate::sink::map::{lyapunov_map, period_map};
use crate::sink::metric_map::{metric_map, MetricMap, METRIC_MAPS};
use crate::sink::png::{bifurcation, Panel, Series};

/// Per point, the period code of its forward row of `summary.csv` (a point's rows come
/// forward first under `--continuation both`); -1 for a point without a row.
pub fn forward_codes(dir: &Path, plan: &Plan) -> anyhow::Result<Vec<i32>> {
    direction_codes(dir, plan, false)
}

/// Each point's period code on one sweep of a scan: its forward (or only) rows, or with
/// `backward` the backward rows of a `--continuation both` scan; -1 where a point has none.
pub fn direction_codes(dir: &Path, plan: &Plan, backward: bool) -> anyhow::Result<Vec<i32>> {
    let periods = crate::sink::csv::read_summary_periods(&dir.join(outputs::SUMMARY))?;
    let mut codes = vec![-1i32; plan.n_points() as usize];
    for (r, &(i, c)) in periods.iter().enumerate() {
        if is_forward(plan, r) != backward {
            if let Some(slot) = codes.get_mut(i as usize) {
                *slot = c;
            }
        }
    }
    Ok(codes)
}

/// A numeric column of `summary.csv` at each point's forward row (`None` for an empty cell
/// or a point without a row); `None` without the column.
pub fn forward_column(
    dir: &Path,
    plan: &Plan,
    name: &str,
) -> anyhow::Result<Option<Vec<Option<f64>>>> {
    let path = dir.join(outputs::SUMMARY);
    let Some(col) = crate::sink::csv::read_summary_column(&path, name)? else {
        return Ok(None);
    };
    let points = crate::sink::csv::read_summary_periods(&path)?;
    let mut out = vec![None; plan.n_points() as usize];
    for (r, (&(i, _), x)) in points.iter().zip(col).enumerate() {
        if is_forward(plan, r) {
            if let Some(slot) = out.get_mut(i as usize) {
                *slot = x;
            }
        }
    }
    Ok(Some(out))
}

/// Is row `r` of `summary.csv` a point's forward (or only) row?
fn is_forward(plan: &Plan, r: usize) -> bool {
    plan.directions() == 1 || r.is_multiple_of(2)
}

/// The hits file of a scan directory: its own `hits.mcap`, or for a `reclassify` output
/// the source file `scan.json` names (`hits_file`).
pub fn hits_path(dir: &Path) -> std::path::PathBuf {
    let own = dir.join(outputs::HITS);
    if own.exists() {
        return own;
    }
    ScanRecord::read(dir)
        .ok()
        .and_then(|r| r.hits_file.map(std::path::PathBuf::from))
        .unwrap_or(own)
}

/// What `plot` draws besides what the directory holds.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotOptions {
    /// State coordinate of bifurcation diagrams (`xj`).
    pub coord: String,
    /// Enlargements: (axis name, low, high); an empty name is the first axis. They zoom the
    /// bifurcation diagram and the period and Lyapunov maps.
    pub ranges: Vec<(String, f64, f64)>,
    /// Period code whose basin fraction `basin_stability_map.png` shows (default: the
    /// dominant attractor's).
    pub stability_class: Option<i32>,
    /// Size, resolution and class palette of every figure.
    pub look: Look,
    /// Orbit metrics drawn as panels under a bifurcation diagram (`plot --metric`).
    pub metrics: Vec<String>,
}

impl Default for PlotOptions {
    fn default() -> Self {
        PlotOptions {
            coord: "xj".into(),
            ranges: Vec::new(),
            stability_class: None,
            look: Look::default(),
            metrics: Vec::new(),
        }
    }
}

impl PlotOptions {
    /// The ranges with every name resolved to one of `plan`'s axes (an empty name is the
    /// first); a name that is no axis is an error listing the axes.
    fn ranges_of(&self, plan: &Plan) -> Result<Vec<(String, f64, f64)>, crate::InputError> {
        let names: Vec<&str> = plan.axes.iter().map(|a| a.name.as_str()).collect();
        self.ranges
            .iter()
            .map(|(n, lo, hi)| {
                let n = if n.is_empty() {
                    names.first().copied().unwrap_or("")
                } else {
                    n
                };
                if names.contains(&n) {
                    Ok((n.to_string(), *lo, *hi))
                } else {
                    Err(crate::InputError::new(format!(
                        "--zoom {n}={lo}:{hi}: '{n}' is not an axis of this scan (its axes: {})",
                        if names.is_empty() {
                            "none".to_string()
                        } else {
                            names.join(", ")
                        }
                    )))
                }
            })
            .collect()
    }
}

/// Make every figure a scan directory supports, beside its files; returns the files written.
pub fn plot_dir(dir: &Path, o: &PlotOptions) -> anyhow::Result<Vec<std::path::PathBuf>> {
    plot_into(dir, dir, o)
}

/// [`plot_dir`] of scan directory `dir` into directory `out`.
pub fn plot_into(
    dir: &Path,
    out: &Path,
    o: &PlotOptions,
) -> anyhow::Result<Vec<std::path::PathBuf>> {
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
    let plan = ScanRecord::read(dir)?.plan;
    let ranges = o.ranges_of(&plan)?;
    let mut written = Vec::new();
    if plan.multi_start() {
        written.extend(crate::sink::basins::figures(
            (dir, out),
            &plan,
            o.stability_class,
            &o.look,
        )?);
        written.extend(crate::sink::basin_fraction::figure(
            (dir, out),
            &plan,
            &o.look,
        )?);
    }
    if plan.axes.is_empty() {
        written.extend(pairs((dir, out), &plan, &o.look)?);
        return Ok(written);
    }
    let codes = forward_codes(dir, &plan)?;
    let lle = forward_column(dir, &plan, "lyapunov")?;
    let mut metrics = metric_panels(dir, &plan, &o.metrics)?;
    // With --floquet a diagram shows each doubling coming: the margin falls to 0.
    if let Some(v) = forward_column(dir, &plan, "stability_margin")? {
        metrics.insert(0, ("stability margin", v));
    }
    let bifurcations = crate::sink::bifurcations::read(dir)?.unwrap_or_default();
    if plan.axes.len() == 1 {
        let d = Diagram {
            dir,
            out,
            plan: &plan,
            codes: &codes,
            back_codes: match plan.directions() {
                2 => Some(direction_codes(dir, &plan, true)?),
                _ => None,
            },
            lle: lle.as_deref(),
            metrics,
            bifurcations: &bifurcations,
            coord_i,
            range: ranges.first().map(|r| (r.1, r.2)),
            look: &o.look,
        };
        written.extend(d.draw(coord)?);
    } else {
        let mut metrics = Vec::new();
        for m in &METRIC_MAPS {
            if let Some(v) = forward_column(dir, &plan, m.column)? {
                metrics.push((m, v));
            }
        }
        let reversed = match metrics.iter().find(|(m, _)| m.column == "coil_current_min") {
            Some((_, v)) => v.iter().map(|c| c.is_some_and(|c| c < 0.0)).collect(),
            None => vec![false; codes.len()],
        };
        let maps = Maps {
            out,
            plan: &plan,
            codes: &codes,
            lle: lle.as_deref(),
            metrics,
            reversed,
            bifurcations: &bifurcations,
            ranges: &ranges,
            look: &o.look,
        };
        written.extend(maps.draw()?);
    }
    Ok(written)
}

/// Check `plot --metric` names against a plan: each a metric's name, and a bifurcation
/// diagram to draw it under.
pub fn check_metrics(dir: &Path, plan: &Plan, names: &[String]) -> Result<(), crate::InputError> {
    for name in names {
        if !METRIC_NAMES.contains(&name.as_str()) {
            let allowed = METRIC_NAMES.join(", ");
            return Err(crate::InputError::new(format!(
                "--metric '{name}': allowed {allowed}"
            )));
        }
        if plan.axes.len() != 1 {
            return Err(crate::InputError::new(format!(
                "--metric {name}: a panel under a bifurcation diagram, and {} is no 1-axis \
                 scan (its maps show the metrics already)",
                dir.display()
            )));
        }
    }
    Ok(())
}

/// A metric's name and its values by point.
type MetricColumn = (&'static str, Vec<Option<f64>>);

/// The `--metric` columns of a scan by point ([`check_metrics`]), from a summary that has
/// them.
fn metric_panels(dir: &Path, plan: &Plan, names: &[String]) -> anyhow::Result<Vec<MetricColumn>> {
    check_metrics(dir, plan, names)?;
    let mut out = Vec::new();
    for name in names {
        let m = METRIC_NAMES.iter().find(|m| *m == name).expect("checked");
        let Some(v) = forward_column(dir, plan, m)? else {
            let e = format!(
                "--metric {m}: {} has no '{m}' column (rescan)",
                dir.display()
            );
            return Err(crate::InputError::new(e).into());
        };
        out.push((*m, v));
    }
    Ok(out)
}

/// Why [`plot_dir`] draws nothing for `plan`, or `None` when it draws something.
pub fn nothing_to_draw(plan: &Plan) -> Option<String> {
    if plan.points.is_none() && plan.axes.is_empty() && plan.state_axes.len() < 2 {
        return Some(
            "one point: no parameter to draw along; `rotorsweep inspect DIR --point 0` draws \
             its orbit"
                .into(),
        );
    }
    let varied = plan.varied_params();
    (plan.axes.is_empty() && !plan.multi_start() && varied.len() < 2).then(|| {
        format!(
            "a point set varying {} has no pair of parameters to draw; `rotorsweep reduce DIR \
             --over {}` tabulates it",
            varied.join(", "),
            varied.first().map_or("NAME", |s| s.as_str())
        )
    })
}

/// A point list's or sample's `pairs.png` (PNG and SVG): every pair of its varied
/// parameters, a point per row coloured by its class; nothing for fewer than two.
fn pairs(
    (dir, out): (&Path, &Path),
    plan: &Plan,
    look: &Look,
) -> anyhow::Result<Vec<std::path::PathBuf>> {
    let names = plan.varied_params();
    let Some(ps) = plan.points.as_ref().filter(|_| names.len() >= 2) else {
        return Ok(Vec::new());
    };
    let path = dir.join(outputs::SUMMARY);
    let cols = crate::sink::csv::Columns::read(&path)?;
    let values = names
        .iter()
        .map(|n| {
            cols.numbers(n)
                .with_context(|| format!("{}: no '{n}' column", path.display()))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    // Row by row from the one read: a shard's summary holds only its own points, and a
    // point set's rows are its points (fresh starts, one direction).
    let codes = cols
        .numbers("period")
        .context("summary.csv has no period column")?;
    let points: Vec<(Vec<f64>, i32)> = codes
        .iter()
        .enumerate()
        .map(|(r, &c)| (values.iter().map(|v| v[r]).collect(), c as i32))
        .collect();
    let axes: Vec<(String, bool)> = names.iter().map(|n| (n.clone(), ps.is_log(n))).collect();
    crate::sink::png::pairs_figure(&axes, &points, look, &out.join(outputs::PAIRS))
}

/// The bifurcation diagram of a 1-axis scan directory (PNG and SVG), from its hits: every
/// start's hits, the backward sweep of `--continuation both` in its own colour.
struct Diagram<'a> {
    dir: &'a Path,
    /// Where the figures go (the scan directory, or `plot --out`).
    out: &'a Path,
    plan: &'a Plan,
    codes: &'a [i32],
    /// The backward sweep's codes of a `--continuation both` scan (a second class strip).
    back_codes: Option<Vec<i32>>,
    lle: Option<&'a [Option<f64>]>,
    /// `--metric` panels: each metric's name and values by point.
    metrics: Vec<MetricColumn>,
    /// `bifurcations.csv`'s rows (empty without `--floquet`), marked on the diagrams.
    bifurcations: &'a [Drawn],
    coord_i: usize,
    range: Option<(f64, f64)>,
    look: &'a Look,
}

impl Diagram<'_> {
    fn draw(&self, coord: &str) -> anyhow::Result<Vec<std::path::PathBuf>> {
        let (plan, coord_i) = (self.plan, self.coord_i);
        let mcap = hits_path(self.dir);
        let bytes = std::fs::read(&mcap).with_context(|| {
            format!(
                "{}: a bifurcation diagram needs the section hits (scan without --no-hits)",
                mcap.display()
            )
        })?;
        let axis = plan.axes[0].clone();
        let mut hits: Vec<(f64, f64)> = Vec::new();
        let mut back: Vec<(f64, f64)> = Vec::new();
        let fs = crate::jobs::hits::read_batches(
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
        let held = |i: &u64| self.look.holds(*i);
        let band: Vec<(f64, i32)> = (0..plan.n_points())
            .filter(held)
            .map(|i| (axis.value(i as u32), self.codes[i as usize]))
            .collect();
        let band_back: Vec<(f64, i32)> = match &self.back_codes {
            Some(c) => (0..plan.n_points())
                .filter(held)
                .map(|i| (axis.value(i as u32), c[i as usize]))
                .collect(),
            None => Vec::new(),
        };
        let path = self
            .out
            .join(outputs::bifurcation(coord, self.range) + ".png");
        let curve = |l: &[Option<f64>]| -> Vec<(f64, f64)> {
            (0..plan.n_points())
                .filter(held)
                .filter_map(|i| l[i as usize].map(|v| (axis.value(i as u32), v)))
                .collect()
        };
        let lle = self.lle.map(|l| Panel {
            label: "λ₁ (1/τ)".into(),
            curve: curve(l),
        });
        let metrics = self.metrics.iter().map(|(name, v)| Panel {
            label: name.to_string(),
            curve: curve(v),
        });
        let panels: Vec<Panel> = lle.into_iter().chain(metrics).collect();
        let marks: Vec<(f64, Kind)> = self
            .bifurcations
            .iter()
            .filter(|b| !b.backward && held(&b.from))
            .map(|b| (b.at, b.kind))
            .collect();
        let series = Series {
            forward: &hits,
            backward: &back,
            band: &band,
            band_back: &band_back,
            panels: &panels,
            marks: &marks,
        };
        bifurcation(plan, coord_i, &series, self.range, self.look, &path)
    }
}

/// The period (and Lyapunov) maps of a scan directory of 2 or more axes, zoomed to
/// `ranges`: one of each per combination of the axes after the first two.
struct Maps<'a> {
    /// Where the maps go (the scan directory, or `plot --out`).
    out: &'a Path,
    plan: &'a Plan,
    codes: &'a [i32],
    lle: Option<&'a [Option<f64>]>,
    /// The metric maps a scan's summary has columns for, with their values by point.
    metrics: Vec<(&'static MetricMap, Vec<Option<f64>>)>,
    /// By point: whether the coil current reverses there (hatched on every map).
    reversed: Vec<bool>,
    /// `bifurcations.csv`'s rows (empty without `--floquet`), marked on the period maps.
    bifurcations: &'a [Drawn],
    ranges: &'a [(String, f64, f64)],
    look: &'a Look,
}

impl Maps<'_> {
    fn draw(&self) -> anyhow::Result<Vec<std::path::PathBuf>> {
        let plan = self.plan;
        let slices = slice_count(plan);
        if slices > MAX_SLICE_MAPS {
            eprintln!(
                "rotorsweep: {slices} combinations of the axes after the first two; maps drawn \
                 for the first {MAX_SLICE_MAPS} (reduce the others with `rotorsweep reduce`)"
            );
        }
        let zoom = outputs::zoom_suffix(self.ranges);
        let mut written = Vec::new();
        for s in 0..slices.min(MAX_SLICE_MAPS) as u32 {
            let name = (plan.axes.len() > 2).then(|| slice_name(plan, s));
            let path = self.out.join(outputs::period_map(name.as_deref(), &zoom));
            let reversed = &self.reversed;
            written.extend(period_map(
                plan,
                (self.codes, reversed, self.bifurcations),
                s,
                self.ranges,
                self.look,
                &path,
            )?);
            if let Some(l) = self.lle {
                let path = self.out.join(outputs::lyapunov_map(name.as_deref(), &zoom));
                written.extend(lyapunov_map(plan, l, s, self.ranges, self.look, &path)?);
            }
            for (m, values) in &self.metrics {
                let path = self
                    .out
                    .join(outputs::map_name(m.stem, name.as_deref(), &zoom));
                let data = (values.as_slice(), reversed.as_slice());
                written.extend(metric_map(
                    plan,
                    m,
                    data,
                    (s, self.ranges),
                    self.look,
                    &path,
                )?);
            }
        }
        Ok(written)
    }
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
