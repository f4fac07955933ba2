//! A queue's rounds: each one submission of the uniform, dispatches for every lane in flight
//! and the copies of the done words and of the finished points' slots, the next submitted
//! before the last is read ([`Rounds::run`]); what the host knows of the points meanwhile
//! ([`Drain`]), the tiles it hands over as each completes ([`Groups`]), and the check that
//! turns a queue that stops making progress into an error ([`Watchdog`]).

use crate::engine::gpu::device::GpuContext;
use crate::engine::gpu::kernel::steps_per_dispatch;
use crate::engine::gpu::kernel::{range, read_mapped, DispatchParams};
use crate::engine::gpu::queue::buffers::{params, Buffers};
use crate::engine::gpu::queue::sizing::{
    group_lanes, per_dispatch_slots, slot_bytes, RoundSizer, DONE_WORDS,
};
use crate::engine::metrics::{Metrics, WORDS as METRIC_WORDS};
use crate::engine::run::{PositionJob, Stop};
use crate::engine::DispatchStats;
use crate::engine::PointRun;
use crate::model::{State, DIM};
use crate::plan::Numerics;

/// One submitted round: which staging buffer it copies into and the points whose slots it
/// copies.
pub(super) struct Round {
    idx: wgpu::SubmissionIndex,
    dispatches: u64,
    staging: usize,
    copied: std::ops::Range<u32>,
}

/// What the host knows of a queue's points while it runs. Slots are indexed by sequence
/// number (the order points started in), runs by job.
pub(super) struct Drain {
    points: u32,
    /// Ring slots of this queue, and bytes per slot.
    ring: u32,
    slot_bytes: u64,
    /// Per sequence number: (1 + diverged period, 1 + settled period, job) once its slot
    /// was seen complete.
    done: Vec<Option<(u32, u32, u32)>>,
    /// Every sequence number before this one is known complete.
    known: u32,
    /// Points scheduled for a copy (all before this one).
    copied: u32,
    /// Points whose outputs were read: their ring slots are free again.
    drained: u32,
    /// Upper bounds on the lane-steps left: every point not seen complete running its whole
    /// transient, and all the points' work less the slots issued (a bound while no slot
    /// idled).
    unseen_work: u64,
    unissued_work: u64,
    runs: Vec<Option<PointRun>>,
    groups: Groups,
}

/// The groups of a queue's jobs (tiles) handed over as each completes: consecutive job
/// ranges ending at `bounds`, with the runs each still waits for.
pub(super) struct Groups {
    bounds: Vec<usize>,
    left: Vec<usize>,
    /// Groups handed over (all before this one).
    handed: usize,
}

impl Groups {
    fn new(bounds: &[usize]) -> Self {
        let left = bounds
            .iter()
            .scan(0, |lo, &b| Some(b - std::mem::replace(lo, b)))
            .collect();
        Groups {
            bounds: bounds.to_vec(),
            left,
            handed: 0,
        }
    }

    /// Job `job`'s run was read.
    fn read(&mut self, job: usize) {
        self.left[self.bounds.partition_point(|&b| b <= job)] -= 1;
    }

    /// Hand every complete group not handed yet to `hand`, in order, taking its runs out
    /// of `runs` (the host keeps only the groups still running).
    fn hand_complete(
        &mut self,
        runs: &mut [Option<PointRun>],
        hand: &mut dyn FnMut(usize, Vec<PointRun>) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        while self.handed < self.bounds.len() && self.left[self.handed] == 0 {
            let lo = self.handed.checked_sub(1).map_or(0, |i| self.bounds[i]);
            let group = runs[lo..self.bounds[self.handed]]
                .iter_mut()
                .map(|r| r.take().expect("every point of a complete group read"))
                .collect();
            hand(self.handed, group)?;
            self.handed += 1;
        }
        Ok(())
    }
}

