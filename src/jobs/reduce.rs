//! Reductions of a finished scan: one statistic over some of its axes, as a table over the
//! others (`reduced.csv`) and a map when two remain (`reduced_map.png`).
//!
//! `rotorsweep reduce DIR --over omega,k --stat fraction:P1 --out DIR2` answers "for which
//! (P, D) is the rotor period-1 over the whole Omega x K range": every combination of the
//! remaining axes gets the fraction of its points in the class. Statistics ([`Stat`]):
//! `fraction:CLASS` (`P4`, `periodic`, `nonsync`, `quasiperiodic`, `chaotic`, `diverged`),
//! `max:lyapunov` / `min:lyapunov` (worst or best exponent, needs `--lyapunov`),
//! `max:attractors` (needs `--starts`), `window:CLASS`: the longest run of consecutive
//! values of the one reduced axis where the class holds (`window_lo`, `window_hi`, its
//! points; the map shows its share of the axis), and over the orbit metrics
//! (`crate::engine::metrics`) `max:METRIC`, `min:METRIC`, `mean:METRIC` and fractions of
//! points where a metric compares with a value, conditions joined by `&`:
//! `fraction:bending_reversal<0.01&coil_current_min>=0` answers "which (P, D) keep the
//! bending reversal below 0.01 with no current reversal over the whole Omega range" in one
//! reduction (1 where every point does).
//!
//! A grid reduces over whole axes. A point list or sample has no axes: its remaining
//! parameters are cut into `bins` equal bins (logarithmic for a sample's log ranges), and
//! each bin is a cell. Rows of both directions of `--continuation both` count alike.
//!
//! A point list or sample also gets `pairs.png` (every pair of its varied parameters, one
//! dot per point coloured by class) and `class_fractions.csv` (per parameter, in bins, the
//! fraction of points in each class of the period map's legend).
//!
//! The inputs are what the scan wrote (`scan.json`, `summary.csv`), read and checked here.

use std::collections::BTreeMap;
use std::path::Path;

use crate::engine::metrics::METRIC_NAMES;
use crate::model::PARAM_NAMES;
use crate::plan::{Axis, Plan, Scale};

/// A class a fraction or window counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClassSel {
    Period(u32),
    Periodic,
    Nonsync,
    Quasiperiodic,
    Chaotic,
    Diverged,
}

/// A comparison of a metric condition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    Lt,
    Le,
    Gt,
    Ge,
}

/// What a point must satisfy to count in a fraction: a class, or an orbit metric compared
/// with a value (`coil_current_min<0`). A point without metrics (diverged) satisfies no
/// metric comparison.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cond {
    Class(ClassSel),
    Metric { metric: usize, op: Op, value: f64 },
}

/// How the orbit metrics of a cell's points reduce.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Agg {
    Max,
    Min,
    Mean,
}

/// Most conditions one fraction joins with `&`.
pub const MAX_CONDS: usize = 4;

/// What `reduce` computes per cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stat {
    /// The share of points satisfying every condition.
    Fraction([Option<Cond>; MAX_CONDS]),
    MaxLyapunov,
    MinLyapunov,
    MaxAttractors,
    Window(ClassSel),
    /// An orbit metric's largest, smallest or mean value over the points that have it.
    Metric(Agg, usize),
}

impl std::str::FromStr for Cond {
    type Err = ReduceError;
    fn from_str(s: &str) -> Result<Self, ReduceError> {
        let ops = [("<=", Op::Le), (">=", Op::Ge), ("<", Op::Lt), (">", Op::Gt)];
        let Some((i, (text, op))) = ops.iter().find_map(|o| s.find(o.0).map(|i| (i, *o))) else {
            return Ok(Cond::Class(s.parse()?));
        };
        let (name, value) = (&s[..i], &s[i + text.len()..]);
        let metric = metric_index(name, s)?;
        let value: f64 = value
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| bad("--stat", s, &format!("a number after '{text}'")))?;
        Ok(Cond::Metric { metric, op, value })
    }
}

