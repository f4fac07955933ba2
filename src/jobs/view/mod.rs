//! `rotorsweep view DIR`: one self-contained `DIR/view.html` to explore a finished scan in a
//! browser, with no server and no network: the period map (or, for a 1-axis scan, the
//! bifurcation diagram) on a canvas, the Lyapunov and attractor maps when the scan has
//! them, with `--floquet` the stability margin and the located bifurcations' markers (a
//! toggle), a hover readout of each cell, a click panel with the cell's section hits, zoom and
//! pan, and a "rescan this region" box that prints the exact `rotorsweep scan` command for
//! the visible region at a chosen resolution.
//!
//! Everything the page shows is embedded as one JSON object: per point its period code
//! (i16), exponent (f32) and attractor count (u8) as base64 little-endian arrays, and a
//! subsample of its section hits (x_J, y_J as f32): the first `k` recorded hits of every
//! point, `k` chosen so that at most [`HIT_BUDGET`] hits are embedded (the page states the
//! limit). A 256 x 256 map embeds 16 hits a point (about 11 MB); 1024 x 1024 embeds one.
//! The page (`page.html`) draws the map from an offscreen image of one pixel per cell, so
//! zoom and pan redraw one image, not a million rectangles.

use crate::engine::metrics::METRIC_NAMES;
use crate::sink::metric_map::{scale_of, Scale, VIRIDIS};
use std::path::{Path, PathBuf};

use base64::Engine as _;
use serde_json::{json, Value};

use crate::jobs::plot::{forward_codes, forward_column, hits_path};
use crate::jobs::scandir::ScanRecord;
use crate::jobs::scandir::Scope;
use crate::model::{Params, PARAM_NAMES, STATE_NAMES};
use crate::outputs::{write_durable, VIEW_HTML};
use crate::plan::Coverage;
use crate::plan::{default_chaos_threshold, Numerics, Plan, StartMode};
use crate::sink::figure::{symbol, Palette};
use crate::InputError;

/// Most section hits embedded in one page (x_J and y_J of each, as f32).
pub const HIT_BUDGET: u64 = 1 << 20;
/// Most hits embedded per point.
pub const MAX_HITS_PER_POINT: u64 = 32;

const PAGE: &str = include_str!("page.html");
const DATA_MARK: &str = "/*ROTORSWEEP_DATA*/";

/// Write `dir/view.html` (durably) and return its path and the points it shows. `scope`
/// [`Scope::Partial`] accepts a shard; the page then says which points it holds.
pub fn write_view(
    dir: &Path,
    palette: &Palette,
    scope: Scope,
) -> anyhow::Result<(PathBuf, Coverage)> {
    let scan = crate::jobs::scandir::ScanDir::open(dir, "view", scope)?;
    let plan = scan.plan;
    if plan.axes.is_empty() || plan.points.is_some() {
        return Err(InputError::new(format!(
            "view {}: a grid scan with 1 or more parameter axes is needed (this one is a {}); \
             see its figures with `rotorsweep plot`",
            dir.display(),
            if plan.points.is_some() {
                "point list or sample"
            } else {
                "basin scan"
            }
        ))
        .into());
    }
    let mut data = page_data(dir, &plan, palette)?;
    if let Some(label) = scan.coverage.label() {
        let p = &scan.coverage.points;
        data["partial"] = json!({"label": label, "points": [p.start, p.end]});
    }
    let html = PAGE.replacen(DATA_MARK, &script_json(&data)?, 1);
    let path = dir.join(VIEW_HTML);
    write_durable(&path, html.as_bytes())?;
    Ok((path, scan.coverage))
}

