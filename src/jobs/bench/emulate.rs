//! What the GPU engine's dispatches would be on a device with a given number of lanes in
//! flight, computed without a device: `rotorsweep bench --emulate --lanes-in-flight L`.
//! A model of schedules (which lane runs which point when, and the lane-step slots a SIMT
//! device issues for them), not an engine: nothing integrates here but the early-exit sample,
//! and nothing but `bench --emulate` runs it, so it lives under `bench`.
//!
//! Lavapipe fills its two cores with 64 lanes, so it cannot show how a discrete GPU (about
//! 270,000 resident threads on an H100) would be used. [`buckets`] replays the bucketed
//! lockstep engine the queue replaced (removed with `src/engine/gpu/lockstep.rs` after
//! commit 40451f2; kept here as the baseline the queue is measured against). Its schedule is
//! a function of the plan alone when every point runs its whole transient (early exit off):
//! sort each tile's points by steps per period N, cut buckets within
//! [`BUCKET_SPREAD`] of at most `L` lanes, and issue each bucket's periods as
//! dispatches of [`MAX_STEPS_PER_DISPATCH`] steps ([`submission`], the accounting
//! that engine kept while it ran). [`work_queue`] replays the queue engine
//! (`engine::gpu::queue`: each of `L` lanes takes the next point, longest N first, when its
//! point ends), for work per point either the whole transient or as measured with
//! early exit (by `bench --emulate --sample-early-exit`).
//!
//! Figures: lane utilisation = useful lane-steps / lane-step slots issued. A SIMT device
//! issues an instruction for a whole subgroup (a warp of 32 on NVIDIA, a wave of 32 or 64 on
//! AMD) while any of its lanes is live, and nothing for a subgroup whose lanes have all
//! returned, which is what a queue lane does once the queue is empty. So the slots issued are
//! the subgroup's width times the steps of its longest-lived lane, summed over subgroups, plus
//! the branches the flat loop issues a subgroup for at its lanes' period and point ends
//! (`subgroup_slots`; in the bucket engine every lane of a bucket runs to the bucket's end,
//! so there the two counts agree). Beside it, the same with a subgroup's lanes held at every
//! period end, as the period loop of a software adapter holds them ([`held_slots`]). Beside it, `occupancy` = useful lane-steps over every lane
//! in flight in every dispatch: how full the device is over the whole run, which the queue
//! cannot raise past the bound that its longest point sets (`docs/performance.md`). Also
//! lanes in flight per dispatch, and readback bytes per useful lane-step (buckets: hits and
//! status words of each recorded chunk, and the final states; the queue: each hit with its
//! tag and each point's completion record, as its lists carry them).

use serde::Serialize;

use crate::engine::gpu::kernel::{
    CLOCK_BYTES, HARDWARE_STEPS_PER_DISPATCH, LNSUM_BYTES, MAX_STEPS_PER_DISPATCH, STATE_BYTES,
    SUBMISSION_LANE_STEPS,
};
use crate::engine::gpu::queue;
use crate::engine::DispatchStats;
use crate::integrate::rk4::steps_per_period;
use crate::model::DIM;
use crate::plan::Plan;

/// Lanes whose N differ by up to this factor share a bucket (the faster ones idle at most
/// `1 - 1/BUCKET_SPREAD` of the time at chunk ends). Exact-N buckets would leave a 256-value
/// Omega axis with 256 tiny dispatch streams.
pub const BUCKET_SPREAD: f64 = 1.08;

/// Most recorded periods per readback chunk.
pub const MAX_SLOTS: u32 = 64;

/// What the work at a lane's period end costs its subgroup, in steps: in the flat loop
/// (`shaders/queue.wgsl`) a branch that the whole subgroup is issued for while the lanes
/// without a period end wait (the hit's store and the settling test: 86 to 141 arithmetic
/// expressions in naga's IR, against 322 for a step, and some 30 to 60 loads and stores where
/// a step has one texel fetch). An estimate from the shader, not a measurement: no GPU was
/// lent to measure it. At 1.0 instead, the 1024 x 1024 map's figure at 2^18 lanes falls from
/// 94.8 % to 93.1 %, at 2.0 to 90.8 %, at 3.0 to 88.6 % (`bench --emulate
/// --period-end-steps`; `docs/performance.md`, "Lanes held at period ends").
pub const PERIOD_END_STEPS: f64 = 0.3;