/// Turns a queue that stops making progress into an error instead of a hang. The lowest
/// sequence number not known complete has started (numbers are taken at a point's start),
/// and a started point never waits, so it ends within its own steps: at most `longest`
/// dispatches of its steps per dispatch. Once every started point is complete the host
/// copies and drains within two rounds. So rounds read with neither `known` nor `drained`
/// moving, more than twice `longest` dispatches and more than four rounds in all, mean the
/// kernel or the driver lost a point (a slot overwritten, a done word never written).
#[derive(Debug)]
struct Watchdog {
    longest: u64,
    seen: (u32, u32),
    dispatches: u64,
    rounds: u32,
}

impl Watchdog {
    /// For a queue whose longest point runs `max_steps` steps, `per_dispatch` a dispatch.
    fn new(max_steps: u64, per_dispatch: u32) -> Self {
        Watchdog {
            longest: max_steps.div_ceil(per_dispatch as u64) + 1,
            seen: (0, 0),
            dispatches: 0,
            rounds: 0,
        }
    }

    /// After reading a round of `dispatches` dispatches: `known` and `drained` as they now
    /// stand, of `points`.
    fn read(
        &mut self,
        dispatches: u64,
        (known, drained): (u32, u32),
        points: u32,
    ) -> anyhow::Result<()> {
        if (known, drained) != self.seen {
            (self.seen, self.dispatches, self.rounds) = ((known, drained), 0, 0);
            return Ok(());
        }
        self.dispatches += dispatches;
        self.rounds += 1;
        match self.rounds > 4 && self.dispatches > 2 * self.longest {
            true => anyhow::bail!(
                "the GPU queue made no progress in {} dispatches over {} rounds \
                 (points complete {known} of {points}, drained {drained}; a point needs at most \
                 {} dispatches): the kernel or the driver lost a point",
                self.dispatches,
                self.rounds,
                self.longest
            ),
            false => Ok(()),
        }
    }
}

/// One queue's rounds on the device: the kernel to dispatch, the buffers it was uploaded
/// into, and the queue's counters to add to.
pub(super) struct Rounds<'a> {
    pub ctx: &'a GpuContext,
    pub pipeline: &'a wgpu::ComputePipeline,
    pub bufs: &'a Buffers,
    pub lane_steps: &'a mut u64,
    pub stats: &'a mut DispatchStats,
}

