//! The one point driver: every CPU path (the scalar and SIMD RK4 engines, the rk45
//! reference, the tangent runs and `inspect`) runs a point's `transient` periods unrecorded,
//! then `record` periods whose end states are its Poincaré section hits, through
//! [`drive`]. The GPU kernel is the same loop in WGSL (`shaders/queue.wgsl`).
//!
//! The driver owns the loop and the bookkeeping (hits, divergence, final state); a
//! [`PeriodStepper`] owns the arithmetic of one forcing period for one or more lanes, with a
//! hook for Benettin's renormalisation at period ends ([`PeriodStepper::end_period`]), and a
//! [`StepObserver`] sees every step of the recorded periods (`inspect`'s time series).
//!
//! Also here, shared by the engines: the walks of a tile along its chains (position by
//! position for the CPU SIMD engines, chain by chain for the scalar ones, chains as lanes for
//! the GPU's queue, [`chain_jobs`]) and where each point of a chain starts ([`next_start`]).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

use super::metrics::Metrics;
use super::settle::{Settle, SettleRule};
use crate::integrate::rk4::steps_per_period;
use crate::model::{Params, State, DIM};
use crate::plan::{Numerics, Plan, StartMode, Tile};

/// The scan's line to an engine running a tile: a request to stop (set by a signal
/// handler), which engines check between units of work of about a second and answer by
/// giving up the tile with [`Stopped`] (the scan then discards it); and the engines' count
/// of the points they have finished, which a progress line reads while a tile runs.
#[derive(Debug, Clone, Default)]
pub struct Stop {
    flag: Option<Arc<AtomicBool>>,
    done: Arc<AtomicU64>,
}

impl Stop {
    pub fn new(flag: Arc<AtomicBool>) -> Self {
        Stop {
            flag: Some(flag),
            done: Arc::default(),
        }
    }

    pub fn is_set(&self) -> bool {
        self.flag.as_ref().is_some_and(|f| f.load(Ordering::SeqCst))
    }

    /// `n` more points finished (completed runs, kept or not: a stopped tile's count
    /// stays).
    pub fn count(&self, n: u64) {
        self.done.fetch_add(n, Ordering::Relaxed);
    }

    /// The points finished since this stop was made, by every engine holding a clone.
    pub fn points_done(&self) -> Arc<AtomicU64> {
        self.done.clone()
    }

    /// `Err(Stopped)` once a stop was requested.
    pub fn check(&self) -> Result<(), Stopped> {
        match self.is_set() {
            true => Err(Stopped),
            false => Ok(()),
        }
    }
}

/// An engine gave up a tile because a stop was requested.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("stopped by a signal before the tile was complete")]
pub struct Stopped;

/// The raw result of integrating one point: what every engine hands back.
#[derive(Debug, Clone, PartialEq)]
pub struct PointRun {
    /// Recorded section hits, in period order (fewer than `record` if the point diverged).
    /// Stored as f64 whatever the engine's precision; f32 engines' values convert exactly.
    pub hits: Vec<State<f64>>,
    /// Set when the point diverged; the period (counted from the start, 0-based, a skipped
    /// transient counted as if it had run) in which it happened.
    pub diverged_at: Option<u32>,
    /// State at the end of the integration (the last good state if diverged); what a
    /// continuation chain carries to its next point.
    pub final_state: State<f64>,
    /// Largest Lyapunov exponent (1/tau) over the recorded periods, when asked for.
    pub lyapunov: Option<f64>,
    /// With early exit: the period count at which the point settled and its transient
    /// ended ([`super::settle`]); `None` when it ran the whole transient.
    pub settled_at: Option<u32>,
    /// The orbit metrics of its recorded periods ([`super::metrics`]); `None` when it
    /// diverged.
    pub metrics: Option<Metrics>,
}

impl PointRun {
    /// What a driver stopped by a signal hands back for a point it did not finish: no hits,
    /// its start as its final state. It never reaches an output: every engine checks the
    /// stop after its tile ([`Stop::check`]) and the scan discards the tile.
    pub fn stopped(start: State<f64>) -> PointRun {
        PointRun {
            hits: Vec::new(),
            diverged_at: None,
            final_state: start,
            lyapunov: None,
            settled_at: None,
            metrics: None,
        }
    }

    /// A run with no hits yet, room for `record`.
    pub fn empty(record: u32) -> Self {
        PointRun {
            hits: Vec::with_capacity(record as usize),
            diverged_at: None,
            final_state: [0.0; DIM],
            lyapunov: None,
            settled_at: None,
            metrics: None,
        }
    }