/// The same for a point's end (its slot and done words, the next claim and its start:
/// about 40 words of memory and two atomics), also an estimate.
pub const POINT_END_STEPS: f64 = 2.0;

/// The SIMT device an emulation counts slots for: its subgroup width, and what a period
/// end's branch costs there in steps (`bench --emulate --period-end-steps`, so the
/// sensitivity to that estimate is a command, not a rebuild).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Simt {
    pub subgroup: u32,
    pub period_end_steps: f64,
}

impl Simt {
    /// Subgroups of `subgroup` lanes, a period end at [`PERIOD_END_STEPS`].
    pub fn new(subgroup: u32) -> Self {
        Simt {
            subgroup,
            period_end_steps: PERIOD_END_STEPS,
        }
    }
}

/// u32: 0 live, 1 + the period it diverged in.
pub const STATUS_BYTES: u64 = 4;
/// Bytes of one lane's hit in one slot.
pub const HIT_BYTES: u64 = DIM as u64 * 4;

/// Bytes of the final read per lane of the bucketed engine: state, clock, status and
/// Lyapunov sums.
const FINAL_BYTES: u64 = STATE_BYTES + CLOCK_BYTES + STATUS_BYTES + LNSUM_BYTES;

/// The dispatches of one submission: `periods` periods of a bucket of `lanes` lanes whose
/// largest N is `n_max`, in dispatches of [`MAX_STEPS_PER_DISPATCH`] steps.
fn submission(lanes: u32, n_max: u32, periods: u32) -> DispatchStats {
    let dispatches = (periods as u64 * n_max as u64).div_ceil(MAX_STEPS_PER_DISPATCH as u64);
    DispatchStats {
        dispatches,
        lanes: dispatches * lanes as u64,
        lane_slots: dispatches * lanes as u64 * MAX_STEPS_PER_DISPATCH as u64,
        readback_bytes: 0,
        full_rounds: 0,
    }
}

/// Periods of one submission of a bucket: [`SUBMISSION_LANE_STEPS`] over its lanes and
/// largest N (at least one).
fn piece_periods(lanes: u32, n_max: u32) -> u32 {
    let per_period = lanes as u64 * n_max as u64;
    (SUBMISSION_LANE_STEPS / per_period.max(1)).clamp(1, u32::MAX as u64) as u32
}

fn add(a: &mut DispatchStats, b: DispatchStats) {
    a.dispatches += b.dispatches;
    a.lanes += b.lanes;
    a.lane_slots += b.lane_slots;
    a.readback_bytes += b.readback_bytes;
}

/// An emulated schedule's figures.
#[derive(Debug, Clone, Serialize)]
pub struct Emulated {
    /// `buckets` (the bucketed lockstep engine, a baseline), `work queue` (the engine) or
    /// `overlapping tiles (not built)` (a design: [`overlapping_tiles`]).
    pub design: &'static str,
    pub lanes_cap: u32,
    pub points: u64,
    pub dispatches: u64,
    pub useful_lane_steps: u64,
    /// Lanes in flight x steps of every dispatch.
    pub lane_slots: u64,
    /// Width of a subgroup, the unit a SIMT device issues instructions for (none for the
    /// buckets, whose lanes all run to their bucket's end, so every lane slot is issued).
    pub subgroup: Option<u32>,
    /// Slots issued in the flat loop (the kernel on a hardware adapter): for each subgroup,
    /// its width x (the steps until its last lane's work ends + what its period-end and
    /// point-end branches cost, [`PERIOD_END_STEPS`], [`POINT_END_STEPS`]).
    pub subgroup_slots: u64,
    /// Useful lane-steps / `subgroup_slots`: the issue's lane utilisation.
    pub lane_utilisation: f64,
    /// Useful lane-steps / the slots issued when a subgroup's lanes also wait for each other
    /// at every period end ([`held_slots`]: the queue kernel as built on a SIMT device); none
    /// for the buckets.
    pub held_utilisation: Option<f64>,
    /// Useful lane-steps / `lane_slots`.
    pub occupancy: f64,
    pub mean_lanes_in_flight: f64,
    pub max_lanes_in_flight: u64,
    /// Mean over dispatches of the lanes with a point at the dispatch's start (the rest
    /// idle through it: the queue ran dry).
    pub mean_busy_lanes: f64,
    pub readback_bytes_per_lane_step: f64,
    /// What each point's work is: its whole transient, or as measured with early exit.
    pub work: String,
}

