//! The GPU engine against its CPU f32 twin and against the f64 rk45 reference, on the real
//! adapter (lavapipe in CI). Without an adapter the tests are reported ignored, with the
//! reason (`common::harness`); with `ROTORSWEEP_REQUIRE_GPU=1` that is a failure. The probes of
//! single kernel functions are in [`probe`]: one binary, so a GPU machine is carried one
//! (`results/gpu-engine/pack.sh`).

#[path = "../common/mod.rs"]
mod common;
mod probe;

use probe::{drhs_matches_the_dual_rhs_of_model_rs, first_contact_probe_matches_cpu_f32_and_f64};

use rotorsweep::classify::{run_class, Class};
use rotorsweep::engine::cpu::CpuEngine;
use rotorsweep::engine::gpu::queue::LoopShape;
use rotorsweep::engine::gpu::GpuEngine;
use rotorsweep::engine::metrics::METRIC_NAMES;
use rotorsweep::engine::rk45::{run_point_rk45, Rk45Engine};
use rotorsweep::engine::run::{next_start, Stop, Stopped};
use rotorsweep::engine::{Engine, MonodromyJob, PointRun};
use rotorsweep::floquet::{monodromy, Floquet};
use rotorsweep::jobs::validate::{compare, confirmed_by_reference, mismatches};
use rotorsweep::model::{Params, State};
use rotorsweep::plan::{Plan, StartMode, Tile};

/// Tolerance of GPU vs the CPU f32 twin over 50 periods at periodic points. Both run the same
/// f32 operations and fuse the same `a*b+c` (`Real::mul_add`, `fma()`), but WGSL and Vulkan
/// let a driver split an `fma()` into a multiply and an add (lavapipe does, in places) and a
/// GPU compiler fuse other `a*b+c` of its own: bitwise equality is not portable. Measured on
/// lavapipe: at most 7.8e-7 (`cargo test --release --test gpu -- --nocapture`), a 13x margin.
const TWIN_TOL: f64 = 1e-5;
/// Section agreement of GPU (f32 RK4) and rk45 (f64) at periodic points.
const REF_TOL: f64 = 1e-4;
/// Least period-class agreement of GPU and rk45 on a map.
const MIN_AGREEMENT: f64 = 0.98;

fn gpu_matches_cpu_f32_twin_over_50_periods() {
    let Some(mut g) = common::gpu("gpu_matches_cpu_f32_twin_over_50_periods") else {
        return;
    };
    let gpu = g.as_mut().unwrap();
    // Periodic points with and without contact, started on their attractors (from the f64
    // reference) so the comparison measures arithmetic, not a chaotic transient.
    for (omega, mu, k) in [
        (0.75, 0.2, 0.5),
        (1.5, 0.2, 2.5),
        (2.5, 0.2, 1.0),
        (0.9, 0.0, 0.0),
    ] {
        let params = Params {
            omega,
            mu,
            k,
            ..Params::SEED
        };
        let mut plan = Plan::new(vec![format!("omega={omega}:{omega}:1").parse().unwrap()]);
        plan.params = params;
        plan.numerics.transient = 999;
        plan.numerics.record = 2;
        plan.initial = run_point_rk45(&plan, &params, plan.initial, &Default::default())
            .0
            .final_state;
        plan.numerics.transient = 0;
        plan.numerics.record = 50;
        let a = gpu.run(&plan, 0..1).unwrap();
        let b = CpuEngine::<f32>::new().run(&plan, 0..1).unwrap();
        assert_eq!(a[0].hits.len(), 50);
        let d = common::max_position_diff(&a[0].hits, &b[0].hits);
        eprintln!("omega {omega} mu {mu} k {k}: GPU vs cpu-f32 {d:.2e}");
        assert!(
            d < TWIN_TOL,
            "omega {omega} mu {mu} k {k}: GPU vs cpu-f32 {d:e}"
        );
        let class = run_class(&a[0], &plan.numerics);
        assert!(
            matches!(class, Class::Periodic(_)),
            "omega {omega} k {k}: {class:?} is not a periodic point"
        );
        // The orbit metrics: the same f32 words as the twin's, up to the same tolerance.
        let (ma, mb) = (a[0].metrics.unwrap(), b[0].metrics.unwrap());
        for (name, (x, y)) in METRIC_NAMES.iter().zip(ma.values().iter().zip(mb.values())) {
            let d = (x - y).abs() / y.abs().max(1.0);
            assert!(
                d < TWIN_TOL,
                "omega {omega} k {k}: {name} GPU {x} cpu-f32 {y}"
            );
        }
        assert_eq!(ma.rub_label(), mb.rub_label());
    }
}