    /// Forcing periods actually integrated: the transient a settled point skipped is not
    /// counted, and a diverged point stops at the period it diverged in.
    pub fn periods(&self, numerics: &Numerics) -> u64 {
        let skipped = self.settled_at.map_or(0, |s| numerics.transient - s);
        let end = match self.diverged_at {
            Some(p) => p,
            None => numerics.transient + numerics.record,
        };
        (end - skipped) as u64
    }

    /// The last recorded section point, if any.
    pub fn last_hit(&self) -> Option<&State<f64>> {
        self.hits.last()
    }
}

/// Sees the state after every step of a recorded period.
pub trait StepObserver {
    /// False for [`NoObserver`]: steppers skip the per-step conversion entirely.
    const ACTIVE: bool = true;
    /// Called at the start of each recorded period with the lane's state.
    fn period_start(&mut self, _lane: usize, _s: &State<f64>) {}
    /// Called after each step that did not diverge.
    fn step(&mut self, lane: usize, s: &State<f64>);
}

/// The observer of unobserved runs (compiles to nothing).
pub struct NoObserver;

impl StepObserver for NoObserver {
    const ACTIVE: bool = false;
    #[inline(always)]
    fn step(&mut self, _lane: usize, _s: &State<f64>) {}
}

/// One forcing period of arithmetic for [`PeriodStepper::lanes`] lanes, each carrying one
/// point at a time.
pub trait PeriodStepper {
    /// Lanes this stepper carries (each starts with one point).
    fn lanes(&self) -> usize;
    /// Advance every lane with `alive[lane]` by one forcing period. A lane that diverges stops
    /// at that step and gets `alive[lane] = false`; the others are unaffected.
    fn advance<O: StepObserver>(&mut self, alive: &mut [bool], observer: &mut O);
    /// A lane's current state.
    fn state(&self, lane: usize) -> State<f64>;
    /// Whether the stepper computes in f32 (the precision early exit compares in).
    const F32: bool = false;
    /// Points this stepper's indices range over: its lanes' first points, then those
    /// [`PeriodStepper::refill`] loads (a queue shared with other steppers has more points
    /// than this one runs).
    fn points(&self) -> usize {
        self.lanes()
    }
    /// The index of the point `lane` starts with.
    fn first_point(&self, lane: usize) -> usize {
        lane
    }
    /// Load the next point of the stepper's queue into `lane`, whose point has ended, and
    /// return that point's index; `None` once the queue is empty (the lane then idles). A
    /// lane never waits for the other lanes' points.
    fn refill(&mut self, _lane: usize) -> Option<usize> {
        None
    }
    /// Called after each period in which some lane is still live; `recorded[lane]` says
    /// whether that lane's hit of the period is recorded. Benettin's renormalisation goes
    /// here.
    #[inline(always)]
    fn end_period(&mut self, _recorded: &[bool]) {}
    /// A lane's largest Lyapunov exponent at the end of the run, for tangent steppers.
    fn exponent(&self, _lane: usize) -> Option<f64> {
        None
    }
    /// `lane`'s point begins its recorded periods now, at state `s`: its orbit metrics
    /// ([`super::metrics`]) start here.
    fn record_start(&mut self, lane: usize, s: &State<f64>);
    /// The orbit metrics of `lane`'s point at the end of its `record` recorded periods.
    fn metrics(&self, lane: usize, record: u32) -> Option<Metrics>;
    /// Whether a stop was requested: [`drive`] then gives the stepper up between two
    /// periods, so a signal is answered within one period rather than a whole point (the
    /// caller discards the unfinished tile).
    fn stopped(&self) -> bool {
        false
    }

    /// A point has finished: steppers that run a tile's queue count it on their stop
    /// ([`Stop::count`]) for progress inside the tile.
    fn point_done(&self) {}
}

/// Run `transient + record` periods of every point of `stepper` and return one run per
/// point it ran, with the point's index, in index order. A diverged point's run ends at the period it diverged in, with the
/// state that period started from as its final state (a diverged state cannot be
/// continued). With early exit ([`settle`](super::settle)) a point whose hits repeat ends
/// its transient there and records at once. Each lane keeps its own clock and takes the
/// next point as soon as its point ends ([`PeriodStepper::refill`]).
#[inline(always)]
pub fn drive<S: PeriodStepper>(numerics: &Numerics, stepper: &mut S) -> Vec<(usize, PointRun)> {
    drive_observed(numerics, stepper, &mut NoObserver)
}

