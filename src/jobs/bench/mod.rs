//! `rotorsweep bench`: the same fixed workload on every engine, timed, in one table.
//!
//! Workload: a fresh Omega x K scan (Omega 0.5..3, K 0..5, the seed's other parameters),
//! `--runs` runs, `--periods` forcing periods each (half transient, half recorded), hits
//! kept in memory and classified but not written, so the figure is the engine's. With
//! `--starts S` the runs are `runs / S` grid points of S starts each (Sobol in
//! xj, yj = -0.4..0.4), and the timed work includes grouping each point's starts into
//! attractors ([`crate::attractor`]): the rate of a multi-start scan. Engines:
//! every wgpu adapter present, `cpu` and `cpu-f32` (SIMD lanes) on 1 thread and all threads,
//! `cpu-scalar` (one scalar f64 point per thread: the straightforward baseline) on all
//! threads, and `rk45` on a 1/16 subset (it is that much slower).
//!
//! A lane-step is one RK4 step of one point. By hand from `model::rhs` and `rk4::step` (see
//! `docs/performance.md`) one lane-step is [`FLOPS_PER_LANE_STEP`] floating-point operations
//! (divisions and square roots counted as one); GFLOP/s = lane-steps/s x that / 1e9.

use std::time::Instant;

use serde::Serialize;

use crate::classify::run_class;
use crate::engine::cpu::{CpuEngine, ScalarEngine};
use crate::engine::gpu::queue::LoopShape;
use crate::engine::gpu::{GpuContext, GpuEngine};
use crate::engine::rk45::Rk45Engine;
use crate::engine::run::lane_steps;
use crate::engine::{Engine, PointRun};
use crate::outcome::TileOutcome;
use crate::plan::{Axis, Plan, StartRange, Starts};

pub mod emulate;
pub mod kernel;

/// Floating-point operations of one RK4 step of the rotor (450; derivation in
/// `docs/performance.md`).
pub const FLOPS_PER_LANE_STEP: f64 = 450.0;

/// The plan `bench --emulate` schedules: a `grid` x `grid` Omega x K map, Omega 0.05..5
/// (steps per period vary a hundredfold), K 0..5, the default numerics without early exit.
pub fn emulated_plan(grid: u32) -> Plan {
    let mut plan = Plan::new(vec![
        Axis::linear("omega", 0.05, 5.0, grid),
        Axis::linear("k", 0.0, 5.0, grid),
    ]);
    plan.numerics.early_exit = false;
    plan
}

/// The GPU schedule of [`emulated_plan`] on `lanes` lanes in flight: the bucket engine
/// (`--lyapunov` runs) and the queue engine (every other run), in tiles of `tile_points`
/// ([`crate::engine::gpu::schedule`]), every point running its whole transient, and where
/// the map is more than one tile, the queue with tiles that overlap (a design); with
/// `sample`, the queue again with each point's work as early exit gives it, measured on a
/// subgrid of `sample` Omega values by all `grid` K values ([`early_exit_work`]); slots
/// issued counted for `simt`'s subgroups and branch cost.
pub fn emulate(
    grid: u32,
    lanes: u32,
    tile_points: u64,
    sample: Option<u32>,
    simt: emulate::Simt,
) -> anyhow::Result<Vec<emulate::Emulated>> {
    use crate::engine::gpu::queue::TILES_IN_FLIGHT;
    use emulate::{buckets, overlapping_tiles, whole_work, work_queue};
    let plan = emulated_plan(grid);
    let whole = whole_work(&plan);
    let mut rows = vec![
        buckets(&plan, lanes, tile_points),
        work_queue(&plan, lanes, tile_points, &whole, simt),
    ];
    if plan.n_points() > tile_points {
        let tiles = (tile_points, TILES_IN_FLIGHT);
        rows.push(overlapping_tiles(&plan, lanes, tiles, &whole, simt));
    }
    if let Some(k) = sample {
        let work = early_exit_work(&plan, k)?;
        let mut q = work_queue(&plan, lanes, tile_points, &work, simt);
        q.work = format!("early exit, measured on a {k} x {grid} cpu-f32 subgrid");
        rows.push(q);
    }
    Ok(rows)
}