fn no_silent_loop_cap_over_many_dispatches() {
    // Omega = 0.05: N = 6284 steps per period; 12 periods are 75408 steps per lane, more than
    // the 65535 loop iterations after which Mesa's software drivers silently stop a shader.
    // The GPU must land where its CPU twin does, and report every step done.
    let Some(mut g) = common::gpu("no_silent_loop_cap_over_many_dispatches") else {
        return;
    };
    let gpu = g.as_mut().unwrap();
    let mut plan = Plan::new(vec!["k=0:0.5:2".parse().unwrap()]);
    plan.params.omega = 0.05;
    plan.params.mu = 0.0;
    plan.numerics.transient = 10;
    plan.numerics.record = 2;
    plan.numerics.max_period = 1;
    plan.numerics.early_exit = false; // every step is run
    let a = gpu.run(&plan, 0..2).unwrap();
    assert_eq!(gpu.lane_steps(), 2 * 12 * 6284);
    // The dispatch accounting of `bench --json`: every useful step had a slot, the two
    // lanes were in flight in every dispatch, and the hits and final states were read back.
    let st = gpu.dispatch_stats().unwrap();
    let steps = rotorsweep::engine::gpu::MAX_STEPS_PER_DISPATCH as u64;
    assert_eq!(st.lanes, 2 * st.dispatches);
    assert_eq!(st.lane_slots, st.dispatches * 2 * steps);
    assert!(st.lane_slots >= gpu.lane_steps() && st.lane_slots < gpu.lane_steps() + 4 * 2 * steps);
    assert!(st.readback_bytes >= 2 * 2 * 32, "{st:?}");
    let b = CpuEngine::<f32>::new().run(&plan, 0..2).unwrap();
    for (x, y) in a.iter().zip(&b) {
        assert!(common::max_position_diff(&x.hits, &y.hits) < TWIN_TOL);
        let fd = (0..8)
            .map(|i| (x.final_state[i] - y.final_state[i]).abs())
            .fold(0.0, f64::max);
        assert!(fd < TWIN_TOL, "final states differ by {fd:e}");
    }
}

fn early_exit_settles_where_the_cpu_twin_does() {
    // A patch of the seed's Omega x K map with periodic and non-synchronous points.
    let Some(mut g) = common::gpu("early_exit_settles_where_the_cpu_twin_does") else {
        return;
    };
    let gpu = g.as_mut().unwrap();
    let plan = common::grid_plan(["omega=0.5:1.5:5", "k=0:4:5"], (400, 64, 16));
    let n = plan.n_points();
    let early = gpu.run(&plan, 0..n).unwrap();
    let early_steps = gpu.lane_steps();
    let twin = CpuEngine::<f32>::new().run(&plan, 0..n).unwrap();
    let mut full_plan = plan.clone();
    full_plan.numerics.early_exit = false;
    let full = gpu.run(&full_plan, 0..n).unwrap();
    let full_steps = gpu.lane_steps();
    let settled: Vec<Option<u32>> = early.iter().map(|r| r.settled_at).collect();
    let twin_settled: Vec<Option<u32>> = twin.iter().map(|r| r.settled_at).collect();
    eprintln!("GPU settled at {settled:?}\ncpu-f32 settled at {twin_settled:?}");
    eprintln!("lane-steps: early exit {early_steps}, full transient {full_steps}");
    let count = settled.iter().flatten().count();
    assert!(count >= 5 && count < n as usize, "{count} of {n} settled");
    // Same f32 test on nearly the same f32 orbits (the twins agree to about 1e-6, not
    // bitwise: see TWIN_TOL): the same points settle. A point whose hits approach
    // SETTLE_TOL_F32 (1e-6) slowly, at the twins' own difference, may settle late on one
    // twin and not within the transient on the other; one that settles in the first half
    // of the transient on either twin settles on both.
    let one_sided: Vec<u32> = settled
        .iter()
        .zip(&twin_settled)
        .filter_map(|(a, b)| {
            if a.is_some() != b.is_some() {
                a.or(*b)
            } else {
                None
            }
        })
        .collect();
    assert!(
        one_sided.len() <= 3 && one_sided.iter().all(|&p| p > plan.numerics.transient / 2),
        "points settling on one twin only, at periods {one_sided:?}"
    );
    for (i, (e, f)) in early.iter().zip(&full).enumerate() {
        assert_eq!(e.hits.len(), f.hits.len(), "point {i}");
        assert_eq!(
            run_class(e, &plan.numerics),
            run_class(f, &plan.numerics),
            "point {i}: early exit changed the class"
        );
        if e.settled_at.is_none() {
            assert_eq!(e.hits, f.hits, "point {i} did not settle: identical run");
        }
    }
    let skipped: u64 = early
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let n = rotorsweep::integrate::rk4::steps_per_period(
                plan.point_params(i as u64).period(),
                plan.numerics.max_step,
            ) as u64;
            r.settled_at
                .map_or(0, |s| (plan.numerics.transient - s) as u64 * n)
        })
        .sum();
    assert_eq!(
        early_steps + skipped,
        full_steps,
        "every skipped step accounted"
    );
}