/// One lane's point in [`drive_observed`]: which point, its clock and its run so far.
struct Slot {
    point: usize,
    /// Completed periods (a skipped transient counted as if it had run).
    period: u32,
    /// The state the current period started from.
    before: State<f64>,
    /// The settling test, with early exit.
    settle: Option<Settle>,
    run: PointRun,
}

impl Slot {
    fn new(point: usize, start: State<f64>, numerics: &Numerics, settles: bool) -> Self {
        Slot {
            point,
            period: 0,
            before: start,
            settle: settles.then(|| Settle::new(start)),
            run: PointRun::empty(numerics.record),
        }
    }

    fn recording(&self, numerics: &Numerics) -> bool {
        self.period >= numerics.transient
    }

    /// The period just run ended with state `h`: record it, or run the settling test during
    /// the transient (a settled point jumps to its recorded periods). True once the point
    /// has run all its periods.
    fn end_period(
        &mut self,
        h: State<f64>,
        numerics: &Numerics,
        rule: Option<&SettleRule>,
    ) -> bool {
        let recorded = self.recording(numerics);
        self.period += 1;
        if recorded {
            self.run.hits.push(h);
        } else if let (Some(rule), Some(test)) = (rule, &mut self.settle) {
            if self.period < numerics.transient && test.observe(self.period, &h, rule) {
                self.run.settled_at = Some(self.period);
                self.period = numerics.transient;
            }
        }
        self.period >= numerics.transient + numerics.record
    }
}

/// [`drive`] with an observer of every step of the recorded periods. The observer sees the
/// periods in which every busy lane records: all the recorded periods of a one-lane stepper
/// (`inspect`'s use).
#[inline(always)]
pub fn drive_observed<S: PeriodStepper, O: StepObserver>(
    numerics: &Numerics,
    stepper: &mut S,
    observer: &mut O,
) -> Vec<(usize, PointRun)> {
    let rule = SettleRule::of(numerics, S::F32);
    let lanes = stepper.lanes();
    let mut runs: Vec<Option<PointRun>> = (0..stepper.points()).map(|_| None).collect();
    let mut slots: Vec<Option<Slot>> = (0..lanes)
        .map(|l| {
            let point = stepper.first_point(l);
            Some(Slot::new(point, stepper.state(l), numerics, rule.is_some()))
        })
        .collect();
    let mut alive = vec![true; lanes];
    let mut recorded = vec![false; lanes];
    while slots.iter().any(Option::is_some) && !stepper.stopped() {
        let mut all_recorded = true;
        for (lane, slot) in slots.iter_mut().enumerate() {
            if let Some(s) = slot {
                s.before = stepper.state(lane);
                recorded[lane] = s.recording(numerics);
                all_recorded &= recorded[lane];
                if s.period == numerics.transient {
                    stepper.record_start(lane, &s.before);
                }
            }
        }
        if all_recorded && O::ACTIVE {
            for (lane, s) in slots.iter().enumerate() {
                if let Some(s) = s {
                    observer.period_start(lane, &s.before);
                }
            }
            stepper.advance(&mut alive, observer);
        } else {
            stepper.advance(&mut alive, &mut NoObserver);
        }
        if alive.iter().any(|a| *a) {
            stepper.end_period(&recorded);
        }
        for lane in 0..lanes {
            let Some(s) = &mut slots[lane] else { continue };
            let ended = match alive[lane] {
                false => {
                    s.run.diverged_at = Some(s.period);
                    s.run.final_state = s.before;
                    true
                }
                true => s.end_period(stepper.state(lane), numerics, rule.as_ref()),
            };
            if !ended {
                continue;
            }
            if alive[lane] {
                s.run.final_state = stepper.state(lane);
                s.run.lyapunov = stepper.exponent(lane);
                s.run.metrics = stepper.metrics(lane, numerics.record);
            }
            let s = slots[lane].take().expect("busy lane");
            runs[s.point] = Some(s.run);
            stepper.point_done();
            slots[lane] = stepper
                .refill(lane)
                .map(|p| Slot::new(p, stepper.state(lane), numerics, rule.is_some()));
            alive[lane] = slots[lane].is_some();
        }
    }
    runs.into_iter()
        .enumerate()
        .filter_map(|(i, r)| Some((i, r?)))
        .collect()
}