/// Each point's lane-steps with early exit on, estimated by running a subgrid of `plan` on
/// `cpu-f32`, the GPU kernel's CPU twin: `k` values of the first axis (Omega) and every
/// value of the others, each point given the periods of the subgrid point nearest along the
/// first axis (times its own N). The other axes stay whole because neighbours in a subgroup
/// are points of one N, so of one Omega, and consecutive along K: a subgrid coarse in K would
/// give a subgroup's lanes the same work and hide how far apart their ends are.
pub fn early_exit_work(plan: &Plan, k: u32) -> anyhow::Result<Vec<u64>> {
    let mut axes = plan.axes.clone();
    axes[0] = axes[0].subsample(k);
    let mut sub = Plan::new(axes);
    sub.params = plan.params;
    sub.numerics = plan.numerics;
    sub.numerics.early_exit = true;
    let runs = CpuEngine::<f32>::new().run(&sub, 0..sub.n_points())?;
    let periods: Vec<u64> = runs.iter().map(|r| r.periods(&sub.numerics)).collect();
    let n = |i: u64| {
        let p = plan.point_params(i);
        crate::integrate::rk4::steps_per_period(p.period(), plan.numerics.max_step) as u64
    };
    let full = (plan.axes[0].count - 1).max(1) as u64;
    Ok((0..plan.n_points())
        .map(|i| {
            let c = plan.coords(i);
            let near = (c[0] as u64 * (k as u64 - 1) + full / 2) / full;
            // Index i with its first coordinate replaced: the other axes are the same.
            let rest = i / plan.axes[0].count as u64;
            periods[(rest * k as u64 + near) as usize] * n(i)
        })
        .collect())
}

/// The emulated schedules as a Markdown table.
pub fn emulated_markdown(rows: &[emulate::Emulated]) -> String {
    let mut s = String::from(
        "| design | work per point | lanes cap | points | dispatches | lane utilisation \
         (subgroup slots) | the same, lanes held at period ends | occupancy (all lanes' slots) | \
         mean lanes in flight | mean busy lanes | max lanes in flight | readback B / lane-step |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let sub = match r.subgroup {
            None => "(as occupancy)".to_string(),
            Some(w) => format!("({w} lanes)"),
        };
        let held = r
            .held_utilisation
            .map_or("-".to_string(), |u| format!("{:.1} %", 100.0 * u));
        s += &format!(
            "| {} | {} | {} | {} | {} | {:.1} % {} | {} | {:.1} % | {:.0} | {:.0} | {} | {:.2e} |\n",
            r.design,
            r.work,
            r.lanes_cap,
            r.points,
            r.dispatches,
            100.0 * r.lane_utilisation,
            sub,
            held,
            100.0 * r.occupancy,
            r.mean_lanes_in_flight,
            r.mean_busy_lanes,
            r.max_lanes_in_flight,
            r.readback_bytes_per_lane_step
        );
    }
    s
}

/// Pipeline compilation and first allocations, which are not the steady state: a short run
/// of 1024 points of `plan`.
fn warm_up(g: &mut GpuEngine, plan: &Plan) -> anyhow::Result<()> {
    let mut small = plan.clone();
    small.numerics.transient = 1;
    small.numerics.record = 2;
    small.numerics.max_period = 1;
    g.run(
        &small,
        0..(1024 / small.n_starts()).max(1) * small.n_starts(),
    )?;
    Ok(())
}

/// One row of the table.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    pub engine: String,
    pub precision: String,
    pub device: String,
    /// Runs (points times starts).
    pub points: u64,
    /// Starts per point.
    pub starts: u64,
    pub wall_s: f64,
    pub lane_steps: u64,
    pub lane_steps_per_s: f64,
    pub points_per_s: f64,
    pub gflops: f64,
    pub speedup_vs_rk45: Option<f64>,
    pub speedup_vs_cpu: Option<f64>,
    /// GPU: useful lane-steps over the lane-step slots its dispatches issued.
    pub lane_utilisation: Option<f64>,
    /// GPU: mean lanes in flight per dispatch.
    pub lanes_in_flight: Option<f64>,
    /// GPU: bytes read back per useful lane-step.
    pub readback_bytes_per_lane_step: Option<f64>,
    pub dispatches: Option<u64>,
}