/// The index of metric `name` in `METRIC_NAMES`, or an error naming them.
fn metric_index(name: &str, stat: &str) -> Result<usize, ReduceError> {
    METRIC_NAMES.iter().position(|m| *m == name).ok_or_else(|| {
        bad(
            "--stat",
            stat,
            &format!("an orbit metric ({})", METRIC_NAMES.join(", ")),
        )
    })
}

fn fraction(conds: &str) -> Result<Stat, ReduceError> {
    let parts: Vec<&str> = conds.split('&').collect();
    if parts.len() > MAX_CONDS {
        let allowed = format!("at most {MAX_CONDS} conditions joined by &");
        return Err(bad("--stat", conds, &allowed));
    }
    let mut out = [None; MAX_CONDS];
    for (o, p) in out.iter_mut().zip(parts) {
        *o = Some(p.parse()?);
    }
    Ok(Stat::Fraction(out))
}

impl Stat {
    /// The conditions of a fraction.
    fn conds(&self) -> impl Iterator<Item = Cond> + '_ {
        let c: &[Option<Cond>] = match self {
            Stat::Fraction(c) => c,
            _ => &[],
        };
        c.iter().flatten().copied()
    }
}

/// A bad `reduce` request (exit 2), naming the flag.
pub type ReduceError = crate::InputError;

fn bad(field: &str, value: &str, allowed: &str) -> ReduceError {
    crate::InputError::new(format!("{field} = {value}: allowed {allowed}"))
}

impl std::str::FromStr for ClassSel {
    type Err = ReduceError;
    fn from_str(s: &str) -> Result<Self, ReduceError> {
        Ok(match s {
            "periodic" => ClassSel::Periodic,
            "nonsync" | "non-synchronous" => ClassSel::Nonsync,
            "quasiperiodic" => ClassSel::Quasiperiodic,
            "chaotic" => ClassSel::Chaotic,
            "diverged" => ClassSel::Diverged,
            p => match p.strip_prefix('P').and_then(|n| n.parse().ok()) {
                Some(n) if n >= 1 => ClassSel::Period(n),
                _ => {
                    let allowed =
                        "P1, P2, ..., periodic, nonsync, quasiperiodic, chaotic, diverged";
                    return Err(bad("--stat class", p, allowed));
                }
            },
        })
    }
}

impl std::str::FromStr for Stat {
    type Err = ReduceError;
    fn from_str(s: &str) -> Result<Self, ReduceError> {
        let allowed = "fraction:CLASS, fraction:METRIC<VALUE (or >, <=, >=; conditions joined \
                       by &), window:CLASS, max:METRIC, min:METRIC, mean:METRIC, max:lyapunov, \
                       min:lyapunov or max:attractors";
        Ok(match s.split_once(':') {
            Some(("fraction", c)) => fraction(c)?,
            Some(("window", c)) => Stat::Window(c.parse()?),
            Some(("max", "lyapunov")) => Stat::MaxLyapunov,
            Some(("min", "lyapunov")) => Stat::MinLyapunov,
            Some(("max", "attractors")) => Stat::MaxAttractors,
            Some((agg @ ("max" | "min" | "mean"), m)) if METRIC_NAMES.contains(&m) => {
                let agg = match agg {
                    "max" => Agg::Max,
                    "min" => Agg::Min,
                    _ => Agg::Mean,
                };
                Stat::Metric(agg, metric_index(m, s)?)
            }
            _ => return Err(bad("--stat", s, allowed)),
        })
    }
}

/// One summary row as `reduce` sees it.
#[derive(Debug, Clone)]
struct Row {
    point: u64,
    params: BTreeMap<String, f64>,
    period: u32,
    status: String,
    class: Option<String>,
    lyapunov: Option<f64>,
    attractors: Option<f64>,
    /// The orbit metrics, in `METRIC_NAMES` order (none where diverged or not recorded).
    metrics: [Option<f64>; METRIC_NAMES.len()],
}

impl Row {
    fn holds(&self, c: Cond) -> bool {
        match c {
            Cond::Class(c) => self.is(c),
            Cond::Metric { metric, op, value } => self.metrics[metric].is_some_and(|v| match op {
                Op::Lt => v < value,
                Op::Le => v <= value,
                Op::Gt => v > value,
                Op::Ge => v >= value,
            }),
        }
    }