/// Ten points, u from 0.05 to 0.5 without the auxiliary bearing: the larger unbalances
/// drive the journal into a pole.
fn diverged_lanes_do_not_disturb_others() {
    let Some(mut g) = common::gpu("diverged_lanes_do_not_disturb_others") else {
        return;
    };
    let gpu = g.as_mut().unwrap();
    let plan = common::diverging_plan(200, 40);
    let all = gpu.run(&plan, 0..10).unwrap();
    let cpu = CpuEngine::<f64>::new().run(&plan, 0..10).unwrap();
    let classes: Vec<Class> = all.iter().map(|r| run_class(r, &plan.numerics)).collect();
    let cpu_classes: Vec<Class> = cpu.iter().map(|r| run_class(r, &plan.numerics)).collect();
    assert_eq!(classes, cpu_classes);
    let diverged = classes.iter().filter(|c| **c == Class::Diverged).count();
    assert!((2..=8).contains(&diverged), "want a mix, got {classes:?}");
    // Each surviving lane equals the same point run alone.
    for i in 0..10u64 {
        if classes[i as usize] != Class::Diverged {
            let mut one = plan.clone();
            one.params = plan.point_params(i);
            one.axes = vec!["omega=1:1:1".to_string().parse().unwrap()];
            let alone = gpu.run(&one, 0..1).unwrap();
            assert_eq!(alone[0].hits, all[i as usize].hits, "point {i}");
        } else {
            assert!(all[i as usize].diverged_at.is_some());
        }
    }
}

/// `plan`'s runs on the default lists, checked equal, point by point, to its runs on lists
/// of one entry per lane in flight (lanes find them full round after round, pause, and
/// append what was refused in the next round's half).
fn runs_unchanged_by_full_lists(gpu: &mut GpuEngine, plan: &Plan) -> Vec<PointRun> {
    let n = plan.n_runs();
    let whole = gpu.run(plan, 0..n).unwrap();
    assert_eq!(
        gpu.dispatch_stats().unwrap().full_rounds,
        0,
        "default lists"
    );
    gpu.set_list_per_lane(Some(1));
    let small = gpu.run(plan, 0..n);
    gpu.set_list_per_lane(None);
    let full = gpu.dispatch_stats().unwrap().full_rounds;
    eprintln!("lists of one entry a lane: full in {full} rounds");
    assert!(full > 0, "the lists of one entry a lane never filled");
    for (i, (a, b)) in whole.iter().zip(&small.unwrap()).enumerate() {
        assert_eq!(a, b, "point {i}");
    }
    whole
}

fn full_lists_give_the_same_runs() {
    // With lists of one entry a lane in flight, lanes find them full, pause and retry in the
    // next round's half: the runs must be those of lists that never fill. Omega spreads N
    // over 5x and early exit ends points at different periods, so points complete far out
    // of their start order.
    let Some(mut g) = common::gpu("full_lists_give_the_same_runs") else {
        return;
    };
    let gpu = g.as_mut().unwrap();
    let plan = common::grid_plan(["omega=0.6:3:30", "k=0:5:20"], (60, 12, 4));
    let n = plan.n_runs();
    let whole = runs_unchanged_by_full_lists(gpu, &plan);
    let settled = whole.iter().filter(|r| r.settled_at.is_some()).count();
    eprintln!("{n} points, {settled} settled early");
    assert!(
        settled > 0 && settled < n as usize,
        "want a mix, {settled} of {n} settled"
    );
}

fn small_lists_keep_the_lanes_busy() {
    // 8192 short points of one N on lists of 64 entries per lane in flight: each lane runs
    // dozens of points and appends hundreds of hits, so the lists are refilled round after
    // round. Rounds must stay short enough for the lists (`LIST_FILL`) or lanes pause on a
    // full list while their dispatches are counted.
    let Some(mut g) = common::gpu("small_lists_keep_the_lanes_busy") else {
        return;
    };
    let gpu = g.as_mut().unwrap();
    let mut plan = common::grid_plan(["k=0:5:8192", "mu=0.2:0.2:1"], (8, 8, 4));
    plan.params.omega = 1.5;
    plan.numerics.early_exit = false;
    gpu.set_list_per_lane(Some(64));
    let runs = gpu.run(&plan, 0..plan.n_runs());
    gpu.set_list_per_lane(None);
    assert_eq!(runs.unwrap().len(), 8192);
    let st = gpu.dispatch_stats().unwrap();
    let lanes = st.lanes / st.dispatches.max(1);
    let used = gpu.lane_steps() as f64 / st.lane_slots as f64;
    eprintln!(
        "{} dispatches of {lanes} lanes, lane utilisation {:.1} %, a list full in {} rounds",
        st.dispatches,
        100.0 * used,
        st.full_rounds
    );
    // The work over the lanes' slots, one more for the last points' tail (a point is 16
    // periods of N < 300 steps, under one dispatch) and one for the round issued ahead of
    // the reads. On lavapipe (128 lanes), with the ring of 16 slots a lane this replaced:
    // 27 + 2 allowed, 28 issued, 48 uncapped.
    let per_dispatch = lanes * rotorsweep::engine::gpu::MAX_STEPS_PER_DISPATCH as u64;
    let ideal = gpu.lane_steps().div_ceil(per_dispatch);
    assert!(
        st.dispatches <= ideal + 2,
        "{} dispatches for {ideal} dispatches' work: lanes paused on full lists",
        st.dispatches
    );
}