/// Drive a single point (the scalar steppers) and return its run; a stopped stepper's is
/// [`PointRun::stopped`].
pub fn drive_one<S: PeriodStepper>(numerics: &Numerics, stepper: &mut S) -> PointRun {
    let start = stepper.state(0);
    drive(numerics, stepper)
        .pop()
        .map_or_else(|| PointRun::stopped(start), |r| r.1)
}

/// A stepper that [`drive`] gives up between periods once `stop` is set: how the scalar
/// paths (`cpu-scalar`, `rk45`, tangent points) answer a signal within a period instead of
/// a whole point. Everything else is the inner stepper's.
pub struct Stoppable<'a, S> {
    inner: S,
    stop: &'a Stop,
}

impl<'a, S> Stoppable<'a, S> {
    pub fn new(inner: S, stop: &'a Stop) -> Self {
        Stoppable { inner, stop }
    }

    pub fn inner(&self) -> &S {
        &self.inner
    }
}

impl<S: PeriodStepper> PeriodStepper for Stoppable<'_, S> {
    fn lanes(&self) -> usize {
        self.inner.lanes()
    }
    #[inline(always)]
    fn advance<O: StepObserver>(&mut self, alive: &mut [bool], observer: &mut O) {
        self.inner.advance(alive, observer)
    }
    fn state(&self, lane: usize) -> State<f64> {
        self.inner.state(lane)
    }
    const F32: bool = S::F32;
    fn points(&self) -> usize {
        self.inner.points()
    }
    fn first_point(&self, lane: usize) -> usize {
        self.inner.first_point(lane)
    }
    fn refill(&mut self, lane: usize) -> Option<usize> {
        self.inner.refill(lane)
    }
    #[inline(always)]
    fn end_period(&mut self, recorded: &[bool]) {
        self.inner.end_period(recorded)
    }
    fn exponent(&self, lane: usize) -> Option<f64> {
        self.inner.exponent(lane)
    }
    fn record_start(&mut self, lane: usize, s: &State<f64>) {
        self.inner.record_start(lane, s)
    }
    fn metrics(&self, lane: usize, record: u32) -> Option<Metrics> {
        self.inner.metrics(lane, record)
    }
    fn stopped(&self) -> bool {
        self.stop.is_set() || self.inner.stopped()
    }
}

/// Fixed-step RK4 lane-steps of point `index`'s run: its integrated periods times N (for
/// rk45, the fixed-step equivalent).
pub fn lane_steps(plan: &Plan, index: u64, run: &PointRun) -> u64 {
    let params = plan.run_params(index);
    let n = steps_per_period(params.period(), plan.numerics.max_step);
    run.periods(&plan.numerics) * n as u64
}

/// One point of a tile position: where its run goes (offset in [`Plan::tile_points`] order),
/// its parameters, steps per period and start state.
#[derive(Debug, Clone, Copy)]
pub struct PositionJob {
    pub slot: usize,
    pub params: Params,
    pub n: u32,
    pub start: State<f64>,
}

impl PositionJob {
    /// Position `pos` of chain `chain`, its run going to `slot`, starting from `start`.
    pub fn new(plan: &Plan, chain: u64, pos: u32, slot: usize, start: State<f64>) -> Self {
        let params = plan.run_params(plan.run_of(chain, pos));
        PositionJob {
            slot,
            params,
            n: steps_per_period(params.period(), plan.numerics.max_step),
            start,
        }
    }
}

/// Walk a tile position by position along its chains (one position when starting fresh). At
/// each, the jobs of all its chains, sorted by N, go to `run`, which returns one run per job
/// in the same order; a chain's next position starts from its previous run ([`next_start`]).
/// The CPU engines' SIMD lanes run this way (the GPU's queue takes whole chains instead).
pub fn run_by_position(
    plan: &Plan,
    tile: &Tile,
    starts: &[State<f64>],
    mut run: impl FnMut(&[PositionJob]) -> anyhow::Result<Vec<PointRun>>,
) -> anyhow::Result<Vec<PointRun>> {
    let n_chains = (tile.chains.end - tile.chains.start) as usize;
    let len = (tile.positions.end - tile.positions.start) as usize;
    let mut results: Vec<Option<PointRun>> = (0..n_chains * len).map(|_| None).collect();
    for (k, pos) in tile.positions.clone().enumerate() {
        let mut jobs: Vec<PositionJob> = (0..n_chains)
            .map(|c| {
                let slot = c * len + k;
                let chain = tile.chains.start + c as u64;
                let start = match k {
                    0 => starts[c],
                    _ => next_start(
                        plan,
                        chain,
                        results[slot - 1].as_ref().expect("previous position ran"),
                    ),
                };
                PositionJob::new(plan, chain, pos, slot, start)
            })
            .collect();
        jobs.sort_by_key(|j| j.n);
        let runs = run(&jobs)?;
        anyhow::ensure!(
            runs.len() == jobs.len(),
            "engine returned {} runs for {} jobs",
            runs.len(),
            jobs.len()
        );
        for (j, r) in jobs.iter().zip(runs) {
            results[j.slot] = Some(r);
        }
    }
    Ok(results
        .into_iter()
        .map(|r| r.expect("every point ran"))
        .collect())
}