    fn is(&self, c: ClassSel) -> bool {
        match c {
            ClassSel::Period(p) => self.status == "periodic" && self.period == p,
            ClassSel::Periodic => self.status == "periodic",
            ClassSel::Nonsync => self.status == "nonsync",
            ClassSel::Diverged => self.status == "diverged",
            ClassSel::Quasiperiodic => self.class.as_deref() == Some("quasiperiodic"),
            ClassSel::Chaotic => self.class.as_deref() == Some("chaotic"),
        }
    }
}

fn read_rows(dir: &Path) -> anyhow::Result<(Vec<String>, Vec<Row>)> {
    let path = dir.join(crate::outputs::SUMMARY);
    let mut r =
        csv::Reader::from_path(&path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let header: Vec<String> = r.headers()?.iter().map(String::from).collect();
    let col = |n: &str| header.iter().position(|h| h == n);
    let need =
        |n: &str| col(n).ok_or_else(|| anyhow::anyhow!("{}: no '{n}' column", path.display()));
    let (ip, iper, ist) = (need("point")?, need("period")?, need("status")?);
    let (icl, ily, iat) = (col("class"), col("lyapunov"), col("attractors"));
    let imetric = METRIC_NAMES.map(col);
    let params: Vec<(usize, String)> = header
        .iter()
        .enumerate()
        .filter(|(_, h)| PARAM_NAMES.contains(&h.as_str()))
        .map(|(i, h)| (i, h.clone()))
        .collect();
    let mut rows = Vec::new();
    for (n, rec) in r.records().enumerate() {
        let rec = rec?;
        let num = |i: usize| -> anyhow::Result<f64> {
            rec[i].parse().map_err(|_| {
                anyhow::anyhow!(
                    "{}: line {}: '{}' is not a number",
                    path.display(),
                    n + 2,
                    &rec[i]
                )
            })
        };
        let opt = |i: Option<usize>| i.and_then(|i| rec[i].parse::<f64>().ok());
        rows.push(Row {
            point: num(ip)? as u64,
            params: params
                .iter()
                .map(|(i, h)| Ok((h.clone(), num(*i)?)))
                .collect::<anyhow::Result<_>>()?,
            period: num(iper)? as u32,
            status: rec[ist].to_string(),
            class: icl.map(|i| rec[i].to_string()),
            lyapunov: opt(ily),
            attractors: opt(iat),
            metrics: imetric.map(opt),
        });
    }
    Ok((header, rows))
}

/// The cell of a row along each kept axis.
type CellOf = Box<dyn Fn(&Row) -> Vec<u32>>;

/// The remaining dimensions of a reduction: each with the axis its cells lie on.
struct Kept {
    axes: Vec<Axis>,
    cell: CellOf,
}

/// What was reduced, for `reduce.json` and the report.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Reduced {
    pub source: String,
    /// A `--partial` view's "partial: N of M points".
    #[serde(skip_serializing_if = "Option::is_none")]
    pub partial: Option<String>,
    pub over: Vec<String>,
    pub stat: String,
    pub kept: Vec<String>,
    pub cells: usize,
    pub rows: usize,
    pub map: Option<String>,
    /// A point set's `pairs.png` and `class_fractions.csv`.
    pub figures: Vec<String>,
}

/// Reduce `dir` over `over` by `stat` into `out` (which must be absent or empty).
/// The request of a reduction.
#[derive(Debug, Clone)]
pub struct Request<'a> {
    pub over: &'a [String],
    pub stat: &'a str,
    pub bins: u32,
    pub force: bool,
    /// How its figures look.
    pub look: &'a crate::sink::figure::Look,
    /// [`Scope::Partial`](crate::jobs::scandir::Scope::Partial) reduces one shard's points.
    pub scope: crate::jobs::scandir::Scope,
}

