//! A queue's rounds: each one submission of the uniform, the copies of the used parts of
//! the lists the round before last appended to this half, dispatches for every lane in
//! flight, and the copy of this round's append counters, the next round submitted before the
//! last is read ([`Rounds::run`]); what the host knows of the points meanwhile ([`Drain`]),
//! the tiles it hands over as each completes ([`Groups`]), and the check that turns a queue
//! that stops making progress into an error ([`Watchdog`]).

use crate::engine::gpu::device::GpuContext;
use crate::engine::gpu::kernel::steps_per_dispatch;
use crate::engine::gpu::kernel::{range, read_mapped, DispatchParams, STATE_BYTES};
use crate::engine::gpu::queue::buffers::{counters_at, params, Buffers};
use crate::engine::gpu::queue::sizing::{
    group_lanes, per_dispatch_slots, record_floats, Lists, RoundSizer, DONE_WORDS,
};
use crate::engine::metrics::{Metrics, WORDS as METRIC_WORDS};
use crate::engine::run::{PositionJob, Stop};
use crate::engine::DispatchStats;
use crate::engine::PointRun;
use crate::model::{State, DIM};
use crate::plan::Numerics;

/// One submitted round: its half (which staging buffer it copies into, which counters it
/// reads), its dispatches, and the (hits, completion records) of the round before last that
/// it copies.
pub(super) struct Round {
    idx: wgpu::SubmissionIndex,
    dispatches: u64,
    half: usize,
    copied: (u32, u32),
}