fn lyapunov_runs_survive_full_lists() {
    // The tangent queue's completion records end in each point's sum of ln |v|: with lists
    // of one entry per lane in flight, lanes pause and retry, and every exponent must still
    // come back with its own point (N spread over 5x, so points finish out of their start
    // order).
    let Some(mut g) = common::gpu("lyapunov_runs_survive_full_lists") else {
        return;
    };
    let gpu = g.as_mut().unwrap();
    let mut plan = common::grid_plan(["omega=0.6:3:20", "k=0:5:12"], (40, 8, 4));
    plan.numerics.lyapunov = true;
    let n = plan.n_runs();
    let whole = runs_unchanged_by_full_lists(gpu, &plan);
    let exponents: Vec<f64> = whole.iter().filter_map(|r| r.lyapunov).collect();
    let spread = exponents.iter().fold(f64::NEG_INFINITY, |m, &x| m.max(x))
        - exponents.iter().fold(f64::INFINITY, |m, &x| m.min(x));
    eprintln!(
        "{n} points, {} exponents, spread {spread:.4}",
        exponents.len()
    );
    // Nearly every point has one, and they differ: a record read for the wrong point shows.
    assert!(exponents.len() as u64 >= n * 9 / 10 && spread > 1e-3);
}

fn gpu_agrees_with_rk45_on_a_32x32_map() {
    // The acceptance map: Omega 0.3..3 x K 0..5, mu = 0.2, fresh starts.
    let Some(mut g) = common::gpu("gpu_agrees_with_rk45_on_a_32x32_map") else {
        return;
    };
    let gpu = g.as_mut().unwrap();
    let plan = Plan::new(vec![
        "omega=0.3:3:32".parse().unwrap(),
        "k=0:5:32".parse().unwrap(),
    ]);
    plan.validate().unwrap();
    let n = plan.n_points();
    let a = gpu.run(&plan, 0..n).unwrap();
    let r = Rk45Engine::default().run(&plan, 0..n).unwrap();
    let c = compare(&plan, 0, &a, &r);
    let allowed = (c.distances.len() as f64 * 0.02).ceil() as u64;
    eprintln!(
        "32x32 map: agreement {:.4}, periodic compared {}, median {:.2e}, max {:.2e}, above {REF_TOL:e}: {} (allowed {allowed})",
        c.agreement(),
        c.distances.len(),
        c.median_distance(),
        c.max_distance(),
        c.outliers(REF_TOL)
    );
    for d in &c.disagreements {
        eprintln!("  differs: {d:?}");
    }
    assert!(
        c.agreement() >= MIN_AGREEMENT,
        "agreement {}",
        c.agreement()
    );
    assert!(
        c.distances.len() > 100,
        "too few periodic points to compare"
    );
    assert!(c.outliers(REF_TOL) <= allowed);
    // Most mismatches are coexisting attractors: the reference started from the GPU's final
    // state stays on the GPU's orbit.
    let bad = mismatches(&plan, 0, &a, &r, REF_TOL);
    let unconfirmed = bad
        .iter()
        .filter(|&&i| !confirmed_by_reference(&plan, i, &a[i as usize], REF_TOL))
        .count();
    eprintln!("mismatches {}, unconfirmed {unconfirmed}", bad.len());
    assert!(
        unconfirmed as u64 <= allowed,
        "{unconfirmed} unconfirmed mismatches"
    );
}

/// Leading Floquet modulus from the GPU engine's f32 settled state against the CPU f64
/// engine's, on the seed's K sweep short of the first doubling. Measured on lavapipe: at
/// most 2.1e-6 (`-- --nocapture`); the bound leaves room for a driver that approximates
/// division and square root.
const FLOQUET_TOL: f64 = 1e-4;