/// Reduce `dir` as `req` says into `out` (absent or empty, or `force`).
pub fn reduce(dir: &Path, req: &Request, out: &Path) -> anyhow::Result<Reduced> {
    let (over, stat_text, bins, force) = (req.over, req.stat, req.bins, req.force);
    let stat: Stat = stat_text.parse()?;
    let scan = crate::jobs::scandir::ScanDir::open(dir, "reduce", req.scope)?;
    let partial = scan.coverage.label();
    let look = &crate::sink::figure::Look {
        coverage: partial.as_ref().map(|_| scan.coverage.clone()),
        ..req.look.clone()
    };
    let plan = scan.plan;
    let (header, rows) = read_rows(dir)?;
    check_stat(stat, &header, plan.numerics.max_period)?;
    let kept = kept_dims(&plan, over, bins, &rows)?;
    if let Stat::Window(_) = stat {
        if over.len() != 1 || plan.points.is_some() {
            return Err(crate::InputError::new(
                "--stat window:CLASS: reduce over exactly one axis of a grid (--over omega)",
            )
            .into());
        }
    }
    let mut groups: BTreeMap<Vec<u32>, Vec<&Row>> = BTreeMap::new();
    for r in &rows {
        groups.entry((kept.cell)(r)).or_default().push(r);
    }
    let _lock = crate::jobs::scandir::prepare_out_dir(out, force, "reduce", &[dir])?;
    let mut table = header_of(&kept, stat);
    let mut values: BTreeMap<Vec<u32>, f64> = BTreeMap::new();
    for (key, g) in &groups {
        let (v, extra) = cell_value(stat, g, &plan, over);
        values.insert(key.clone(), v);
        let mut line: Vec<String> = key
            .iter()
            .zip(&kept.axes)
            .map(|(&i, a)| a.value(i).to_string())
            .collect();
        line.push(g.len().to_string());
        line.push(fmt(v));
        line.extend(extra);
        table.push('\n');
        table.push_str(&line.join(","));
    }
    table.push('\n');
    crate::jobs::checkpoint::write_durable(&out.join(crate::outputs::REDUCED), table.as_bytes())?;
    let map = match kept.axes.len() {
        2 => {
            // In words, with the axes' symbols: "Fraction of P1 over Ω, K".
            let what = stat_text.replacen(':', " of ", 1).replace('&', " & ");
            let what = what[..1].to_uppercase() + &what[1..];
            let over: Vec<String> = over
                .iter()
                .map(|n| crate::sink::figure::symbol(n))
                .collect();
            let title = format!("{what} over {}", over.join(", "));
            // The bar names the statistic (fraction, max, ...): the title says of what.
            let kind = stat_text.split(':').next().unwrap_or(stat_text);
            let labels = (&title[..], kind);
            Some(draw_map(&plan, &kept.axes, &values, (labels, look), out)?)
        }
        _ => None,
    };
    let figures = sample_figures(&plan, &rows, (bins, look), out)?;
    let reduced = Reduced {
        figures,
        source: dir.display().to_string(),
        over: over.to_vec(),
        stat: stat_text.into(),
        kept: kept.axes.iter().map(|a| a.name.clone()).collect(),
        cells: groups.len(),
        rows: rows.len(),
        map: map.clone(),
        partial,
    };
    crate::jobs::checkpoint::write_durable(
        &out.join(crate::outputs::REDUCE_JSON),
        serde_json::to_string_pretty(&reduced)?.as_bytes(),
    )?;
    Ok(reduced)
}

fn fmt(v: f64) -> String {
    if v.is_nan() {
        String::new()
    } else {
        v.to_string()
    }
}

