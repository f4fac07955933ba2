//! `cargo bench`: the engines on the `rotorsweep bench` workload, and one RK4 step.
//!
//! `ROTORSWEEP_BENCH_CI=1` shrinks the workload to a CI-sized run (seconds). The figures for
//! `results/` come from `rotorsweep bench` (`results/bench/run.sh`), which times one long run
//! per engine; these are criterion's repeated short runs of the same code.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rotorsweep::engine::cpu::{CpuEngine, ScalarEngine};
use rotorsweep::engine::gpu::GpuEngine;
use rotorsweep::engine::Engine;
use rotorsweep::integrate::rk4::RotorStepper;
use rotorsweep::jobs::bench::workload;
use rotorsweep::model::{Params, DEFAULT_INITIAL};

fn sizes() -> (u64, u32) {
    if std::env::var("ROTORSWEEP_BENCH_CI").as_deref() == Ok("1") {
        (64, 4)
    } else {
        (1024, 16)
    }
}

fn engines(c: &mut Criterion) {
    let (points, periods) = sizes();
    let plan = workload(points, periods, 1);
    let n = plan.n_points();
    let lane_steps: u64 = {
        let runs = ScalarEngine::default().run(&plan, 0..n).unwrap();
        runs.iter()
            .enumerate()
            .map(|(i, r)| rotorsweep::engine::run::lane_steps(&plan, i as u64, r))
            .sum()
    };
    let mut g = c.benchmark_group("engines");
    g.sample_size(10);
    g.throughput(Throughput::Elements(lane_steps));
    g.bench_function("cpu-scalar", |b| {
        b.iter(|| ScalarEngine::default().run(&plan, 0..n).unwrap())
    });
    g.bench_function("cpu", |b| {
        b.iter(|| CpuEngine::<f64>::new().run(&plan, 0..n).unwrap())
    });
    g.bench_function("cpu-f32", |b| {
        b.iter(|| CpuEngine::<f32>::new().run(&plan, 0..n).unwrap())
    });
    match GpuEngine::open(None) {
        Ok(mut gpu) => {
            let name = format!("gpu ({})", gpu.adapter().label());
            g.bench_function(name, |b| b.iter(|| gpu.run(&plan, 0..n).unwrap()));
        }
        Err(e) => eprintln!("SKIPPED gpu bench: {e}"),
    }
    // The same number of runs as 16 starts at each of points / 16 grid points.
    let multi = workload(points, periods, 16);
    let runs = multi.n_runs();
    g.bench_function("cpu-f32, 16 starts a point", |b| {
        b.iter(|| CpuEngine::<f32>::new().run(&multi, 0..runs).unwrap())
    });
    g.finish();
}

fn one_step(c: &mut Criterion) {
    let st = RotorStepper::<f64>::new(&Params::SEED, 0.02);
    let mut g = c.benchmark_group("rk4");
    g.throughput(Throughput::Elements(st.n() as u64));
    g.bench_function("one forcing period, scalar f64", |b| {
        b.iter(|| {
            let mut s = DEFAULT_INITIAL;
            st.period(&mut s);
            s
        })
    });
    g.finish();
}

/// The integrators on the reference problem of their order tests (`integrate::reference`):
/// one RK4 step and one Dormand–Prince integration of the forced oscillator.
fn reference_problem(c: &mut Criterion) {
    use rotorsweep::integrate::dopri5::{Dopri5, Options};
    use rotorsweep::integrate::reference::ForcedOscillator;
    let prob = ForcedOscillator::default();
    let mut g = c.benchmark_group("reference problem");
    let n = 400u32;
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("rk4, 400 steps of the forced oscillator", |b| {
        b.iter(|| prob.rk4(n))
    });
    g.bench_function("dopri5 at rtol 1e-10, the forced oscillator", |b| {
        b.iter(|| {
            let mut y = prob.y0();
            let mut solver = Dopri5::<2>::new(Options {
                rtol: 1e-10,
                atol: 1e-12,
                h_max: 1.0,
                max_steps: 1_000_000,
            });
            solver
                .integrate(|t, y| prob.rhs(t, y), 0.0, prob.t_end, &mut y)
                .unwrap();
            y
        })
    });
    g.finish();
}

criterion_group!(benches, engines, one_step, reference_problem);
criterion_main!(benches);