impl Emulated {
    fn of(
        design: &'static str,
        lanes_cap: u32,
        points: u64,
        useful: u64,
        s: DispatchStats,
        max_lanes: u64,
        issued: Option<(u32, u64)>,
    ) -> Self {
        let occupancy = useful as f64 / s.lane_slots.max(1) as f64;
        let subgroup_slots = issued.map_or(s.lane_slots, |(_, slots)| slots);
        Emulated {
            design,
            lanes_cap,
            points,
            dispatches: s.dispatches,
            useful_lane_steps: useful,
            lane_slots: s.lane_slots,
            subgroup: issued.map(|(width, _)| width),
            subgroup_slots,
            lane_utilisation: useful as f64 / subgroup_slots.max(1) as f64,
            held_utilisation: None,
            occupancy,
            mean_lanes_in_flight: s.lanes as f64 / s.dispatches.max(1) as f64,
            max_lanes_in_flight: max_lanes,
            mean_busy_lanes: s.lanes as f64 / s.dispatches.max(1) as f64,
            readback_bytes_per_lane_step: s.readback_bytes as f64 / useful.max(1) as f64,
            work: "whole transient".into(),
        }
    }
}

/// Steps per period of every point of a fresh `plan`, in point order.
fn steps(plan: &Plan) -> Vec<u32> {
    (0..plan.n_points())
        .map(|i| steps_per_period(plan.point_params(i).period(), plan.numerics.max_step))
        .collect()
}

/// The bucketed lockstep engine's schedule of `plan` (fresh starts, whole transient) in tiles of
/// `tile_points` points on a device of `lanes_cap` lanes per bucket.
pub fn buckets(plan: &Plan, lanes_cap: u32, tile_points: u64) -> Emulated {
    let n_all = steps(plan);
    let periods = plan.numerics.transient + plan.numerics.record;
    let (mut total, mut useful, mut max_lanes) = (DispatchStats::default(), 0u64, 0u64);
    for tile in n_all.chunks(tile_points.max(1) as usize) {
        let mut n: Vec<u32> = tile.to_vec();
        n.sort_unstable();
        let mut i = 0;
        while i < n.len() {
            let mut e = i + 1;
            while e < n.len()
                && e - i < lanes_cap as usize
                && n[e] as f64 <= n[i] as f64 * BUCKET_SPREAD
            {
                e += 1;
            }
            let (lanes, n_max) = ((e - i) as u32, n[e - 1]);
            useful += n[i..e].iter().map(|&x| x as u64).sum::<u64>() * periods as u64;
            add(&mut total, bucket(plan, lanes, n_max));
            max_lanes = max_lanes.max(lanes as u64);
            i = e;
        }
    }
    Emulated::of(
        "buckets",
        lanes_cap,
        plan.n_points(),
        useful,
        total,
        max_lanes,
        None,
    )
}

/// One bucket's submissions: the transient in pieces, the recorded periods in chunks, each
/// chunk read back, then the final read.
fn bucket(plan: &Plan, lanes: u32, n_max: u32) -> DispatchStats {
    let n = &plan.numerics;
    let piece = piece_periods(lanes, n_max);
    let mut s = DispatchStats::default();
    let mut p = 0;
    while p < n.transient {
        let e = (p + piece).min(n.transient);
        add(&mut s, submission(lanes, n_max, e - p));
        p = e;
    }
    let total = n.transient + n.record;
    while p < total {
        let e = (p + MAX_SLOTS.min(piece)).min(total);
        add(&mut s, submission(lanes, n_max, e - p));
        s.readback_bytes += lanes as u64 * ((e - p) as u64 * HIT_BYTES + STATUS_BYTES);
        p = e;
    }
    s.readback_bytes += lanes as u64 * FINAL_BYTES;
    s
}