fn check_stat(stat: Stat, header: &[String], max_period: u32) -> Result<(), ReduceError> {
    let classes = stat.conds().filter_map(|c| match c {
        Cond::Class(c) => Some(c),
        Cond::Metric { .. } => None,
    });
    let classes: Vec<ClassSel> = match stat {
        Stat::Window(c) => vec![c],
        _ => classes.collect(),
    };
    for c in &classes {
        if let ClassSel::Period(p) = *c {
            if !(1..=max_period).contains(&p) {
                return Err(crate::InputError::new(format!(
                    "--stat P{p}: allowed P1 ..= P{max_period} (the scan looked for periods up \
                     to its --max-period {max_period})"
                )));
            }
        }
    }
    let has = |c: &str| header.iter().any(|h| h == c);
    let needs = |col: &str, flag: &str| {
        if has(col) {
            Ok(())
        } else {
            Err(crate::InputError::new(format!(
                "--stat needs the '{col}' column of summary.csv: scan with {flag}"
            )))
        }
    };
    let refined = |c: &ClassSel| matches!(c, ClassSel::Chaotic | ClassSel::Quasiperiodic);
    if classes.iter().any(refined) {
        needs("class", "--lyapunov")?;
    }
    let rescan = "a build that records orbit metrics (rescan)";
    for c in stat.conds() {
        if let Cond::Metric { metric, .. } = c {
            needs(METRIC_NAMES[metric], rescan)?;
        }
    }
    match stat {
        Stat::MaxLyapunov | Stat::MinLyapunov => needs("lyapunov", "--lyapunov"),
        Stat::MaxAttractors => needs("attractors", "--starts"),
        Stat::Metric(_, m) => needs(METRIC_NAMES[m], rescan),
        _ => Ok(()),
    }
}

/// The dimensions left after reducing over `over`: a grid's other axes, or a point set's
/// other parameters in `bins` bins.
fn kept_dims(plan: &Plan, over: &[String], bins: u32, rows: &[Row]) -> Result<Kept, ReduceError> {
    let varied = plan.varied_params();
    for o in over {
        if !varied.contains(o) {
            return Err(bad(
                "--over",
                o,
                &format!("a varied parameter of this scan ({})", varied.join(", ")),
            ));
        }
    }
    if over.is_empty() {
        return Err(bad(
            "--over",
            "(none)",
            "one or more varied parameters, comma-separated",
        ));
    }
    if !(1..=1024).contains(&bins) {
        return Err(bad("--bins", &bins.to_string(), "1 ..= 1024"));
    }
    let Some(ps) = &plan.points else {
        let axes: Vec<(usize, Axis)> = plan
            .axes
            .iter()
            .cloned()
            .enumerate()
            .filter(|(_, a)| !over.contains(&a.name))
            .collect();
        let p2 = plan.clone();
        let idx: Vec<usize> = axes.iter().map(|(k, _)| *k).collect();
        return Ok(Kept {
            axes: axes.into_iter().map(|(_, a)| a).collect(),
            cell: Box::new(move |r: &Row| {
                let c = p2.coords(r.point);
                idx.iter().map(|&k| c[k]).collect()
            }),
        });
    };
    let mut axes = Vec::new();
    for name in varied.iter().filter(|v| !over.contains(v)) {
        let log = ps.is_log(name);
        let (lo, hi) = match ps
            .sample
            .as_ref()
            .and_then(|s| s.ranges.iter().find(|r| &r.name == name))
        {
            Some(r) => (r.lo, r.hi),
            None => {
                let v = rows.iter().map(|r| r.params[name]);
                (
                    v.clone().fold(f64::INFINITY, f64::min),
                    v.fold(f64::NEG_INFINITY, f64::max),
                )
            }
        };
        axes.push(bin_axis(name, lo, hi, bins, log));
    }
    let ax2 = axes.clone();
    Ok(Kept {
        axes,
        cell: Box::new(move |r: &Row| ax2.iter().map(|a| bin_of(a, r.params[&a.name])).collect()),
    })
}

/// An axis whose values are the centres of `bins` equal bins of `lo..hi`.
fn bin_axis(name: &str, lo: f64, hi: f64, bins: u32, log: bool) -> Axis {
    let t = |x: f64| if log { x.ln() } else { x };
    let u = |x: f64| if log { x.exp() } else { x };
    let w = (t(hi) - t(lo)) / bins as f64;
    let values: Vec<f64> = (0..bins).map(|i| u(t(lo) + (i as f64 + 0.5) * w)).collect();
    Axis {
        start: values[0],
        stop: values[values.len() - 1],
        count: bins,
        scale: if log { Scale::Log } else { Scale::Linear },
        values,
        ..Axis::linear(name, 0.0, 0.0, 0)
    }
}