impl Rounds<'_> {
    /// Integrate one queue, uploaded for `(lanes, ring)`, of whole chains of `chain_len`
    /// jobs each, cut into consecutive groups of jobs ending at `bounds`: each group's runs,
    /// in job order, go to `hand` (with the group's index) as soon as they are all read, the
    /// groups in order.
    pub(super) fn run(
        &mut self,
        stop: &Stop,
        numerics: &Numerics,
        (jobs, chain_len): (&[PositionJob], u32),
        (lanes, ring): (u32, u32),
        bounds: &[usize],
        hand: &mut dyn FnMut(usize, Vec<PointRun>) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        let points = jobs.len() as u32;
        let software = self.ctx.adapter.is_software();
        let steps = steps_per_dispatch(software);
        let mut params = params(
            numerics,
            (lanes, ring),
            (points, chain_len),
            (group_lanes(software, lanes), steps),
        );
        let per_dispatch = per_dispatch_slots(lanes, steps);
        let periods = (numerics.transient + numerics.record) as u64;
        let work: u64 = jobs.iter().map(|j| j.n as u64 * periods).sum();
        let mut sizer = RoundSizer::new(per_dispatch, ring, (points, work));
        let mut d = Drain {
            points,
            ring,
            slot_bytes: slot_bytes(numerics),
            done: vec![None; points as usize],
            known: 0,
            copied: 0,
            drained: 0,
            unseen_work: work,
            unissued_work: work,
            runs: (0..points).map(|_| None).collect(),
            groups: Groups::new(bounds),
        };
        let longest = jobs.iter().map(|j| j.n as u64).max().unwrap_or(0) * periods;
        let mut watchdog = Watchdog::new(longest, steps);
        let mut pending: Option<Round> = None;
        let mut k = 0;
        while d.drained < points {
            stop.check()?;
            params.limit = (d.drained as u64 + ring as u64).min(points as u64) as u32;
            // As many dispatches as the work left can use, within a submission's budget: a
            // round ahead of the reads never issues much more than the work there is.
            let left = d.unseen_work.min(d.unissued_work);
            let work = match d.known < points {
                true => left
                    .div_ceil(per_dispatch)
                    .clamp(1, sizer.size(points - d.known)) as u32,
                false => 0,
            };
            d.unissued_work = d.unissued_work.saturating_sub(work as u64 * per_dispatch);
            let round = self.submit(&params, work, k % 2, &mut d);
            if let Some(prev) = pending.replace(round) {
                let (dispatches, known) = (prev.dispatches, d.known);
                self.read(numerics, jobs, prev, &mut d)?;
                d.groups.hand_complete(&mut d.runs, hand)?;
                watchdog.read(dispatches, (d.known, d.drained), points)?;
                sizer.read(dispatches, d.known - known);
            }
            k += 1;
        }
        if let Some(last) = pending {
            self.read(numerics, jobs, last, &mut d)?;
        }
        d.groups.hand_complete(&mut d.runs, hand)
    }

    /// Submit one round: `work` dispatches, the copy of the done words, and the copy of the
    /// slots of the points known complete and not yet copied.
    fn submit(
        &mut self,
        params: &DispatchParams,
        work: u32,
        staging: usize,
        d: &mut Drain,
    ) -> Round {
        let (ctx, b) = (self.ctx, self.bufs);
        ctx.queue
            .write_buffer(&b.uniform, 0, bytemuck::bytes_of(params));
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        if work > 0 {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("rk4 queue"),
                timestamp_writes: None,
            });
            pass.set_pipeline(self.pipeline);
            pass.set_bind_group(0, &b.bind_group, &[]);
            for _ in 0..work {
                pass.dispatch_workgroups(params.lanes.div_ceil(params.group_lanes), 1, 1);
            }
        }
        let ring = d.ring;
        let done_bytes = ring as u64 * DONE_WORDS * 4;
        let out = &b.staging[staging];
        enc.copy_buffer_to_buffer(&b.done, 0, out, 0, done_bytes);
        // At most one ring's worth (the slots of points not drained yet), in point order:
        // two pieces where the run wraps.
        let copied = d.copied..d.known.min(d.drained + ring);
        let mut at = done_bytes;
        let mut p = copied.start;
        while p < copied.end {
            let slot = p % ring;
            let n = (copied.end - p).min(ring - slot);
            let bytes = n as u64 * d.slot_bytes;
            enc.copy_buffer_to_buffer(&b.hits, slot as u64 * d.slot_bytes, out, at, bytes);
            (at, p) = (at + bytes, p + n);
        }
        d.copied = copied.end;
        let w = work as u64;
        self.stats.dispatches += w;
        self.stats.lanes += w * params.lanes as u64;
        self.stats.lane_slots += w * per_dispatch_slots(params.lanes, params.steps);
        self.stats.readback_bytes += at;
        Round {
            idx: ctx.queue.submit([enc.finish()]),
            dispatches: w,
            staging,
            copied,
        }
    }

    /// Read a round's copies: which slots are complete, and the runs of the points it copied
    /// (their slots are then free).
    fn read(
        &mut self,
        numerics: &Numerics,
        jobs: &[PositionJob],
        round: Round,
        d: &mut Drain,
    ) -> anyhow::Result<()> {
        let (ctx, b) = (self.ctx, self.bufs);
        let done_bytes = d.ring as u64 * DONE_WORDS * 4;
        let copied = (round.copied.end - round.copied.start) as u64;
        let total = done_bytes + copied * d.slot_bytes;
        let data = read_mapped(ctx, &b.staging[round.staging], total, Some(round.idx))?;
        let words: &[u32] = bytemuck::cast_slice(&data[range(&(0..done_bytes))]);
        let periods = (numerics.transient + numerics.record) as u64;
        for w in words.chunks_exact(DONE_WORDS as usize) {
            let p = w[0].wrapping_sub(1) as usize;
            if w[0] != 0 && p < d.points as usize && d.done[p].is_none() {
                d.done[p] = Some((w[1], w[2], w[3]));
                d.unseen_work -= jobs[w[3] as usize].n as u64 * periods;
            }
        }
        while d.known < d.points && d.done[d.known as usize].is_some() {
            d.known += 1;
        }
        let slots: &[f32] = bytemuck::cast_slice(&data[range(&(done_bytes..total))]);
        let per = (d.slot_bytes / 4) as usize;
        for (i, p) in round.copied.clone().enumerate() {
            let slot = &slots[i * per..(i + 1) * per];
            let (diverged, settled, job) = d.done[p as usize].expect("copied when complete");
            let j = &jobs[job as usize];
            let run = point_run(numerics, (diverged, settled), slot, j);
            *self.lane_steps += run.periods(numerics) * j.n as u64;
            d.runs[job as usize] = Some(run);
            d.groups.read(job as usize);
        }
        d.drained = d.drained.max(round.copied.end);
        Ok(())
    }
}