fn floquet_of_gpu_runs_is_close_to_cpu_f64() {
    let Some(mut g) = common::gpu("floquet_of_gpu_runs_is_close_to_cpu_f64") else {
        return;
    };
    let gpu = g.as_mut().unwrap();
    let mut plan = Plan::new(vec!["k=0.8:0.94:8".parse().unwrap()]);
    plan.params.omega = 0.75;
    plan.params.mu = 0.2;
    plan.start = StartMode::Continuation;
    plan.numerics.floquet = true;
    plan.validate().unwrap();
    let n = plan.n_points();
    let a = gpu.run(&plan, 0..n).unwrap();
    let b = CpuEngine::<f64>::new().run(&plan, 0..n).unwrap();
    let mut worst: f64 = 0.0;
    for i in 0..n as usize {
        let params = plan.point_params(i as u64);
        let of = |r: &PointRun| {
            let c = run_class(r, &plan.numerics);
            assert_eq!(c, Class::Periodic(1), "K {}", params.k);
            rotorsweep::floquet::Floquet::of_run(&params, &plan.numerics, r, c).unwrap()
        };
        let (fa, fb) = (of(&a[i]), of(&b[i]));
        worst = worst.max((fa.modulus() - fb.modulus()).abs());
        assert!(
            (fa.leading() - fb.leading()).norm() < FLOQUET_TOL,
            "K {}: gpu {} cpu {}",
            params.k,
            fa.leading(),
            fb.leading()
        );
    }
    eprintln!("floquet: gpu against cpu f64, largest modulus difference {worst:.2e}");
}

/// Largest difference of the device's f32 monodromy from the host's f64 one, over the larger
/// of 1 and the host's largest entry, at the shared Floquet cases (P1 .. P8, in contact and
/// out of it), and of their leading multipliers. f32 over p N steps of the tangent: measured
/// on lavapipe 1.2e-4 (entries, a P4 point out of contact) and 1.8e-4 (leading multiplier,
/// a P8 point in contact), most cases below 1e-5 (the table this test prints).
const MONODROMY_TOL: f64 = 1e-3;
const MULTIPLIER_TOL: f64 = 1e-3;

fn device_monodromy_is_close_to_the_host_f64_one() {
    let Some(mut g) = common::gpu("device_monodromy_is_close_to_the_host_f64_one") else {
        return;
    };
    let gpu = g.as_mut().unwrap();
    let max_step = rotorsweep::plan::Numerics::default().max_step;
    let cases = common::floquet_cases::cases();
    let mut jobs: Vec<MonodromyJob> = cases
        .iter()
        .map(|c| {
            let (start, class, contact) = common::floquet_cases::settle(&c.params);
            assert_eq!((class, contact), (Class::Periodic(c.period), c.contact));
            MonodromyJob {
                params: c.params,
                start,
                periods: c.period,
            }
        })
        .collect();
    // Past the magnet's pole: diverged on both, no monodromy.
    let mut pole = jobs[0];
    pole.start[0] = 2.0;
    jobs.push(pole);
    let device = gpu.monodromies(max_step, &jobs).unwrap();
    let device = device.expect("the GPU engine computes monodromies on the device");
    let (mut worst_m, mut worst_mu): (f64, f64) = (0.0, 0.0);
    eprintln!("| Omega | K | p | contact | monodromy diff | leading multiplier | diff |");
    eprintln!("|---|---|---|---|---|---|---|");
    for (k, (j, d)) in jobs.iter().zip(&device).enumerate() {
        let host = monodromy(&j.params, max_step, &j.start, j.periods).map(|(m, _)| m);
        let (Some(h), Some(d)) = (host, d) else {
            assert!(host.is_none() && d.is_none() && k == cases.len(), "job {k}");
            continue;
        };
        let scale = h.iter().flatten().fold(1.0f64, |m, x| m.max(x.abs()));
        let diff = (0..64)
            .map(|e| (d[e / 8][e % 8] - h[e / 8][e % 8]).abs() / scale)
            .fold(0.0, f64::max);
        let (fd, fh) = (Floquet::of(d), Floquet::of(&h));
        let mu = (fd.leading() - fh.leading()).norm();
        let c = &cases[k];
        eprintln!(
            "| {} | {} | {} | {} | {diff:.2e} | {:.6} | {mu:.2e} |",
            c.params.omega,
            c.params.k,
            c.period,
            c.contact,
            fh.leading()
        );
        (worst_m, worst_mu) = (worst_m.max(diff), worst_mu.max(mu));
    }
    eprintln!("device monodromy against host f64: {worst_m:.2e} (entries), {worst_mu:.2e} (leading multiplier)");
    assert!(worst_m < MONODROMY_TOL && worst_mu < MULTIPLIER_TOL);
}