/// The bin of value `x` on a [`bin_axis`].
fn bin_of(a: &Axis, x: f64) -> u32 {
    let log = a.scale == Scale::Log;
    let t = |x: f64| if log { x.ln() } else { x };
    let n = a.count as f64;
    let w = if a.count > 1 {
        t(a.value(1)) - t(a.value(0))
    } else {
        1.0
    };
    let lo = t(a.value(0)) - w / 2.0;
    (((t(x) - lo) / w).floor().clamp(0.0, n - 1.0)) as u32
}

fn header_of(kept: &Kept, stat: Stat) -> String {
    let mut h: Vec<String> = kept.axes.iter().map(|a| a.name.clone()).collect();
    h.push("points".into());
    h.push("value".into());
    if let Stat::Window(_) = stat {
        h.extend([
            "window_lo".into(),
            "window_hi".into(),
            "window_points".into(),
        ]);
    }
    h.join(",")
}

/// A cell's statistic, and for a window its ends and length.
fn cell_value(stat: Stat, g: &[&Row], plan: &Plan, over: &[String]) -> (f64, Vec<String>) {
    let n = g.len() as f64;
    let fold = |f: fn(f64, f64) -> f64, init: f64, get: fn(&Row) -> Option<f64>| {
        let v = g.iter().filter_map(|r| get(r)).fold(init, f);
        if v.is_finite() {
            v
        } else {
            f64::NAN
        }
    };
    let metric = |m: usize| g.iter().filter_map(move |r| r.metrics[m]);
    match stat {
        Stat::Fraction(_) => {
            let all = |r: &&&Row| stat.conds().all(|c| r.holds(c));
            (g.iter().filter(all).count() as f64 / n, vec![])
        }
        Stat::Metric(agg, m) => {
            let (count, v) = match agg {
                Agg::Max => (1, metric(m).fold(f64::NEG_INFINITY, f64::max)),
                Agg::Min => (1, metric(m).fold(f64::INFINITY, f64::min)),
                Agg::Mean => (metric(m).count(), metric(m).sum::<f64>()),
            };
            let v = if agg == Agg::Mean {
                v / count as f64
            } else {
                v
            };
            (if v.is_finite() { v } else { f64::NAN }, vec![])
        }
        Stat::MaxLyapunov => (fold(f64::max, f64::NEG_INFINITY, |r| r.lyapunov), vec![]),
        Stat::MinLyapunov => (fold(f64::min, f64::INFINITY, |r| r.lyapunov), vec![]),
        Stat::MaxAttractors => (fold(f64::max, f64::NEG_INFINITY, |r| r.attractors), vec![]),
        Stat::Window(c) => window(c, g, plan, &over[0]),
    }
}

/// The longest run of consecutive values of axis `name` where class `c` holds.
fn window(c: ClassSel, g: &[&Row], plan: &Plan, name: &str) -> (f64, Vec<String>) {
    let k = plan
        .axes
        .iter()
        .position(|a| a.name == name)
        .expect("checked axis");
    let axis = &plan.axes[k];
    let mut holds = vec![false; axis.count as usize];
    for r in g {
        holds[plan.coords(r.point)[k] as usize] |= r.is(c);
    }
    let (mut best, mut start, mut run) = ((0, 0), 0, 0);
    for (i, &h) in holds.iter().enumerate() {
        if h {
            if run == 0 {
                start = i;
            }
            run += 1;
            if run > best.1 - best.0 {
                best = (start, start + run);
            }
        } else {
            run = 0;
        }
    }
    let len = best.1 - best.0;
    let share = len as f64 / axis.count as f64;
    match len {
        0 => (0.0, vec![String::new(), String::new(), "0".into()]),
        _ => (
            share,
            vec![
                axis.value(best.0 as u32).to_string(),
                axis.value(best.1 as u32 - 1).to_string(),
                len.to_string(),
            ],
        ),
    }
}

