//! Tracks: a multi-start scan's attractors followed along its first axis, as Attractors.jl's
//! continuation matches the attractors of neighbouring parameter values (issue 37).
//!
//! Each attractor of a point is **transported** to the next point of its line (the first
//! axis's neighbour, the other axes and the direction the same, in the sweep's order: a
//! backward sweep's rows from the high end down): its final state is run at the next point's
//! parameters on the CPU in f64 (the scan's numerics, early exit on), and the run is matched
//! against that point's attractors of its class: a cycle goes to the attractor whose section
//! point is nearest one of its hits (Attractors.jl's matching by state-space distance, with
//! no threshold: next to a bifurcation a transported run converges too slowly to come within
//! the `CYCLE_TOL_FACTOR` x `--tol` that groups starts), a cloud to one whose traced cloud
//! (the attractor's final state over `--record` periods) the cloud rules of
//! [`crate::attractor`] match. So a track is a state carried across parameters, not a guess
//! from similar numbers.
//!
//! An attractor that some previous attractor reaches continues the track of the largest of
//! them (by basin fraction); the others end there (a merger is a death of the smaller). One
//! that none reaches is a birth. A track whose attractor reaches none of the next point's
//! attractors (or diverges) ends. Tracks are numbered from 0 in the order they are born, line
//! by line; `attractors.csv` gets a `track` column after `family` (empty for the
//! diverged outcome), rewritten whole (`.partial`, fsync, rename).

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context;
use rayon::prelude::*;

use crate::attractor::Feature;
use crate::classify::{run_class, Class};
use crate::engine::cpu::run_point;
use crate::engine::run::Stop;
use crate::family::trace;
use crate::model::{State, STATE_NAMES};
use crate::outputs::{write_durable, ATTRACTORS};
use crate::plan::Plan;

/// One attractor row of `attractors.csv`, as tracking reads it.
#[derive(Debug, Clone)]
struct Row {
    point: u64,
    backward: bool,
    attractor: i64,
    class: Class,
    fraction: f64,
    section: [f64; 4],
    last: State<f64>,
}

/// A line of the first axis: the other axes' coordinates and the direction.
type LineKey = (Vec<u32>, bool);

/// Give `dir`'s `attractors.csv` its `track` column (see the module's rules); the number of
/// tracks over all lines. Nothing for plans without starts or with a first axis of one
/// value.
pub fn write_tracks(plan: &Plan, dir: &Path) -> anyhow::Result<Option<u64>> {
    if !plan.multi_start() || plan.axes.first().is_none_or(|a| a.count < 2) {
        return Ok(None);
    }
    let path = dir.join(ATTRACTORS);
    let (header, records) = read_table(&path)?;
    let rows = parse_rows(&header, &records).with_context(|| path.display().to_string())?;
    let tracks = assign(plan, &rows);
    let count = tracks.iter().flatten().max().map_or(0, |m| m + 1);
    write_table(&path, &header, &records, &tracks)?;
    Ok(Some(count))
}

fn read_table(path: &Path) -> anyhow::Result<(Vec<String>, Vec<csv::StringRecord>)> {
    let mut r = csv::Reader::from_path(path).with_context(|| path.display().to_string())?;
    let header = r.headers()?.iter().map(String::from).collect();
    let records = r.records().collect::<Result<_, _>>()?;
    Ok((header, records))
}

fn parse_rows(header: &[String], records: &[csv::StringRecord]) -> anyhow::Result<Vec<Row>> {
    let col = |n: &str| {
        header
            .iter()
            .position(|h| h == n)
            .with_context(|| format!("no '{n}' column"))
    };
    let (ip, ia, iper, ifr) = (
        col("point")?,
        col("attractor")?,
        col("period")?,
        col("fraction")?,
    );
    let idir = header.iter().position(|h| h == "direction");
    let isec: Vec<usize> = ["xd", "yd", "xj", "yj"]
        .iter()
        .map(|n| col(n))
        .collect::<Result<_, _>>()?;
    let ifin: Vec<usize> = STATE_NAMES
        .iter()
        .map(|n| col(&format!("final_{n}")))
        .collect::<Result<_, _>>()?;
    let num = |r: &csv::StringRecord, i: usize| r[i].parse::<f64>().unwrap_or(f64::NAN);
    records
        .iter()
        .map(|r| {
            Ok(Row {
                point: r[ip].parse()?,
                backward: idir.is_some_and(|d| &r[d] == "backward"),
                attractor: r[ia].parse()?,
                class: Class::from_code(r[iper].parse()?),
                fraction: r[ifr].parse()?,
                section: std::array::from_fn(|k| num(r, isec[k])),
                last: std::array::from_fn(|k| num(r, ifin[k])),
            })
        })
        .collect()
}