/// Lane-steps of every point of a fresh `plan` running its whole transient, in point order:
/// the work when early exit is off.
pub fn whole_work(plan: &Plan) -> Vec<u64> {
    let periods = (plan.numerics.transient + plan.numerics.record) as u64;
    steps(plan).iter().map(|&n| n as u64 * periods).collect()
}

/// Each lane's last finishing step when `lanes` lanes work through the points `order` with
/// lane-steps `work`, the next point going to the lane that frees first (the lowest-numbered
/// one among those that free together, as a subgroup's atomics claim in lane order).
fn lane_finish(order: &[usize], lanes: usize, work: &[u64]) -> Vec<u64> {
    let mut finish = vec![0u64; lanes];
    assign(order, lanes, work, |l, start, i| {
        finish[l] = start + work[i]
    });
    finish
}

/// [`lane_finish`]'s schedule, each point handed to `on(lane, start step, point)` as its
/// lane takes it.
fn assign(order: &[usize], lanes: usize, work: &[u64], mut on: impl FnMut(usize, u64, usize)) {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    let mut free: BinaryHeap<Reverse<(u64, usize)>> = (0..lanes).map(|l| Reverse((0, l))).collect();
    for &i in order {
        let Reverse((t, l)) = free.pop().expect("lanes");
        on(l, t, i);
        free.push(Reverse((t + work[i], l)));
    }
}

/// Steps at which some lane of a subgroup of `width` ends a period, summed over the
/// subgroups, in [`lane_finish`]'s schedule of independent lanes (the flat loop): the steps
/// its period-end branch is issued at. Lanes whose points share N and phase (started at
/// steps equal modulo N) end their periods at the same steps and share the branch; others
/// are counted apart (where two of them coincide by chance, once too often).
fn period_end_steps(order: &[usize], lanes: usize, work: &[u64], n: &[u32], width: usize) -> u64 {
    // Per subgroup, its points as (N, phase, start, end).
    let mut runs: Vec<Vec<(u64, u64, u64, u64)>> = vec![Vec::new(); lanes.div_ceil(width)];
    assign(order, lanes, work, |l, start, i| {
        let n = n[i].max(1) as u64;
        runs[l / width].push((n, start % n, start, start + work[i]));
    });
    let mut total = 0;
    for mut r in runs {
        r.sort_unstable();
        // Within one (N, phase) the period ends lie on one lattice: count the union of the
        // points' spans in periods.
        let mut i = 0;
        while i < r.len() {
            let (n, phase, mut lo, mut hi) = r[i];
            i += 1;
            while i < r.len() && (r[i].0, r[i].1) == (n, phase) {
                if r[i].2 > hi {
                    total += (hi - lo) / n;
                    lo = r[i].2;
                }
                hi = hi.max(r[i].3);
                i += 1;
            }
            total += (hi - lo) / n;
        }
    }
    total
}

/// The queue engine one tile at a time (`--tiles-in-flight 1`; as built where tiles do not
/// start fresh, `engine::gpu::queue`): each tile of `tile_points` points one queue,
/// longest N first, on `min(lanes_cap, points)` lanes, each taking the next point as soon
/// as its own ends ([`HARDWARE_STEPS_PER_DISPATCH`] steps a dispatch, every lane in every
/// dispatch, a lane with nothing left returning at once); `work` is each point's lane-steps
/// ([`whole_work`], or measured with early exit); slots issued counted for `simt`'s
/// subgroups. Readback: each point's hits and final state, and its done words.
pub fn work_queue(
    plan: &Plan,
    lanes_cap: u32,
    tile_points: u64,
    work: &[u64],
    simt: Simt,
) -> Emulated {
    let orders = tile_orders(plan, tile_points);
    queues("work queue", plan, lanes_cap, &orders, work, simt)
}

