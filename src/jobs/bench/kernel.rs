//! `rotorsweep bench --kernel`: the GPU kernel's own rate, not the host's.
//!
//! A scan's wall time on a fast GPU is set by what is not the kernel: start-up, pipeline
//! compilation, the first round's latency, reading back and parsing results (a 64k-point
//! fresh scan is about 0.06 s of H100 work, issue 39). So each figure here is a difference:
//! the same points run twice without early exit, with a transient of `periods` and of
//! 5 x `periods` (2 periods recorded each), and the steady-state rate is the extra
//! lane-steps of the long run over its extra seconds. What both runs pay once (uploads,
//! the last points' tail, readback of the hits, which are the same count) cancels; what
//! grows with the periods (the steps, the rounds' submissions and stop checks) stays in.
//! The single runs' own rates are shown beside it, so the gap is what the host costs.
//!
//! Rows: every adapter in both loop shapes at its own lanes in flight, then with `lanes`
//! each count in the adapter's shape (a rate against lanes-in-flight curve: where it
//! flattens is the device's resident capacity).

use std::time::Instant;

use serde::Serialize;

use super::{workload, FLOPS_PER_LANE_STEP};
use crate::engine::gpu::queue::LoopShape;
use crate::engine::gpu::{GpuContext, GpuEngine};
use crate::engine::Engine;
use crate::plan::Plan;

/// How much longer the long run's transient is than the short one's.
pub const LONG_OVER_SHORT: u32 = 5;

/// One timed run.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Timed {
    pub periods: u32,
    pub wall_s: f64,
    pub lane_steps: u64,
}

/// One row: an adapter, a loop shape and a count of lanes in flight.
#[derive(Debug, Clone, Serialize)]
pub struct KernelRow {
    pub adapter: String,
    pub shape: String,
    /// Lanes in flight asked for (`None`: the adapter's own count), and the mean a dispatch
    /// of the long run held.
    pub lanes_asked: Option<u32>,
    pub lanes_in_flight: f64,
    pub points: u64,
    pub short: Timed,
    pub long: Timed,
    /// Extra lane-steps of the long run over its extra seconds.
    pub steady_lane_steps_per_s: f64,
    pub steady_gflops: f64,
    /// The long run's useful lane-steps over the lane-step slots it issued.
    pub lane_utilisation: f64,
}

/// The two plans of a row: `runs` points of the bench workload without early exit, a
/// transient of `periods` and of [`LONG_OVER_SHORT`] times that.
fn plans(runs: u64, periods: u32) -> anyhow::Result<(Plan, Plan)> {
    let mut short = workload(runs, 4, 1);
    short.numerics.early_exit = false;
    short.numerics.record = 2;
    short.numerics.max_period = 1;
    short.numerics.transient = periods;
    let mut long = short.clone();
    long.numerics.transient = periods * LONG_OVER_SHORT;
    short.validate()?;
    long.validate()?;
    Ok((short, long))
}

/// Time one run of every point of `plan`.
fn time(g: &mut GpuEngine, plan: &Plan) -> anyhow::Result<(Timed, f64, f64)> {
    let t0 = Instant::now();
    let runs = g.run(plan, 0..plan.n_runs())?;
    let wall_s = t0.elapsed().as_secs_f64();
    std::hint::black_box(runs);
    let lane_steps = g.lane_steps();
    let st = g.dispatch_stats().unwrap_or_default();
    let timed = Timed {
        periods: plan.numerics.transient + plan.numerics.record,
        wall_s,
        lane_steps,
    };
    let lanes = st.lanes as f64 / st.dispatches.max(1) as f64;
    Ok((
        timed,
        lanes,
        lane_steps as f64 / st.lane_slots.max(1) as f64,
    ))
}

/// One row: the short and the long run on `g` as it is set up.
fn row(
    g: &mut GpuEngine,
    (short, long): &(Plan, Plan),
    asked: Option<u32>,
) -> anyhow::Result<KernelRow> {
    super::warm_up(g, short)?;
    let (s, ..) = time(g, short)?;
    let (l, lanes, utilisation) = time(g, long)?;
    let steady = (l.lane_steps - s.lane_steps) as f64 / (l.wall_s - s.wall_s).max(1e-9);
    Ok(KernelRow {
        adapter: g.adapter().label(),
        shape: g.shape().name().into(),
        lanes_asked: asked,
        lanes_in_flight: lanes,
        points: short.n_runs(),
        short: s,
        long: l,
        steady_lane_steps_per_s: steady,
        steady_gflops: steady * FLOPS_PER_LANE_STEP / 1e9,
        lane_utilisation: utilisation,
    })
}

/// Every adapter's rows: both loop shapes at its own lanes in flight, then each of `lanes`
/// in its own shape. `each` sees every row as it is measured (a record written as it goes).
pub fn run(
    runs: u64,
    periods: u32,
    lanes: &[u32],
    each: &mut dyn FnMut(&KernelRow),
) -> anyhow::Result<Vec<KernelRow>> {
    let pair = plans(runs, periods)?;
    let adapters = crate::engine::gpu::list_adapters();
    if adapters.is_empty() {
        let no = "bench --kernel: no GPU adapter found (`rotorsweep adapters`)";
        return Err(crate::InputError::new(no).into());
    }
    let mut rows = Vec::new();
    for (i, a) in adapters.iter().enumerate() {
        let own = LoopShape::for_adapter(a.is_software())?;
        let other = match own {
            LoopShape::Flat => LoopShape::PeriodLoop,
            LoopShape::PeriodLoop => LoopShape::Flat,
        };
        let mut g = GpuEngine::new(GpuContext::open_index(i)?, own);
        for shape in [own, other] {
            g.set_shape(shape);
            rows.push(row(&mut g, &pair, None)?);
            each(&rows[rows.len() - 1]);
        }
        g.set_shape(own);
        for &n in lanes {
            g.set_lanes_in_flight(Some(n));
            rows.push(row(&mut g, &pair, Some(n))?);
            each(&rows[rows.len() - 1]);
        }
    }
    Ok(rows)
}

/// The table's header (Markdown), for a record written row by row.
pub fn markdown_header() -> String {
    "| adapter | loop | lanes asked | lanes in flight | points | short run: periods, s, \
     lane-steps/s | long run: periods, s, lane-steps/s | steady lane-steps/s | steady GFLOP/s \
     | lane utilisation |\n|---|---|---|---|---|---|---|---|---|---|\n"
        .into()
}

/// One row of the table (Markdown).
pub fn markdown_row(r: &KernelRow) -> String {
    let run = |t: &Timed| {
        format!(
            "{}, {:.3}, {:.3e}",
            t.periods,
            t.wall_s,
            t.lane_steps as f64 / t.wall_s
        )
    };
    format!(
        "| {} | {} | {} | {:.0} | {} | {} | {} | {:.3e} | {:.0} | {:.1} % |\n",
        r.adapter,
        r.shape,
        r.lanes_asked.map_or("adapter's".into(), |n| n.to_string()),
        r.lanes_in_flight,
        r.points,
        run(&r.short),
        run(&r.long),
        r.steady_lane_steps_per_s,
        r.steady_gflops,
        100.0 * r.lane_utilisation
    )
}