/// What the host knows of a queue's points while it runs.
pub(super) struct Drain {
    points: u32,
    lists: Lists,
    /// Bytes of one half of the float and the word buffer.
    half_bytes: (u64, u64),
    record_floats: usize,
    /// Per half: what the last round to append to it appended (hits, completion records),
    /// not yet copied.
    appended: [Option<(u32, u32)>; 2],
    /// Completion records counted by the rounds' counters, and read.
    counted: u32,
    read: u32,
    /// Per job: its hits read so far, in recorded order.
    hits: Vec<Vec<State<f64>>>,
    /// Upper bounds on the lane-steps left: every point not read running its whole
    /// transient, and all the points' work less the dispatches issued.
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
    /// of `runs` (the host keeps only the groups still running). A stop between two groups
    /// ends it there: one round can complete several groups, and a stop after the first is
    /// a stop.
    fn hand_complete(
        &mut self,
        stop: &Stop,
        runs: &mut [Option<PointRun>],
        hand: &mut dyn FnMut(usize, Vec<PointRun>) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        while self.handed < self.bounds.len() && self.left[self.handed] == 0 {
            stop.check()?;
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

/// Turns a queue that stops making progress into an error instead of a hang. A started
/// point runs to its end within its own steps (at most `longest` dispatches of its steps per
/// dispatch) but for pauses on a full list, and a round that a list was full in appended
/// to it; a completion record is counted by the round it is appended in and read two rounds
/// later. So rounds read with none of the counted records, the read records and the hits
/// appended moving, more than twice `longest` dispatches and more than four rounds in all,
/// mean the kernel or the driver lost a point.
#[derive(Debug)]
struct Watchdog {
    longest: u64,
    seen: (u32, u32, u64),
    dispatches: u64,
    rounds: u32,
}

impl Watchdog {
    /// For a queue whose longest point runs `max_steps` steps, `per_dispatch` a dispatch.
    fn new(max_steps: u64, per_dispatch: u32) -> Self {
        Watchdog {
            longest: max_steps.div_ceil(per_dispatch as u64) + 1,
            seen: (0, 0, 0),
            dispatches: 0,
            rounds: 0,
        }
    }

    /// After reading a round of `dispatches` dispatches: the records counted and read and
    /// the hits appended as they now stand, of `points`.
    fn read(&mut self, dispatches: u64, now: (u32, u32, u64), points: u32) -> anyhow::Result<()> {
        if now != self.seen {
            (self.seen, self.dispatches, self.rounds) = (now, 0, 0);
            return Ok(());
        }
        self.dispatches += dispatches;
        self.rounds += 1;
        match self.rounds > 4 && self.dispatches > 2 * self.longest {
            true => anyhow::bail!(
                "the GPU queue made no progress in {} dispatches over {} rounds \
                 (points complete {} of {points}, read {}; a point needs at most {} \
                 dispatches): the kernel or the driver lost a point",
                self.dispatches,
                self.rounds,
                now.0,
                now.1,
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
    /// Integrate one queue, uploaded for `lanes` lanes and `lists`, of whole chains of
    /// `chain_len` jobs each, cut into consecutive groups of jobs ending at `bounds`: each
    /// group's runs, in job order, go to `hand` (with the group's index) as soon as they are
    /// all read, the groups in order.
    pub(super) fn run(
        &mut self,
        stop: &Stop,
        numerics: &Numerics,
        (jobs, chain_len): (&[PositionJob], u32),
        (lanes, lists): (u32, Lists),
        bounds: &[usize],
        hand: &mut dyn FnMut(usize, Vec<PointRun>) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        let points = jobs.len() as u32;
        let software = self.ctx.adapter.is_software();
        let steps = steps_per_dispatch(software);
        let mut params = params(
            numerics,
            (lanes, lists),
            (points, chain_len),
            (group_lanes(software, lanes), steps),
        );
        let per_dispatch = per_dispatch_slots(lanes, steps);
        let periods = (numerics.transient + numerics.record) as u64;
        let work: u64 = jobs.iter().map(|j| j.n as u64 * periods).sum();
        let mut sizer = RoundSizer::new(per_dispatch, lists, (points, work, numerics.record));
        let mut d = Drain {
            points,
            lists,
            half_bytes: lists.half_bytes(numerics),
            record_floats: record_floats(numerics),
            appended: [None; 2],
            counted: 0,
            read: 0,
            hits: vec![Vec::new(); points as usize],
            unseen_work: work,
            unissued_work: work,
            runs: (0..points).map(|_| None).collect(),
            groups: Groups::new(bounds),
        };
        let longest = jobs.iter().map(|j| j.n as u64).max().unwrap_or(0) * periods;
        let mut watchdog = Watchdog::new(longest, steps);
        let mut pending: Option<Round> = None;
        let (mut k, mut appended) = (0, 0u64);
        while d.read < points {
            stop.check()?;
            params.half = (k % 2) as u32;
            // As many dispatches as the work left can use, within a submission's budget: a
            // round ahead of the reads never issues much more than the work there is.
            let left = d.unseen_work.min(d.unissued_work);
            let work = match d.counted < points {
                true => left
                    .div_ceil(per_dispatch)
                    .clamp(1, sizer.size(points - d.counted)) as u32,
                false => 0,
            };
            d.unissued_work = d.unissued_work.saturating_sub(work as u64 * per_dispatch);
            let round = self.submit(&params, work, &mut d);
            if let Some(prev) = pending.replace(round) {
                let (dispatches, counted, read) = (prev.dispatches, d.counted, d.read);
                let hits = self.read(numerics, jobs, prev, &mut d)?;
                stop.count((d.read - read) as u64);
                d.groups.hand_complete(stop, &mut d.runs, hand)?;
                appended += hits as u64;
                watchdog.read(dispatches, (d.counted, d.read, appended), points)?;
                sizer.read(dispatches, (d.counted - counted, hits));
            }
            k += 1;
        }
        // The last round submitted copies nothing the host still needs: every record is read.
        d.groups.hand_complete(stop, &mut d.runs, hand)
    }

    /// Submit one round in half `params.half`: the copies of what the round before last
    /// appended to this half, the clearing of its counters, `work` dispatches, and the copy
    /// of the counters.
    fn submit(&mut self, params: &DispatchParams, work: u32, d: &mut Drain) -> Round {
        let (ctx, b) = (self.ctx, self.bufs);
        let half = params.half as usize;
        ctx.queue
            .write_buffer(&b.uniform, 0, bytemuck::bytes_of(params));
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        let out = &b.staging[half];
        // Hits' floats, hits' words, records' floats, records' words, each from its list's
        // start in this half.
        let copied = d.appended[half].take().unwrap_or((0, 0));
        let (floats, words) = (half as u64 * d.half_bytes.0, half as u64 * d.half_bytes.1);
        let (hits, recs) = (copied.0 as u64, copied.1 as u64);
        let (hit_cap, rec_floats) = (d.lists.hits as u64, d.record_floats as u64);
        let pieces = [
            (&b.hits, floats, hits * STATE_BYTES),
            (&b.done, words, hits * 8),
            (
                &b.hits,
                floats + hit_cap * STATE_BYTES,
                recs * rec_floats * 4,
            ),
            (&b.done, words + hit_cap * 8, recs * DONE_WORDS * 4),
        ];
        let mut at = 16;
        for (from, offset, bytes) in pieces {
            if bytes > 0 {
                enc.copy_buffer_to_buffer(from, offset, out, at, bytes);
            }
            at += bytes;
        }
        enc.clear_buffer(&b.queue, counters_at(half), Some(8));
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
        enc.copy_buffer_to_buffer(&b.queue, counters_at(half), out, 0, 8);
        let w = work as u64;
        self.stats.dispatches += w;
        self.stats.lanes += w * params.lanes as u64;
        self.stats.lane_slots += w * per_dispatch_slots(params.lanes, params.steps);
        self.stats.readback_bytes += at;
        Round {
            idx: ctx.queue.submit([enc.finish()]),
            dispatches: w,
            half,
            copied,
        }
    }

    /// Read a round: its counters (what it appended, copied two rounds on), and the hits and
    /// completion records it copied, in the order they were appended (a lane's hits before
    /// its point's record). Returns the hits it appended.
    fn read(
        &mut self,
        numerics: &Numerics,
        jobs: &[PositionJob],
        round: Round,
        d: &mut Drain,
    ) -> anyhow::Result<u32> {
        let (hits, recs) = (round.copied.0 as usize, round.copied.1 as usize);
        let total = 16
            + (hits as u64) * (STATE_BYTES + 8)
            + recs as u64 * (d.record_floats as u64 * 4 + DONE_WORDS * 4);
        let staging = &self.bufs.staging[round.half];
        let data = read_mapped(self.ctx, staging, total, Some(round.idx))?;
        let counters: &[u32] = bytemuck::cast_slice(&data[0..8]);
        // A lane that found a list full still counted itself: only the first cap were kept.
        let appended = (counters[0].min(d.lists.hits), counters[1].min(d.lists.done));
        if counters[0] > d.lists.hits || counters[1] > d.lists.done {
            self.stats.full_rounds += 1;
        }
        d.appended[round.half] = Some(appended);
        d.counted += appended.1;
        let mut at = 16;
        let mut take = |bytes: usize| {
            at += bytes;
            &data[range(&((at - bytes) as u64..at as u64))]
        };
        let states: &[f32] = bytemuck::cast_slice(take(hits * STATE_BYTES as usize));
        let tags: &[u32] = bytemuck::cast_slice(take(hits * 8));
        for (s, tag) in states.chunks_exact(DIM).zip(tags.chunks_exact(2)) {
            let got = d.hits.get_mut(tag[0] as usize);
            let Some(h) = got.filter(|h| h.len() == tag[1] as usize) else {
                anyhow::bail!(
                    "the GPU queue's hit list holds job {}'s recorded period {} out of order \
                     or out of range: the kernel or the driver lost a hit",
                    tag[0],
                    tag[1]
                );
            };
            h.push(std::array::from_fn(|c| s[c] as f64));
        }
        let floats: &[f32] = bytemuck::cast_slice(take(recs * d.record_floats * 4));
        let words: &[u32] = bytemuck::cast_slice(take(recs * DONE_WORDS as usize * 4));
        let periods = (numerics.transient + numerics.record) as u64;
        for (tail, w) in floats
            .chunks_exact(d.record_floats)
            .zip(words.chunks_exact(DONE_WORDS as usize))
        {
            let job = w[0] as usize;
            let (Some(j), Some(None)) = (jobs.get(job), d.runs.get(job)) else {
                anyhow::bail!(
                    "the GPU queue completed job {job} twice or out of range (of {}): the \
                     kernel or the driver lost a point",
                    d.points
                );
            };
            let hits = std::mem::take(&mut d.hits[job]);
            let run = point_run(numerics, (w[1], w[2]), (hits, tail), j)
                .map_err(|e| anyhow::anyhow!("the GPU queue's job {job}: {e}"))?;
            *self.lane_steps += run.periods(numerics) * j.n as u64;
            d.unseen_work = d.unseen_work.saturating_sub(j.n as u64 * periods);
            d.runs[job] = Some(run);
            d.groups.read(job);
            d.read += 1;
        }
        Ok(appended.0)
    }
}

/// A point's run from its completion words (1 + diverged period, 1 + settled period), its
/// hits, and its record's floats (the final state, the metric words, then with `--lyapunov`
/// the sum of ln |v| and the periods it counts), for job `job`; an error where the hits are
/// not all there.
fn point_run(
    numerics: &Numerics,
    (diverged, settled): (u32, u32),
    (hits, tail): (Vec<State<f64>>, &[f32]),
    job: &PositionJob,
) -> Result<PointRun, String> {
    let diverged_at = (diverged != 0).then(|| diverged - 1);
    let recorded = match diverged_at {
        Some(p) => p.saturating_sub(numerics.transient).min(numerics.record),
        None => numerics.record,
    } as usize;
    if hits.len() != recorded {
        return Err(format!(
            "{} hits read where {recorded} were recorded",
            hits.len()
        ));
    }
    let lyapunov = match tail.get(DIM + METRIC_WORDS..) {
        Some(&[ln, counted]) if numerics.lyapunov && diverged_at.is_none() && counted > 0.0 => {
            Some(ln as f64 / (counted as f64 * job.params.period()))
        }
        _ => None,
    };
    let metrics = diverged_at.is_none().then(|| {
        let w: [f64; METRIC_WORDS] = std::array::from_fn(|k| tail[DIM + k] as f64);
        Metrics::finish(&w, numerics.record as u64 * job.n as u64, &job.params)
    });
    Ok(PointRun {
        hits,
        diverged_at,
        final_state: std::array::from_fn(|c| tail[c] as f64),
        lyapunov,
        settled_at: (settled != 0).then(|| settled - 1),
        metrics,
    })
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
            w.read(1, (0, 0, 0), 10).unwrap();
        }
        // Many dispatches in few rounds are not enough: the reads lag by up to two rounds.
        let mut big = Watchdog::new(3 * MAX_STEPS_PER_DISPATCH as u64, MAX_STEPS_PER_DISPATCH);
        for _ in 0..4 {
            big.read(100, (0, 0, 0), 10).unwrap();
        }
        assert!(big.read(100, (0, 0, 0), 10).is_err());
        let err = w.read(1, (0, 0, 0), 10).unwrap_err().to_string();
        assert!(err.contains("no progress in 9 dispatches"), "{err}");
        assert!(err.contains("complete 0 of 10"), "{err}");
    }

    #[test]
    fn progress_resets_the_watchdog() {
        let mut w = Watchdog::new(MAX_STEPS_PER_DISPATCH as u64, MAX_STEPS_PER_DISPATCH);
        for i in 0..100 {
            // Every third round a point completes; the count of dispatches never builds up.
            let known = i / 3;
            w.read(1, (known, known, 0), 1000).unwrap();
        }
        // Records read, or hits appended, moving alone is progress too.
        for i in 0..10 {
            w.read(5, (50, 40 + i, 0), 1000).unwrap();
        }
        for i in 0..10 {
            w.read(5, (50, 50, i), 1000).unwrap();
        }
    }
}