/// `reduce`'s map of a 2-axis result, titled `title`, its colour bar labelled `label`.
fn draw_map(
    plan: &Plan,
    axes: &[Axis],
    values: &BTreeMap<Vec<u32>, f64>,
    ((title, label), look): ((&str, &str), &crate::sink::figure::Look),
    out: &Path,
) -> anyhow::Result<String> {
    let (nx, ny) = (axes[0].count as usize, axes[1].count as usize);
    let mut grid_values = vec![f64::NAN; nx * ny];
    for (k, v) in values {
        grid_values[k[1] as usize * nx + k[0] as usize] = *v;
    }
    let finite: Vec<f64> = grid_values
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    let lo = finite
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
        .min(0.0);
    let hi = finite
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max)
        .max(lo + 1e-12);
    let name = crate::outputs::REDUCED_MAP;
    let path = out.join(name);
    let grid = crate::sink::map::Grid::new(&axes[0], &axes[1], 0, title.to_string());
    crate::sink::basins::scalar_map(plan, &grid, (&grid_values, label), (lo, hi), look, &path)?;
    Ok(name.to_string())
}

/// A row's period code (p, 0 non-synchronous, -1 diverged), as the period map colours it.
fn code(r: &Row) -> i32 {
    match r.status.as_str() {
        "periodic" => r.period as i32,
        "diverged" => -1,
        _ => 0,
    }
}

/// For a point list or sample: `pairs.png` (every pair of varied parameters, a point per
/// row coloured by class) and `class_fractions.csv` (per parameter, in `bins` bins, the
/// fraction of points in each class bucket of the period map).
fn sample_figures(
    plan: &Plan,
    rows: &[Row],
    (bins, look): (u32, &crate::sink::figure::Look),
    out: &Path,
) -> anyhow::Result<Vec<String>> {
    let Some(ps) = &plan.points else {
        return Ok(Vec::new());
    };
    let names: Vec<String> = ps
        .param_indices()
        .iter()
        .map(|&i| PARAM_NAMES[i].to_string())
        .collect();
    // The default palette's buckets, with ASCII column names (P5-P7, other_periodic).
    let palette = crate::sink::figure::Palette::default();
    let mut table = String::from("parameter,bin_lo,bin_hi,points");
    for l in palette.labels() {
        table += &format!(",{}", l.replace(' ', "_").replace('–', "-"));
    }
    for name in &names {
        let log = ps.is_log(name);
        let v: Vec<f64> = rows.iter().map(|r| r.params[name]).collect();
        let (lo, hi) = (
            v.iter().copied().fold(f64::INFINITY, f64::min),
            v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        );
        let axis = bin_axis(name, lo, hi.max(lo * (1.0 + 1e-12) + 1e-300), bins, log);
        let mut counts = vec![vec![0u64; palette.len()]; bins as usize];
        for r in rows {
            counts[bin_of(&axis, r.params[name]) as usize][palette.bucket(code(r))] += 1;
        }
        let t = |x: f64| if log { x.ln() } else { x };
        let u = |x: f64| if log { x.exp() } else { x };
        let w = (t(hi) - t(lo)) / bins as f64;
        for (b, c) in counts.iter().enumerate() {
            let n: u64 = c.iter().sum();
            let (a, z) = (u(t(lo) + b as f64 * w), u(t(lo) + (b + 1) as f64 * w));
            table += &format!("\n{name},{a},{z},{n}");
            for k in c {
                table += &format!(
                    ",{}",
                    if n == 0 {
                        String::new()
                    } else {
                        (*k as f64 / n as f64).to_string()
                    }
                );
            }
        }
    }
    table.push('\n');
    crate::jobs::checkpoint::write_durable(
        &out.join(crate::outputs::CLASS_FRACTIONS),
        table.as_bytes(),
    )?;
    let mut written = vec![crate::outputs::CLASS_FRACTIONS.to_string()];
    if names.len() >= 2 {
        let points: Vec<(Vec<f64>, i32)> = rows
            .iter()
            .map(|r| (names.iter().map(|n| r.params[n]).collect(), code(r)))
            .collect();
        let axes: Vec<(String, bool)> = names.iter().map(|n| (n.clone(), ps.is_log(n))).collect();
        crate::sink::png::pairs_figure(&axes, &points, look, &out.join(crate::outputs::PAIRS))?;
        written.push(crate::outputs::PAIRS.to_string());
    }
    Ok(written)
}