fn continuation_on_gpu_matches_cpu() {
    // A coarse version of the seed's K sweep (Omega 0.75, mu 0.2) by continuation, and two
    // chains at once (mu = 0.1, 0.2) so lanes are chains.
    let Some(mut g) = common::gpu("continuation_on_gpu_matches_cpu") else {
        return;
    };
    let gpu = g.as_mut().unwrap();
    let mut plan = Plan::new(vec![
        "k=0:5:26".parse().unwrap(),
        "mu=0.1:0.2:2".parse().unwrap(),
    ]);
    plan.start = StartMode::Continuation;
    plan.validate().unwrap();
    let n = plan.n_points();
    let a = gpu.run(&plan, 0..n).unwrap();
    let b = CpuEngine::<f64>::new().run(&plan, 0..n).unwrap();
    let mut differ = Vec::new();
    for i in 0..n as usize {
        let (ca, cb) = (
            run_class(&a[i], &plan.numerics),
            run_class(&b[i], &plan.numerics),
        );
        if ca != cb {
            differ.push((plan.point_params(i as u64).k, ca, cb));
        }
    }
    eprintln!("continuation: {} of {n} differ: {differ:?}", differ.len());
    // Allowed: points on a bifurcation boundary, where f32 and f64 may settle either side.
    assert!(differ.len() <= 2, "{differ:?}");
    // The chain carried its state: the last point of each chain did not restart.
    assert_ne!(
        a[25].hits,
        gpu.run(
            &Plan {
                start: StartMode::Fresh,
                ..plan.clone()
            },
            25..26
        )
        .unwrap()[0]
            .hits
    );
}

/// The plan's chains run position by position: one tile per position, each chain's start
/// from its previous run by [`next_start`] (the host's rule), so no state is carried on the
/// device.
fn run_position_by_position(
    gpu: &mut impl Engine,
    plan: &Plan,
) -> Vec<rotorsweep::engine::PointRun> {
    let chains = plan.n_runs() / plan.chain_len();
    let len = plan.chain_len() as usize;
    let mut starts: Vec<_> = (0..chains).map(|c| plan.chain_initial(c)).collect();
    let mut out = vec![None; (chains as usize) * len];
    for k in 0..len {
        let tile = Tile {
            chains: 0..chains,
            positions: k as u32..k as u32 + 1,
        };
        let runs = gpu.run_tile(plan, &tile, &starts).unwrap();
        for (c, r) in runs.into_iter().enumerate() {
            starts[c] = next_start(plan, c as u64, &r);
            out[c * len + k] = Some(r);
        }
    }
    out.into_iter().map(Option::unwrap).collect()
}

fn chains_as_lanes_carry_their_state_as_the_host_would() {
    // Each continuation chain is one lane's, its state carried on the device. It must give
    // the bits of the same chains run one position per tile, their starts carried by the
    // host. Two plans: chains along Omega (N changes at every position, so a lane walks
    // through many forcing tables), and forward-backward sweeps along the unbalance without
    // the auxiliary bearing, whose middle diverges (the lane restarts from the chain's
    // initial state, then continues again).
    let Some(mut g) = common::gpu("chains_as_lanes_carry_their_state_as_the_host_would") else {
        return;
    };
    let gpu = g.as_mut().unwrap();
    let mut along_omega = Plan::new(vec![
        "omega=0.5:2:9".parse().unwrap(),
        "k=0.5:3:5".parse().unwrap(),
    ]);
    along_omega.start = StartMode::Continuation;
    along_omega.numerics.transient = 60;
    along_omega.numerics.record = 24;
    along_omega.numerics.max_period = 8;
    let mut through_divergence = Plan::new(vec![
        "u=0.05:0.5:6".parse().unwrap(),
        "omega=0.9:1.1:3".parse().unwrap(),
    ]);
    through_divergence.params = Params {
        mu: 0.0,
        k: 0.0,
        ..Params::SEED
    };
    through_divergence.start = StartMode::Both;
    through_divergence.numerics = along_omega.numerics;
    for (name, plan) in [
        ("along omega", along_omega),
        ("through divergence", through_divergence),
    ] {
        plan.validate().unwrap();
        let n = plan.n_runs();
        let lanes = gpu.run(&plan, 0..n).unwrap();
        let host = run_position_by_position(gpu, &plan);
        for (i, (a, b)) in lanes.iter().zip(&host).enumerate() {
            assert_eq!(a, b, "{name}: run {i}");
        }
        let len = plan.chain_len() as usize;
        let diverged: Vec<bool> = lanes.iter().map(|r| r.diverged_at.is_some()).collect();
        let restarts = (0..n as usize)
            .filter(|&i| i % len > 0 && diverged[i - 1] && !diverged[i])
            .count();
        let carried = (0..n as usize)
            .filter(|&i| i % len > 0 && !diverged[i - 1])
            .count();
        eprintln!("{name}: {n} runs, {restarts} restarts after a divergence, {carried} carried");
        assert!(carried > 0, "{name}: no state carried");
        if name == "through divergence" {
            assert!(
                restarts > 0,
                "{name}: no chain recovered after a divergence"
            );
        }
    }
}