/// Each row's track, none for the diverged outcome.
fn assign(plan: &Plan, rows: &[Row]) -> Vec<Option<u64>> {
    // Rows by line, then by position along the line in the sweep's order.
    let mut lines: BTreeMap<LineKey, BTreeMap<u32, Vec<usize>>> = BTreeMap::new();
    for (k, r) in rows.iter().enumerate() {
        if r.attractor < 0 {
            continue;
        }
        let c = plan.coords(r.point);
        let key = (c[1..plan.axes.len()].to_vec(), r.backward);
        lines
            .entry(key)
            .or_default()
            .entry(c[0])
            .or_default()
            .push(k);
    }
    // Every transport at once, on all cores: (from row, to position's rows) -> to row.
    let mut steps: Vec<(usize, Vec<usize>)> = Vec::new();
    for (key, at) in &lines {
        let order = ordered(at, key.1);
        for w in order.windows(2) {
            for &from in w[0] {
                steps.push((from, w[1].clone()));
            }
        }
    }
    // Each non-synchronous target's cloud once (not once per run that may land on it).
    let clouds: Vec<Option<Feature>> = (0..rows.len())
        .into_par_iter()
        .map(|k| {
            let r = &rows[k];
            (r.attractor >= 0 && r.class == Class::NonSync).then(|| {
                let params = plan.point_params(r.point);
                // A cloud that diverges within `--record` periods matches nothing.
                let hits = trace(
                    &params,
                    plan.numerics.max_step,
                    r.last,
                    plan.numerics.record,
                )
                .unwrap_or_default();
                Feature::of(Class::NonSync, &hits)
            })
        })
        .collect();
    let landed: Vec<Option<usize>> = steps
        .par_iter()
        .map(|(from, to)| transport(plan, (rows, &clouds), *from, to))
        .collect();
    let reached: BTreeMap<usize, Option<usize>> = steps.iter().map(|s| s.0).zip(landed).collect();
    let mut out: Vec<Option<u64>> = vec![None; rows.len()];
    let mut next = 0u64;
    for (key, at) in &lines {
        let order = ordered(at, key.1);
        let mut prev: &[usize] = &[];
        for here in order {
            for &k in here {
                // The previous attractors that landed here, largest basin first.
                let mut from: Vec<usize> = prev
                    .iter()
                    .copied()
                    .filter(|p| reached.get(p).copied().flatten() == Some(k))
                    .collect();
                from.sort_by(|a, b| rows[*b].fraction.total_cmp(&rows[*a].fraction));
                let track = match from.first().and_then(|f| out[*f]) {
                    Some(t) => t,
                    None => {
                        next += 1;
                        next - 1
                    }
                };
                out[k] = Some(track);
            }
            prev = here;
        }
    }
    out
}

/// A line's positions' rows in the sweep's order (descending for a backward sweep).
fn ordered(at: &BTreeMap<u32, Vec<usize>>, backward: bool) -> Vec<&Vec<usize>> {
    let mut v: Vec<&Vec<usize>> = at.values().collect();
    if backward {
        v.reverse();
    }
    v
}

/// Where attractor row `from` lands at the next point, among rows `to` (all of one point);
/// `clouds` are the rows' traced clouds (non-synchronous rows).
fn transport(
    plan: &Plan,
    (rows, clouds): (&[Row], &[Option<Feature>]),
    from: usize,
    to: &[usize],
) -> Option<usize> {
    let next = rows[*to.first()?].point;
    let params = plan.point_params(next);
    let mut p = plan.clone();
    p.numerics.early_exit = !p.numerics.lyapunov;
    let start = rows[from].last;
    if !start.iter().all(|x| x.is_finite()) {
        return None;
    }
    let run = run_point::<f64>(&p, &params, start, &Stop::default());
    let class = run_class(&run, &p.numerics);
    // Same class, then the nearest by state: a cycle by its hits' distance to the
    // attractor's section point, a cloud only where the cloud rules match.
    let distance = |k: usize| -> Option<f64> {
        let a = &rows[k];
        match (class, a.class) {
            (Class::Periodic(x), Class::Periodic(y)) if x == y => {
                let cycle = &run.hits[run.hits.len().saturating_sub(x as usize)..];
                let d = |h: &State<f64>| {
                    (0..4)
                        .map(|i| (h[i] - a.section[i]).abs())
                        .fold(0.0, f64::max)
                };
                cycle.iter().map(d).min_by(f64::total_cmp)
            }
            (Class::NonSync, Class::NonSync) => clouds[k]
                .as_ref()
                .filter(|c| Feature::of(Class::NonSync, &run.hits).same(c, p.numerics.tol))
                .map(|_| 0.0),
            _ => None,
        }
    };
    to.iter()
        .filter_map(|&k| Some((k, distance(k)?)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(k, _)| k)
}

/// `path` rewritten with a `track` column after `family` (replacing one already there).
fn write_table(
    path: &Path,
    header: &[String],
    records: &[csv::StringRecord],
    tracks: &[Option<u64>],
) -> anyhow::Result<()> {
    let old = header.iter().position(|h| h == "track");
    let at = header
        .iter()
        .position(|h| h == "family")
        .map_or(header.len(), |f| f + 1);
    let place = |fields: Vec<String>, v: String| {
        let mut f = fields;
        if let Some(o) = old {
            f.remove(o);
        }
        let at = match old {
            Some(o) if o < at => at - 1,
            _ => at,
        };
        f.insert(at.min(f.len()), v);
        f
    };
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(place(header.to_vec(), "track".into()))?;
    for (r, t) in records.iter().zip(tracks) {
        let fields: Vec<String> = r.iter().map(String::from).collect();
        w.write_record(place(fields, t.map_or(String::new(), |t| t.to_string())))?;
    }
    let bytes = w.into_inner().map_err(|e| anyhow::anyhow!("{e}"))?;
    write_durable(path, &bytes)
}