/// A point's run from its done words (1 + diverged period, 1 + settled period) and its ring
/// slot (the recorded hits, the final state, the metric words, then with `--lyapunov` the
/// sum of ln |v| and the periods it counts), for job `job`.
fn point_run(
    numerics: &Numerics,
    (diverged, settled): (u32, u32),
    slot: &[f32],
    job: &PositionJob,
) -> PointRun {
    let diverged_at = (diverged != 0).then(|| diverged - 1);
    let recorded = match diverged_at {
        Some(p) => p.saturating_sub(numerics.transient).min(numerics.record),
        None => numerics.record,
    } as usize;
    let state = |i: usize| -> State<f64> { std::array::from_fn(|c| slot[i * DIM + c] as f64) };
    let words = (numerics.record as usize + 1) * DIM;
    let sums = words + METRIC_WORDS;
    let lyapunov = match slot.get(sums..sums + 2) {
        Some(&[ln, counted]) if numerics.lyapunov && diverged_at.is_none() && counted > 0.0 => {
            Some(ln as f64 / (counted as f64 * job.params.period()))
        }
        _ => None,
    };
    let metrics = diverged_at.is_none().then(|| {
        let w: [f64; METRIC_WORDS] = std::array::from_fn(|k| slot[words + k] as f64);
        Metrics::finish(&w, numerics.record as u64 * job.n as u64, &job.params)
    });
    PointRun {
        hits: (0..recorded).map(state).collect(),
        diverged_at,
        final_state: state(numerics.record as usize),
        lyapunov,
        settled_at: (settled != 0).then(|| settled - 1),
        metrics,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::gpu::kernel::MAX_STEPS_PER_DISPATCH;

    #[test]
    fn the_watchdog_waits_out_the_longest_point_and_then_fails() {
        // A point of 3 dispatches' steps: 4 dispatches a point, 8 allowed without progress.
        let mut w = Watchdog::new(3 * MAX_STEPS_PER_DISPATCH as u64, MAX_STEPS_PER_DISPATCH);
        assert_eq!(w.longest, 4);
        for _ in 0..8 {
            w.read(1, (0, 0), 10).unwrap();
        }
        // Many dispatches in few rounds are not enough: the reads lag by up to two rounds.
        let mut big = Watchdog::new(3 * MAX_STEPS_PER_DISPATCH as u64, MAX_STEPS_PER_DISPATCH);
        for _ in 0..4 {
            big.read(100, (0, 0), 10).unwrap();
        }
        assert!(big.read(100, (0, 0), 10).is_err());
        let err = w.read(1, (0, 0), 10).unwrap_err().to_string();
        assert!(err.contains("no progress in 9 dispatches"), "{err}");
        assert!(err.contains("complete 0 of 10"), "{err}");
    }

    #[test]
    fn progress_resets_the_watchdog() {
        let mut w = Watchdog::new(MAX_STEPS_PER_DISPATCH as u64, MAX_STEPS_PER_DISPATCH);
        for i in 0..100 {
            // Every third round a point completes; the count of dispatches never builds up.
            let known = i / 3;
            w.read(1, (known, known), 1000).unwrap();
        }
        // Drained moving alone is progress too.
        for i in 0..10 {
            w.read(5, (50, 40 + i), 1000).unwrap();
        }
    }
}