/// Four fresh tiles of `plan`, each with its chains' start states.
fn four_tiles(plan: &Plan) -> Vec<(Tile, Vec<State<f64>>)> {
    let n = plan.n_chains();
    (0..4)
        .map(|t| {
            let tile = plan.whole_chains(t * n / 4..(t + 1) * n / 4);
            let starts = tile.chains.clone().map(|c| plan.chain_initial(c)).collect();
            (tile, starts)
        })
        .collect()
}

/// Each tile run alone (its runs), and the dispatches of them all.
fn tiles_alone(
    gpu: &mut GpuEngine,
    plan: &Plan,
    tiles: &[(Tile, Vec<State<f64>>)],
) -> (Vec<Vec<PointRun>>, u64) {
    let mut dispatches = 0;
    let runs = tiles
        .iter()
        .map(|(tile, starts)| {
            let r = gpu.run_tile(plan, tile, starts).unwrap();
            dispatches += gpu.dispatch_stats().unwrap().dispatches;
            r
        })
        .collect();
    (runs, dispatches)
}

/// The tiles through `run_tiles`: what was handed over, in order, and the dispatches.
fn tiles_overlapped(
    gpu: &mut GpuEngine,
    plan: &Plan,
    tiles: &[(Tile, Vec<State<f64>>)],
) -> (Vec<(usize, Vec<PointRun>)>, u64) {
    let mut handed = Vec::new();
    gpu.run_tiles(plan, tiles, &mut |i, runs| {
        handed.push((i, runs));
        Ok(())
    })
    .unwrap();
    (handed, gpu.dispatch_stats().unwrap().dispatches)
}

fn overlapping_tiles_hand_each_tile_over_complete_with_fewer_dispatches() {
    // Four tiles of four Omega rows each (Omega the slow axis), N falling from tile to
    // tile: one at a time, each tile ends with a tail of its longest points on a few lanes;
    // as one queue, the next tile's points fill the lanes those tails leave idle. Every
    // point's run is the same bits either way (a lane's arithmetic does not depend on which
    // lane it is).
    let Some(mut g) = common::gpu("overlapping_tiles_hand_each_tile_over_complete") else {
        return;
    };
    let gpu = g.as_mut().unwrap();
    let mut plan = common::grid_plan(["k=0:5:64", "omega=0.4:4:16"], (24, 8, 4));
    plan.numerics.early_exit = false;
    let tiles = four_tiles(&plan);
    let (alone, alone_dispatches) = tiles_alone(gpu, &plan, &tiles);
    let (handed, overlapped) = tiles_overlapped(gpu, &plan, &tiles);
    eprintln!("dispatches: {alone_dispatches} one tile at a time, {overlapped} overlapped");
    assert_eq!(handed.iter().map(|h| h.0).collect::<Vec<_>>(), [0, 1, 2, 3]);
    for ((_, runs), want) in handed.iter().zip(&alone) {
        assert_eq!(runs, want, "overlapped runs are the runs of the tile alone");
    }
    assert!(
        overlapped * 10 < alone_dispatches * 8,
        "overlapping saved under 20 %: {overlapped} against {alone_dispatches} dispatches"
    );
    // Tiles that each span the Omega axis (Omega the fast axis) would put a tile's longest
    // points beside the last one's shortest in a subgroup: in the period loop (lavapipe's
    // shape), which holds a subgroup's lanes at period ends, they run one at a time.
    let mut mixed = common::grid_plan(["omega=0.4:4:16", "k=0:5:64"], (24, 8, 4));
    mixed.numerics.early_exit = false;
    let tiles_mixed = four_tiles(&mixed);
    let (alone, alone_dispatches) = tiles_alone(gpu, &mixed, &tiles_mixed);
    let (handed, not_joined) = tiles_overlapped(gpu, &mixed, &tiles_mixed);
    assert_eq!(handed.into_iter().map(|h| h.1).collect::<Vec<_>>(), alone);
    let shape = gpu.shape();
    if shape == LoopShape::PeriodLoop {
        assert!(
            not_joined * 10 >= alone_dispatches * 9,
            "not joined, yet {not_joined} dispatches against {alone_dispatches}"
        );
    }
    // The flat loop has no such wait: there they join, to the same runs.
    gpu.set_shape(LoopShape::Flat);
    let (handed, joined) = tiles_overlapped(gpu, &mixed, &tiles_mixed);
    gpu.set_shape(shape);
    assert_eq!(handed.into_iter().map(|h| h.1).collect::<Vec<_>>(), alone);
    eprintln!("mixed N: {alone_dispatches} one at a time, {joined} joined in the flat loop");
    assert!(
        joined * 10 < alone_dispatches * 8,
        "the flat loop's joined tiles saved under 20 %: {joined} against {alone_dispatches}"
    );
    // A stop after the first tile is handed over: that tile stands, the others are lost.
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    gpu.set_stop(Stop::new(flag.clone()));
    let mut got = Vec::new();
    let r = gpu.run_tiles(&plan, &tiles, &mut |i, _| {
        got.push(i);
        flag.store(true, std::sync::atomic::Ordering::SeqCst);
        Ok(())
    });
    gpu.set_stop(Stop::new(std::sync::Arc::new(
        std::sync::atomic::AtomicBool::new(false),
    )));
    let e = r.expect_err("stopped");
    assert!(e.downcast_ref::<Stopped>().is_some(), "{e:#}");
    assert_eq!(got, [0]);
}