/// Every row as CSV, one column per field (empty where a field has no value): the raw data
/// of a record (`bench --raw`).
pub fn raw_csv(rows: &[BenchRow]) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)?;
    }
    Ok(w.into_inner()?)
}

/// The bench workload of about `points` runs: a square grid of `points / starts` points
/// with `starts` starts each, `periods` periods.
pub fn workload(points: u64, periods: u32, starts: u32) -> Plan {
    let grid = (points / starts.max(1) as u64).max(4);
    let side = ((grid as f64).sqrt().round() as u32).max(2);
    let mut plan = Plan::new(vec![
        Axis::linear("omega", 0.5, 3.0, side),
        Axis::linear("k", 0.0, 5.0, side),
    ]);
    plan.numerics.transient = periods / 2;
    plan.numerics.record = (periods - periods / 2).max(2);
    plan.numerics.max_period = plan.numerics.max_period.min(plan.numerics.record - 1);
    if starts > 1 {
        plan.starts = Some(Starts {
            count: starts,
            ranges: vec![
                StartRange {
                    name: "xj".into(),
                    lo: -0.4,
                    hi: 0.4,
                },
                StartRange {
                    name: "yj".into(),
                    lo: -0.4,
                    hi: 0.4,
                },
            ],
            seed: 0,
        });
    }
    plan
}

/// Group the runs of whole points into attractors (the multi-start part of a scan's work);
/// returns the attractors found.
fn identify_all(plan: &Plan, runs: &[PointRun]) -> usize {
    let chains = (runs.len() as u64 / plan.chain_len()).min(plan.n_chains());
    let outcome = TileOutcome::of(plan, &plan.whole_chains(0..chains), runs);
    outcome
        .rows
        .iter()
        .filter_map(|r| r.attractors.as_ref())
        .map(|id| id.count())
        .sum()
}

/// Time one engine on the first `n` points of `plan`.
pub fn time_engine(
    engine: &mut dyn Engine,
    plan: &Plan,
    n: u64,
    device: &str,
) -> anyhow::Result<BenchRow> {
    let t0 = Instant::now();
    let runs = engine.run(plan, 0..n)?;
    let found = if plan.multi_start() {
        identify_all(plan, &runs)
    } else {
        runs.iter()
            .filter(|r| run_class(r, &plan.numerics).code() != 0)
            .count()
    };
    let wall_s = t0.elapsed().as_secs_f64();
    std::hint::black_box(found);
    let lane_steps: u64 = runs
        .iter()
        .enumerate()
        .map(|(i, r)| lane_steps(plan, i as u64, r))
        .sum();
    let info = engine.info();
    let st = engine.dispatch_stats();
    Ok(BenchRow {
        engine: info.name,
        precision: info.precision,
        device: device.into(),
        points: n,
        starts: plan.n_starts(),
        wall_s,
        lane_steps,
        lane_steps_per_s: lane_steps as f64 / wall_s,
        points_per_s: n as f64 / wall_s,
        gflops: lane_steps as f64 / wall_s * FLOPS_PER_LANE_STEP / 1e9,
        speedup_vs_rk45: None,
        speedup_vs_cpu: None,
        lane_utilisation: st.map(|s| lane_steps as f64 / s.lane_slots.max(1) as f64),
        lanes_in_flight: st.map(|s| s.lanes as f64 / s.dispatches.max(1) as f64),
        readback_bytes_per_lane_step: st
            .map(|s| s.readback_bytes as f64 / lane_steps.max(1) as f64),
        dispatches: st.map(|s| s.dispatches),
    })
}

/// Which rows of the table to leave out.
#[derive(Debug, Clone, Copy, Default)]
pub struct Skip {
    pub rk45: bool,
    /// Every CPU row, rk45 too (a GPU machine's record: `bench --no-cpu`).
    pub cpu: bool,
}