/// `data` as JSON that is inert inside a `<script>` element whatever its strings hold:
/// `<`, `>` and `&` (which only occur inside strings) are written as `\u003c`, `\u003e`,
/// `\u0026`, so no `</script>`, `<!--` or entity can end or change the element; the page
/// reads it with `JSON.parse`, which restores them.
pub fn script_json(data: &Value) -> anyhow::Result<String> {
    let text = serde_json::to_string(data)?;
    Ok(text
        .replace('<', "\\u003c")
        .replace('>', "\\u003e")
        .replace('&', "\\u0026"))
}

/// The forward sweep's rows of `bifurcations.csv` (`--floquet`), for the page's markers:
/// axis index, located value, type and the pair's lower point.
fn bifurcations_json(dir: &Path, plan: &Plan) -> anyhow::Result<Vec<Value>> {
    let found = crate::sink::bifurcations::read(dir)?.unwrap_or_default();
    Ok(found
        .iter()
        .filter(|b| !b.backward)
        .filter_map(|b| {
            let axis = plan.axes.iter().position(|a| a.name == b.axis)?;
            Some(json!({"axis": axis, "at": b.at, "type": b.kind.name(), "from": b.from}))
        })
        .collect())
}

fn b64(bytes: &[u8]) -> String {
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

/// Most points whose orbit metrics the page embeds.
pub const METRIC_BUDGET_POINTS: u64 = 1 << 18;

/// The JSON object the page reads.
fn page_data(dir: &Path, plan: &Plan, palette: &Palette) -> anyhow::Result<Value> {
    let n = plan.n_points() as usize;
    let codes: Vec<i16> = forward_codes(dir, plan)?
        .iter()
        .map(|&c| c as i16)
        .collect();
    let column = |name: &str| forward_column(dir, plan, name);
    let lle = column("lyapunov")?.map(|v| {
        let f: Vec<f32> = v.iter().map(|x| x.map_or(f32::NAN, |x| x as f32)).collect();
        b64(bytemuck::cast_slice(&f))
    });
    // Attractors and families per point, a byte each (a scan from before families has none).
    let counts = |name: &str| match plan.multi_start() {
        true => column(name).map(|c| {
            c.map(|v| {
                let a: Vec<u8> = v
                    .iter()
                    .map(|x| x.map_or(0, |x| x.min(255.0) as u8))
                    .collect();
                b64(&a)
            })
        }),
        false => Ok(None),
    };
    let (attractors, families) = (counts("attractors")?, counts("families")?);
    // Every orbit metric the summary has: a layer each, and the readout's rows; up to a
    // budget of points (each costs 8 f32s, 43 bytes of base64: 2.9 MB at 65,536 points).
    let mut metrics = Vec::new();
    let embed = n as u64 <= METRIC_BUDGET_POINTS;
    let note = (!embed).then(|| {
        format!(
            "orbit metrics: not embedded above {METRIC_BUDGET_POINTS} points (their maps are \
             beside the scan)"
        )
    });
    // With --floquet, the stability margin is a layer too.
    let names = METRIC_NAMES.iter().chain(&["stability_margin"]);
    for name in names.filter(|_| embed) {
        if let Some(v) = column(name)? {
            let f: Vec<f32> = v.iter().map(|x| x.map_or(f32::NAN, |x| x as f32)).collect();
            let scale = match scale_of(name) {
                Scale::Share => "share",
                Scale::Magnitude => "magnitude",
                Scale::Diverging => "diverging",
                Scale::Unit => "unit",
            };
            let values = b64(bytemuck::cast_slice(&f));
            metrics.push(json!({"name": name, "scale": scale, "values": values}));
        }
    }
    let engine = engine_of(dir);
    Ok(json!({
        "dir": dir.display().to_string(),
        "axes": plan.axes.iter().map(|a| json!({
            "name": a.name,
            "symbol": symbol(&a.name),
            "log": a.scale == crate::plan::Scale::Log,
            "listed": !a.values.is_empty(),
            "values": (0..a.count).map(|i| a.value(i)).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
        "fixed": fixed_params(plan),
        "start": plan.start,
        "n_points": n,
        "max_period": plan.numerics.max_period,
        "palette": palette_json(palette, plan.numerics.max_period),
        "codes": b64(bytemuck::cast_slice(&codes)),
        "lyapunov": lle,
        "attractors": attractors,
        "families": families,
        "metrics": metrics,
        "metrics_note": note,
        "bifurcations": bifurcations_json(dir, plan)?,
        "viridis": VIRIDIS,
        "hits": hits_json(dir, plan, false)?,
        "back": back_json(dir, plan)?,
        "rescan": rescan_flags(plan, &engine),
        "engine": engine,
    }))
}

/// The parameters not on an axis, name -> (symbol, value).
fn fixed_params(plan: &Plan) -> Vec<Value> {
    PARAM_NAMES
        .iter()
        .enumerate()
        .filter(|(_, n)| !plan.axes.iter().any(|a| a.name == **n))
        .map(|(i, n)| json!([n, symbol(n), plan.params.get(i)]))
        .collect()
}

fn palette_json(p: &Palette, max_period: u32) -> Value {
    let hex = |c: plotters::style::RGBColor| format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2);
    // The page needs the bucket of any code up to max_period: send the table.
    let table: Vec<usize> = (-1..=max_period as i32).map(|c| p.bucket(c)).collect();
    json!({
        "labels": p.labels(),
        "colors": p.colors().into_iter().map(hex).collect::<Vec<_>>(),
        "others": p.others(max_period),
        "bucket_of_code_from_minus_1": table,
    })
}

/// The engine that made the scan, from `scan.json`: one of `--engine`'s names, else
/// `auto` (an edited record cannot put other words into the rescan command).
fn engine_of(dir: &Path) -> String {
    use crate::names::Named;
    ScanRecord::read(dir)
        .ok()
        .map(|r| r.engine.name)
        .filter(|s| crate::engine::kind::EngineKind::names().contains(&s.as_str()))
        .unwrap_or_else(|| "auto".into())
}

/// The first `k` recorded hits (x_J, y_J) of every point's forward run from its first
/// start, `k` = min(record, [`MAX_HITS_PER_POINT`], [`HIT_BUDGET`] / points) (at least 1).
/// A `--continuation both` scan's backward sweep: its period codes and hits, as the
/// forward ones (`Value::Null` for a one-way scan).
fn back_json(dir: &Path, plan: &Plan) -> anyhow::Result<Value> {
    if plan.directions() != 2 {
        return Ok(Value::Null);
    }
    let codes: Vec<i16> = crate::jobs::plot::direction_codes(dir, plan, true)?
        .iter()
        .map(|&c| c as i16)
        .collect();
    Ok(json!({
        "codes": b64(bytemuck::cast_slice(&codes)),
        "hits": hits_json(dir, plan, true)?,
    }))
}

/// Up to a budget of each point's first start's section hits (xj, yj) on the forward sweep,
/// or with `backward` the backward one.
fn hits_json(dir: &Path, plan: &Plan, backward: bool) -> anyhow::Result<Value> {
    let path = hits_path(dir);
    let Ok(bytes) = std::fs::read(&path) else {
        return Ok(Value::Null);
    };
    let n = plan.n_points();
    let k = (HIT_BUDGET / n.max(1))
        .clamp(1, MAX_HITS_PER_POINT)
        .min(plan.numerics.record as u64) as usize;
    let mut count = vec![0u8; n as usize];
    let mut xy = vec![f32::NAN; n as usize * k * 2];
    let (ix, iy) = (2, 3);
    let fs = crate::jobs::hits::read_batches(
        &bytes,
        |b| {
            for (run, s) in b.hits() {
                let rp = plan.run_point(run);
                if rp.backward != backward || rp.start != 0 {
                    continue;
                }
                let p = rp.point as usize;
                let c = count[p] as usize;
                if c < k {
                    xy[(p * k + c) * 2] = s[ix] as f32;
                    xy[(p * k + c) * 2 + 1] = s[iy] as f32;
                    count[p] += 1;
                }
            }
            Ok(())
        },
        |_, _| Ok(()),
    );
    if let Some(e) = fs.error {
        anyhow::bail!("{}: {e}", path.display());
    }
    Ok(json!({
        "per_point": k,
        "record": plan.numerics.record,
        "budget": HIT_BUDGET,
        "coords": [STATE_NAMES[ix], STATE_NAMES[iy]],
        "symbols": [symbol(STATE_NAMES[ix]), symbol(STATE_NAMES[iy])],
        "count": b64(&count),
        "xy": b64(bytemuck::cast_slice(&xy)),
    }))
}

/// The `rotorsweep scan` flags that reproduce everything of `plan` but its first two axes
/// (first axis only for a 1-axis scan) and the values of its further axes, which the page
/// writes for the visible region and slice. Flags at their defaults are left out. Each flag
/// is its words (`["--set", "mu=0.2"]`); the page shell-quotes every word.
pub fn rescan_flags(plan: &Plan, engine: &str) -> Vec<Vec<String>> {
    let mut f = Vec::new();
    let seed = Params::default();
    for (i, name) in PARAM_NAMES.iter().enumerate() {
        let on_axis = plan.axes.iter().any(|a| a.name == *name);
        if !on_axis && plan.params.get(i) != seed.get(i) {
            f.push(words("--set", format!("{name}={}", plan.params.get(i))));
        }
    }
    for a in &plan.state_axes {
        f.push(words("--axis", a.to_string()));
    }
    if plan.initial != crate::plan::Plan::new(Vec::new()).initial {
        let s: Vec<String> = plan.initial.iter().map(|x| x.to_string()).collect();
        f.push(words("--initial", s.join(",")));
    }
    if let Some(st) = &plan.starts {
        f.push(words("--starts", st.count.to_string()));
        for r in &st.ranges {
            f.push(words(
                "--start-range",
                format!("{}={}:{}", r.name, r.lo, r.hi),
            ));
        }
        f.push(words("--start-seed", st.seed.to_string()));
    }
    match plan.start {
        StartMode::Fresh => {}
        StartMode::Continuation => f.push(vec!["--continuation".into()]),
        StartMode::Both => f.push(words("--continuation", "both".into())),
    }
    f.extend(numerics_flags(&plan.numerics, plan.start));
    f.push(words("--engine", engine.to_string()));
    f
}

fn words(flag: &str, value: String) -> Vec<String> {
    vec![flag.to_string(), value]
}

/// The numerics flags that differ from their defaults.
fn numerics_flags(n: &Numerics, start: StartMode) -> Vec<Vec<String>> {
    let d = Numerics::default();
    let mut f = Vec::new();
    let mut num = |flag: &str, v: f64, dv: f64| {
        if v != dv {
            f.push(words(&format!("--{flag}"), v.to_string()));
        }
    };
    num("transient", n.transient as f64, d.transient as f64);
    num("record", n.record as f64, d.record as f64);
    num("max-step", n.max_step, d.max_step);
    num("tol", n.tol, d.tol);
    num("max-period", n.max_period as f64, d.max_period as f64);
    num("rtol", n.rtol, d.rtol);
    num("atol", n.atol, d.atol);
    if n.lyapunov {
        f.push(vec!["--lyapunov".into()]);
        if n.chaos_threshold != default_chaos_threshold() {
            f.push(words("--chaos-threshold", n.chaos_threshold.to_string()));
        }
    }
    // Early exit is on by default for fresh starts, off for continuation.
    match (start == StartMode::Fresh && !n.lyapunov, n.early_exit) {
        (true, false) => f.push(vec!["--no-early-exit".into()]),
        (false, true) => f.push(vec!["--early-exit".into()]),
        _ => {}
    }
    f
}