fn both_loop_shapes_give_the_same_runs() {
    // The flat loop (hardware adapters) and the period loop (software ones) run the same
    // steps in the same order per lane, so every run must be the same bits: points of N
    // over 5x ending out of order with early exit, on lists that fill; points that
    // diverge; continuation chains carried in their lanes; the tangent's exponents; and
    // periods cut by dispatch ends (2 x 10^4 steps a point, 8192 a dispatch).
    let Some(mut g) = common::gpu("both_loop_shapes_give_the_same_runs") else {
        return;
    };
    let gpu = g.as_mut().unwrap();
    let mut plans = vec![common::grid_plan(
        ["omega=0.6:3:30", "k=0:5:20"],
        (60, 12, 4),
    )];
    plans.push(common::diverging_plan(60, 20));
    let mut chains = Plan::new(vec![
        "k=0:5:12".parse().unwrap(),
        "mu=0.1:0.2:2".parse().unwrap(),
    ]);
    chains.start = StartMode::Continuation;
    chains.numerics.transient = 40;
    chains.numerics.record = 16;
    plans.push(chains);
    let mut tangent = common::grid_plan(["omega=0.6:3:6", "k=0:5:6"], (40, 16, 4));
    tangent.numerics.lyapunov = true;
    plans.push(tangent);
    let shapes = [LoopShape::Flat, LoopShape::PeriodLoop];
    for (k, plan) in plans.iter().enumerate() {
        let n = plan.n_runs();
        let runs: Vec<Vec<PointRun>> = shapes
            .iter()
            .map(|&shape| {
                gpu.set_shape(shape);
                gpu.set_list_per_lane(Some(1));
                let runs = gpu.run(plan, 0..n).unwrap();
                gpu.set_list_per_lane(None);
                runs
            })
            .collect();
        for (i, (a, b)) in runs[0].iter().zip(&runs[1]).enumerate() {
            assert_eq!(a, b, "plan {k}, point {i}");
        }
        let diverged = runs[0].iter().filter(|r| r.diverged_at.is_some()).count();
        let settled = runs[0].iter().filter(|r| r.settled_at.is_some()).count();
        eprintln!("plan {k}: {n} runs, {diverged} diverged, {settled} settled early");
        match k {
            0 => assert!(
                settled > 0 && settled < n as usize,
                "{settled} of {n} settled"
            ),
            1 => assert!(diverged > 0 && diverged < n as usize, "{diverged} of {n}"),
            3 => assert!(runs[0].iter().all(|r| r.lyapunov.is_some())),
            _ => {}
        }
    }
    let adapter_shape = LoopShape::for_adapter(gpu.adapter().is_software()).unwrap();
    gpu.set_shape(adapter_shape);
}

fn main() -> std::process::ExitCode {
    use common::harness::Need;
    common::harness::main(harness_tests![
        Need::Gpu => [
            gpu_matches_cpu_f32_twin_over_50_periods,
            no_silent_loop_cap_over_many_dispatches,
            early_exit_settles_where_the_cpu_twin_does,
            diverged_lanes_do_not_disturb_others,
            full_lists_give_the_same_runs,
            small_lists_keep_the_lanes_busy,
            lyapunov_runs_survive_full_lists,
            device_monodromy_is_close_to_the_host_f64_one,
            gpu_agrees_with_rk45_on_a_32x32_map,
            continuation_on_gpu_matches_cpu,
            floquet_of_gpu_runs_is_close_to_cpu_f64,
            chains_as_lanes_carry_their_state_as_the_host_would,
            overlapping_tiles_hand_each_tile_over_complete_with_fewer_dispatches,
            both_loop_shapes_give_the_same_runs,
            drhs_matches_the_dual_rhs_of_model_rs,
            first_contact_probe_matches_cpu_f32_and_f64,
        ],
    ])
}