/// Run the whole table, less the rows `skip` names.
pub fn run(points: u64, periods: u32, starts: u32, skip: Skip) -> anyhow::Result<Vec<BenchRow>> {
    let plan = workload(points, periods, starts);
    // The workload is a plan like any other: its limits (periods, grid size) hold.
    plan.validate()?;
    let n = plan.n_runs();
    let threads = rayon::current_num_threads();
    let cpu_name = cpu_model();
    let mut rows = Vec::new();
    for (i, a) in crate::engine::gpu::list_adapters().iter().enumerate() {
        let ctx = GpuContext::open_index(i)?;
        let named = LoopShape::from_env()?;
        let shape = LoopShape::for_adapter(a.is_software())?;
        // A hardware adapter also runs the other shape, unless the override names one: which
        // one pays there is what `results/gpu-engine/run.sh` measures.
        let mut shapes = vec![shape];
        if !a.is_software() && named.is_none() {
            shapes.push(LoopShape::PeriodLoop);
        }
        let mut g = GpuEngine::new(ctx, shape);
        for shape in shapes {
            g.set_shape(shape);
            warm_up(&mut g, &plan)?;
            let label = format!("{}, {} loop", a.label(), shape.name());
            rows.push(time_engine(&mut g, &plan, n, &label)?);
        }
    }
    if skip.cpu {
        return Ok(rows);
    }
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    for (label, t) in [
        (format!("{cpu_name}, 1 thread"), 1),
        (format!("{cpu_name}, {threads} threads"), threads),
    ] {
        let run_in = |e: &mut (dyn Engine + Send)| -> anyhow::Result<BenchRow> {
            if t == 1 {
                one.install(|| time_engine(e, &plan, n, &label))
            } else {
                time_engine(e, &plan, n, &label)
            }
        };
        rows.push(run_in(&mut CpuEngine::<f64>::new())?);
        rows.push(run_in(&mut CpuEngine::<f32>::new())?);
        if t == threads {
            rows.push(run_in(&mut ScalarEngine::default())?);
        }
    }
    if !skip.rk45 {
        // Whole points: a multiple of the starts.
        let s = plan.n_starts();
        let sub = ((n / 16).div_ceil(s) * s).clamp(s, n);
        rows.push(time_engine(
            &mut Rk45Engine::default(),
            &plan,
            sub,
            &format!("{cpu_name}, {threads} threads"),
        )?);
    }
    let rk45 = rows
        .iter()
        .find(|r| r.engine == "rk45")
        .map(|r| r.points_per_s);
    let cpu = rows
        .iter()
        .find(|r| r.engine == "cpu" && r.device.ends_with(&format!("{threads} threads")))
        .map(|r| r.points_per_s);
    for r in rows.iter_mut() {
        r.speedup_vs_rk45 = rk45.map(|b| r.points_per_s / b);
        r.speedup_vs_cpu = cpu.map(|b| r.points_per_s / b);
    }
    Ok(rows)
}

/// The processor's model name (Linux), for the table.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "CPU".into())
}

/// The table as Markdown.
pub fn markdown(rows: &[BenchRow]) -> String {
    let mut s = String::from(
        "| engine | precision | device | runs | starts | wall s | lane-steps/s | runs/s | GFLOP/s | vs rk45 | vs cpu |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let x = |v: Option<f64>| v.map(|v| format!("{v:.1}x")).unwrap_or_else(|| "-".into());
    for r in rows {
        s += &format!(
            "| {} | {} | {} | {} | {} | {:.2} | {:.3e} | {:.1} | {:.1} | {} | {} |\n",
            r.engine,
            r.precision,
            r.device,
            r.points,
            r.starts,
            r.wall_s,
            r.lane_steps_per_s,
            r.points_per_s,
            r.gflops,
            x(r.speedup_vs_rk45),
            x(r.speedup_vs_cpu)
        );
    }
    for r in rows {
        if let (Some(u), Some(l), Some(b), Some(d)) = (
            r.lane_utilisation,
            r.lanes_in_flight,
            r.readback_bytes_per_lane_step,
            r.dispatches,
        ) {
            s += &format!(
                "\n{} on {}: lane utilisation {:.1} % (useful lane-steps / slots issued), \
                 {:.0} lanes in flight per dispatch ({d} dispatches), {:.2e} bytes read back \
                 per lane-step\n",
                r.engine,
                r.device,
                100.0 * u,
                l,
                b
            );
        }
    }
    s
}