/// A tile's jobs chain by chain (slot `c * len + k` for position `k` of the tile's chain
/// `c`), and the chain length `len`: where each chain is one lane's (the GPU queue). A
/// chain's first job starts from `starts[c]`; every later one carries the chain's initial
/// state ([`Plan::chain_initial`]) as its start, which the lane uses only where
/// [`next_start`] would: after a diverged point (otherwise it continues from the lane's
/// state).
pub fn chain_jobs(plan: &Plan, tile: &Tile, starts: &[State<f64>]) -> (Vec<PositionJob>, usize) {
    let len = (tile.positions.end - tile.positions.start) as usize;
    let mut jobs = Vec::with_capacity(starts.len() * len);
    for (c, chain) in tile.chains.clone().enumerate() {
        for (k, pos) in tile.positions.clone().enumerate() {
            let start = match k {
                0 => starts[c],
                _ => plan.chain_initial(chain),
            };
            jobs.push(PositionJob::new(plan, chain, pos, c * len + k, start));
        }
    }
    (jobs, len)
}

/// Cut N-sorted jobs into groups of at most `max` whose N `fits` the group's first.
pub fn group_by_n(
    jobs: &[PositionJob],
    max: usize,
    fits: impl Fn(u32, u32) -> bool,
) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < jobs.len() {
        let mut e = i + 1;
        while e < jobs.len() && e - i < max && fits(jobs[i].n, jobs[e].n) {
            e += 1;
        }
        out.push(i..e);
        i = e;
    }
    out
}

/// Run a tile chain by chain on rayon's threads: `chain(c, positions, start)` integrates one
/// chain's segment (the scalar engines).
pub fn par_chains(
    tile: &Tile,
    starts: &[State<f64>],
    chain: impl Fn(u64, std::ops::Range<u32>, State<f64>) -> Vec<PointRun> + Sync,
) -> Vec<PointRun> {
    use rayon::prelude::*;
    let chains: Vec<u64> = tile.chains.clone().collect();
    let runs: Vec<Vec<PointRun>> = chains
        .into_par_iter()
        .map(|c| {
            chain(
                c,
                tile.positions.clone(),
                starts[(c - tile.chains.start) as usize],
            )
        })
        .collect();
    runs.into_iter().flatten().collect()
}

/// Integrate positions `positions` of chain `chain` one point after another with
/// `point(params, start)`, the first from `start`, each next one from [`next_start`] of the
/// previous (the scalar engines' chain walk).
pub fn run_chain_with(
    plan: &Plan,
    chain: u64,
    positions: std::ops::Range<u32>,
    start: State<f64>,
    point: impl Fn(&Params, State<f64>) -> PointRun,
) -> Vec<PointRun> {
    let mut out: Vec<PointRun> = Vec::with_capacity((positions.end - positions.start) as usize);
    for pos in positions {
        let params = plan.run_params(plan.run_of(chain, pos));
        let start = match out.last() {
            Some(prev) => next_start(plan, chain, prev),
            None => start,
        };
        out.push(point(&params, start));
    }
    out
}

/// Where the point after `prev` along chain `chain` starts: `prev`'s final state under
/// continuation, the chain's initial state ([`Plan::chain_initial`]) when starting fresh or
/// when `prev` diverged (a diverged state cannot be continued).
pub fn next_start(plan: &Plan, chain: u64, prev: &PointRun) -> State<f64> {
    match plan.start {
        StartMode::Continuation | StartMode::Both if prev.diverged_at.is_none() => prev.final_state,
        _ => plan.chain_initial(chain),
    }
}