/// Tiles that overlap (`Queue::run_tiles`): the tiles of [`work_queue`], up to `per_queue`
/// at a time, join one queue (each still sorted longest N first, and each still complete,
/// so checkpointed, as soon as its last point ends), so the lanes that a tile's tail frees
/// take the next tile's points instead of idling until the tile's longest point ends. As
/// built for a hardware adapter, whose flat loop joins tiles whatever their N, with
/// `per_queue` = [`crate::engine::gpu::queue::TILES_IN_FLIGHT`] (a software adapter's period loop joins
/// only where N does not rise, `queue::joinable`; its held-lanes figure here is for joins
/// regardless of N).
pub fn overlapping_tiles(
    plan: &Plan,
    lanes_cap: u32,
    (tile_points, per_queue): (u64, usize),
    work: &[u64],
    simt: Simt,
) -> Emulated {
    let orders: Vec<Vec<usize>> = tile_orders(plan, tile_points)
        .chunks(per_queue.max(1))
        .map(|tiles| tiles.concat())
        .collect();
    let design = "overlapping tiles, as built";
    queues(design, plan, lanes_cap, &orders, work, simt)
}

/// The points of each tile of `tile_points` points, longest N first.
fn tile_orders(plan: &Plan, tile_points: u64) -> Vec<Vec<usize>> {
    let n_all = steps(plan);
    let tile = tile_points.max(1) as usize;
    (0..n_all.len())
        .step_by(tile)
        .map(|start| {
            let mut order: Vec<usize> = (start..(start + tile).min(n_all.len())).collect();
            order.sort_by_key(|&i| std::cmp::Reverse(n_all[i]));
            order
        })
        .collect()
}

/// Queues run one after another, each `orders` entry on `min(lanes_cap, its points)` lanes.
fn queues(
    design: &'static str,
    plan: &Plan,
    lanes_cap: u32,
    orders: &[Vec<usize>],
    work: &[u64],
    simt: Simt,
) -> Emulated {
    let (subgroup, period_end) = (simt.subgroup, simt.period_end_steps);
    let step = HARDWARE_STEPS_PER_DISPATCH as u64;
    let (mut total, mut busy, mut max_lanes) = (DispatchStats::default(), 0u64, 0u64);
    let (mut subgroup_slots, mut held) = (0u64, 0u64);
    let n_all = steps(plan);
    let width = subgroup.max(1) as usize;
    for order in orders {
        let lanes = (lanes_cap as usize).min(order.len()).max(1);
        // The flat loop's branches: a period end's at every step where a lane of the
        // subgroup ends a period, a point end's for each point (as if its lane alone).
        let ends = period_end_steps(order, lanes, work, &n_all, width) as f64 * period_end
            + order.len() as f64 * POINT_END_STEPS;
        subgroup_slots += (ends * subgroup as f64).round() as u64;
        let costs = (period_end, POINT_END_STEPS);
        held += held_slots(order, lanes, work, &n_all, width, costs);
        let mut finish = lane_finish(order, lanes, work);
        // A subgroup is issued until its last lane's work ends (the hardware allocates
        // a whole subgroup for a partial one).
        subgroup_slots += finish
            .chunks(subgroup.max(1) as usize)
            .map(|g| g.iter().max().copied().unwrap_or(0) * subgroup as u64)
            .sum::<u64>();
        finish.sort_unstable();
        let dispatches = finish.last().copied().unwrap_or(0).div_ceil(step);
        busy += (0..dispatches)
            .map(|d| (finish.len() - finish.partition_point(|&f| f <= d * step)) as u64)
            .sum::<u64>();
        total.dispatches += dispatches;
        total.lanes += dispatches * lanes as u64;
        total.lane_slots += dispatches * lanes as u64 * step;
        max_lanes = max_lanes.max(lanes as u64);
    }
    // What the queue's lists carry back: each hit with its tag, each point's completion
    // record (`engine::gpu::queue`).
    let record = plan.numerics.record as u64 * plan.n_points();
    let completion = queue::record_floats(&plan.numerics) as u64 * 4 + queue::DONE_WORDS * 4;
    total.readback_bytes = record * queue::LIST_HIT_BYTES + plan.n_points() * completion;
    let useful = work.iter().sum();
    let mut e = Emulated::of(
        design,
        lanes_cap,
        plan.n_points(),
        useful,
        total,
        max_lanes,
        Some((subgroup, subgroup_slots)),
    );
    e.mean_busy_lanes = busy as f64 / total.dispatches.max(1) as f64;
    e.held_utilisation = Some(useful as f64 / held.max(1) as f64);
    e
}

/// Slots a SIMT device issues for the queue of `order` on `lanes` lanes (`n` steps per
/// period and `work` lane-steps per point) when the lanes of a subgroup of `width` wait for
/// each other at every period end, as the queue kernel's period loop makes them (its shape on
/// software adapters, and the only one before the flat loop): a lane leaves the inner loop of
/// its steps at its point's period end, and the subgroup reconverges there before any lane
/// starts its next period. So the subgroup's lanes are in
/// phase, each round of one period per live lane costs the largest N among them, and a lane
/// whose point ends takes the next one at the end of a round. Event by event: a subgroup
/// runs rounds until one of its lanes' points ends, then those lanes claim (in time order
/// across subgroups, in lane order within one, as [`lane_finish`] claims).
/// `(period_end, point_end)` is what the work at those ends costs, in steps
/// ([`PERIOD_END_STEPS`], [`POINT_END_STEPS`]).
fn held_slots(
    order: &[usize],
    lanes: usize,
    work: &[u64],
    n: &[u32],
    width: usize,
    (period_end, point_end): (f64, f64),
) -> u64 {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    // Per lane: the N and periods left of its point (None: nothing left to claim).
    let mut held: Vec<Option<(u64, u64)>> = vec![None; lanes];
    let mut next = order.iter();
    let mut claim = |slot: &mut Option<(u64, u64)>| {
        *slot = next.by_ref().find_map(|&i| {
            let periods = work[i] / n[i].max(1) as u64;
            (periods > 0).then_some((n[i] as u64, periods))
        });
    };
    held.iter_mut().for_each(&mut claim);
    let groups = lanes.div_ceil(width);
    let mut events: BinaryHeap<Reverse<(u64, usize)>> =
        (0..groups).map(|g| Reverse((0, g))).collect();
    let mut slots = 0u64;
    while let Some(Reverse((t, g))) = events.pop() {
        let lanes_of = g * width..((g + 1) * width).min(lanes);
        for slot in &mut held[lanes_of.clone()] {
            if matches!(slot, Some((_, 0))) {
                claim(slot);
            }
        }
        let live = held[lanes_of.clone()].iter().flatten();
        let (Some(round), Some(rounds)) = (
            live.clone().map(|&(n, _)| n).max(),
            live.map(|&(_, p)| p).min(),
        ) else {
            continue; // every lane of the subgroup has returned
        };
        for (_, left) in held[lanes_of].iter_mut().flatten() {
            *left -= rounds;
        }
        // Each round ends in the period-end work, the subgroup's lanes together.
        let ends = rounds as f64 * period_end;
        slots += width as u64 * (round * rounds + ends.round() as u64);
        events.push(Reverse((t + round * rounds, g)));
    }
    slots + (order.len() as f64 * point_end * width as f64).round() as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::Axis;

    fn plan(n: u32) -> Plan {
        let mut p = Plan::new(vec![
            Axis::linear("omega", 0.05, 5.0, n),
            Axis::linear("k", 0.0, 5.0, n),
        ]);
        p.numerics.transient = 100;
        p.numerics.record = 64;
        p
    }

    #[test]
    fn one_bucket_of_equal_n_is_fully_used_but_for_the_last_dispatch() {
        let s = submission(100, 1000, 64);
        assert_eq!(s.dispatches, (64 * 1000u64).div_ceil(8192));
        assert_eq!(s.lane_slots, s.dispatches * 100 * 8192);
    }

    #[test]
    fn buckets_are_small_on_a_wide_omega_range_and_the_queue_keeps_lanes_full_with_points_to_spare()
    {
        let p = plan(128);
        let b = buckets(&p, 1 << 18, 1 << 18);
        // Omega spans a factor 100: ln 100 / ln 1.08 = 60 buckets for 16384 points.
        assert!(b.mean_lanes_in_flight < 1000.0, "{b:?}");
        assert!(
            b.lane_utilisation > 0.8 && b.lane_utilisation < 1.0,
            "{b:?}"
        );
        let w = whole_work(&p);
        let q = work_queue(&p, 256, 1 << 18, &w, Simt::new(32));
        assert_eq!(q.useful_lane_steps, b.useful_lane_steps);
        assert_eq!(q.max_lanes_in_flight, 256);
        assert!(q.lane_utilisation > 0.9 && q.occupancy > 0.9, "{q:?}");
        // One lane per point: nothing to balance, the longest point (Omega = 0.05, N 100
        // times Omega = 5's) holds the dispatches while the other lanes idle, so the device
        // is mostly empty; but neighbours in a subgroup have the same N and end together,
        // so the subgroups still issued use their slots.
        let one = work_queue(&p, 1 << 20, 1 << 18, &w, Simt::new(32));
        assert!(one.occupancy < 0.2, "{one:?}");
        assert!(one.lane_utilisation > 0.95, "{one:?}");
        assert!(
            one.mean_busy_lanes < 0.2 * one.mean_lanes_in_flight,
            "{one:?}"
        );
        // Tiles are queues of their own: one point a lane per tile is as bad.
        let tiled = work_queue(&p, 256, 256, &w, Simt::new(32));
        assert!(tiled.occupancy < 0.2, "{tiled:?}");
        // Work as measured with early exit: short points fill in around long ones (with
        // points enough per lane that the longest is shorter than a lane's share).
        let settled: Vec<u64> = w
            .iter()
            .enumerate()
            .map(|(i, &x)| if i % 7 == 0 { x } else { x / 10 })
            .collect();
        let e = work_queue(&p, 64, 1 << 18, &settled, Simt::new(32));
        // One point a lane: one long lane in seven keeps its subgroup issued while the
        // others idle, so the subgroup count sees what a count of live lanes would not.
        let diverged = work_queue(&p, 1 << 20, 1 << 18, &settled, Simt::new(32));
        assert!(diverged.lane_utilisation < 0.4, "{diverged:?}");
        let lanes_only = work_queue(&p, 1 << 20, 1 << 18, &settled, Simt::new(1));
        assert!(lanes_only.lane_utilisation > 0.99, "{lanes_only:?}");
        assert!(e.lane_utilisation > 0.9, "{e:?}");
    }

    #[test]
    fn a_dearer_period_end_issues_more_slots_for_the_same_work() {
        let p = plan(32);
        let w = whole_work(&p);
        let at = |period_end_steps| {
            let simt = Simt {
                subgroup: 32,
                period_end_steps,
            };
            work_queue(&p, 256, 1 << 18, &w, simt)
        };
        let (free, est, dear) = (at(0.0), at(PERIOD_END_STEPS), at(3.0));
        assert_eq!(free.useful_lane_steps, dear.useful_lane_steps);
        assert!(free.subgroup_slots < est.subgroup_slots, "{free:?} {est:?}");
        assert!(est.subgroup_slots < dear.subgroup_slots, "{est:?} {dear:?}");
        assert!(dear.lane_utilisation < est.lane_utilisation);
        // The held count charges a period end once a round, so it moves too.
        assert!(dear.held_utilisation < free.held_utilisation);
    }

    #[test]
    fn lanes_held_at_period_ends_wait_for_their_subgroups_longest_n() {
        const FREE: (f64, f64) = (0.0, 0.0);
        // Two lanes of one subgroup: point 0 (N 200) and point 1 (N 100) start together, 10
        // periods each, then point 2 (N 100, 10 periods). Independent lanes: lane 1 runs
        // points 1 and 2 in the 2000 steps lane 0 runs point 0, every slot used. Held at
        // period ends: each round costs N 200 while point 0 runs, so points 0 and 1 end
        // together at 2000, point 2 then runs alone to 3000: 4000 useful of 6000 slots.
        let n = [200, 100, 100];
        let work = [2000, 1000, 1000];
        assert_eq!(held_slots(&[0, 1, 2], 2, &work, &n, 2, FREE), 6000);
        let finish = lane_finish(&[0, 1, 2], 2, &work);
        assert_eq!(finish, vec![2000, 2000]);
        // Equal N: held or not, the same slots. Subgroups of one lane are never held.
        assert_eq!(held_slots(&[1, 2], 2, &work, &n, 2, FREE), 2000);
        assert_eq!(held_slots(&[0, 1, 2], 2, &work, &n, 1, FREE), 4000);
        // A point with no periods (diverged in its first) takes no round.
        assert_eq!(
            held_slots(&[0, 1, 2], 2, &[2000, 0, 1000], &n, 2, FREE),
            4000
        );
        // The flat loop's period-end branches: points of one N and phase share theirs.
        assert_eq!(period_end_steps(&[1, 2], 2, &work, &n, 2), 10);
        assert_eq!(period_end_steps(&[0, 1, 2], 2, &work, &n, 2), 10 + 20);
        assert_eq!(period_end_steps(&[1, 2], 2, &work, &n, 1), 20);
        // With the ends' work: 20 rounds of period ends and 3 point ends, for both lanes.
        let costs = (0.5, 2.0);
        assert_eq!(
            held_slots(&[0, 1, 2], 2, &work, &n, 2, costs),
            6000 + 2 * 10 + 12
        );
    }

    #[test]
    fn overlapping_tiles_remove_all_but_the_last_tiles_tail() {
        // Four tiles of 4096 points on 1024 lanes, Omega the slow axis so N falls from tile
        // to tile: each tile's longest points hold its queue's end while most lanes idle.
        // Joined, the next tile's points fill those lanes, so the four tails become one:
        // fewer dispatches, fuller lanes, the same work; one tile alone is the same either
        // way.
        let p = plan(128);
        let slow = Plan::new(vec![p.axes[1].clone(), p.axes[0].clone()]);
        let slow = Plan {
            numerics: p.numerics,
            ..slow
        };
        let w = whole_work(&slow);
        let tiled = work_queue(&slow, 1024, 4096, &w, Simt::new(32));
        let over = overlapping_tiles(&slow, 1024, (4096, 4), &w, Simt::new(32));
        eprintln!(
            "four tiles on 1024 lanes: {} dispatches joined, {} one at a time",
            over.dispatches, tiled.dispatches
        );
        assert_eq!(over.useful_lane_steps, tiled.useful_lane_steps);
        assert!(
            (over.dispatches as f64) < 0.9 * tiled.dispatches as f64,
            "{over:?} against {tiled:?}"
        );
        assert!(over.occupancy > 1.1 * tiled.occupancy, "{over:?}");
        let in_twos = overlapping_tiles(&slow, 1024, (4096, 2), &w, Simt::new(32));
        assert!(in_twos.dispatches > over.dispatches && in_twos.dispatches < tiled.dispatches);
        // Tiles that each span the Omega axis join too (the flat loop holds no lane at a
        // period end), and gain as much. Held at period ends, as the period loop holds
        // them, the joins cost a share of the slots once points end at scattered periods
        // (early exit): a lane that ends early takes the next tile's longest points beside
        // its subgroup's short ones.
        let wm = whole_work(&p);
        let mixed_tiled = work_queue(&p, 1024, 4096, &wm, Simt::new(32));
        let mixed_over = overlapping_tiles(&p, 1024, (4096, 4), &wm, Simt::new(32));
        assert!(
            (mixed_over.dispatches as f64) < 0.9 * mixed_tiled.dispatches as f64,
            "{mixed_over:?} against {mixed_tiled:?}"
        );
        let settled: Vec<u64> = wm
            .iter()
            .enumerate()
            .map(|(i, &x)| if i % 7 == 0 { x } else { x / 10 })
            .collect();
        let early = overlapping_tiles(&p, 1024, (4096, 4), &settled, Simt::new(32));
        let (held, flat) = (early.held_utilisation.unwrap(), early.lane_utilisation);
        eprintln!("mixed N joined, early exit: held {held:.3}, flat {flat:.3}");
        assert!(held < flat - 0.05, "held {held} against flat {flat}");
        let whole = work_queue(&slow, 1024, 1 << 20, &w, Simt::new(32));
        let whole_over = overlapping_tiles(&slow, 1024, (1 << 20, 4), &w, Simt::new(32));
        assert_eq!(whole.dispatches, whole_over.dispatches);
        // Never below the longest point's own dispatches.
        let longest = w
            .iter()
            .max()
            .unwrap()
            .div_ceil(HARDWARE_STEPS_PER_DISPATCH as u64);
        assert!(over.dispatches >= longest, "{over:?}");
    }
}
