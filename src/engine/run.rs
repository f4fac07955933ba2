//! The one point driver: every CPU path (the scalar and SIMD RK4 engines, the rk45
//! reference, the tangent runs and `inspect`) runs a point's `transient` periods unrecorded,
//! then `record` periods whose end states are its Poincaré section hits, through
//! [`drive`]. The GPU kernel is the same loop in WGSL (`shaders/rk4.wgsl`).
//!
//! The driver owns the loop and the bookkeeping (hits, divergence, final state); a
//! [`PeriodStepper`] owns the arithmetic of one forcing period for one or more lanes, with a
//! hook for Benettin's renormalisation at period ends ([`PeriodStepper::end_period`]), and a
//! [`StepObserver`] sees every step of the recorded periods (`inspect`'s time series).

use crate::integrate::rk4::steps_per_period;
use crate::model::{State, DIM};
use crate::plan::{Numerics, Plan};

/// The raw result of integrating one point: what every engine hands back.
#[derive(Debug, Clone, PartialEq)]
pub struct PointRun {
    /// Recorded section hits, in period order (fewer than `record` if the point diverged).
    /// Stored as f64 whatever the engine's precision; f32 engines' values convert exactly.
    pub hits: Vec<State<f64>>,
    /// Set when the point diverged; the period (counted from the start, 0-based) in which
    /// it happened.
    pub diverged_at: Option<u32>,
    /// State at the end of the integration (the last good state if diverged); what a
    /// continuation chain carries to its next point.
    pub final_state: State<f64>,
    /// Largest Lyapunov exponent (1/tau) over the recorded periods, when asked for.
    pub lyapunov: Option<f64>,
}

impl PointRun {
    /// A run with no hits yet, room for `record`.
    pub fn empty(record: u32) -> Self {
        PointRun {
            hits: Vec::with_capacity(record as usize),
            diverged_at: None,
            final_state: [0.0; DIM],
            lyapunov: None,
        }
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

/// One forcing period of arithmetic for [`PeriodStepper::lanes`] points.
pub trait PeriodStepper {
    /// Points this stepper carries.
    fn lanes(&self) -> usize;
    /// Advance every live lane by one forcing period. A lane that diverges stops at that step
    /// and gets `alive[lane] = false`; the others are unaffected.
    fn advance<O: StepObserver>(&mut self, alive: &mut [bool], observer: &mut O);
    /// A lane's current state.
    fn state(&self, lane: usize) -> State<f64>;
    /// Called after each period in which some lane is still live; `recorded` says whether the
    /// period's hits are recorded. Benettin's renormalisation goes here.
    #[inline(always)]
    fn end_period(&mut self, _recorded: bool) {}
    /// A lane's largest Lyapunov exponent at the end of the run, for tangent steppers.
    fn exponent(&self, _lane: usize) -> Option<f64> {
        None
    }
}

/// Run `transient + record` periods of every lane of `stepper` and return one run per lane.
/// A diverged lane's run ends at the period it diverged in, with the state that period
/// started from as its final state (a diverged state cannot be continued).
#[inline(always)]
pub fn drive<S: PeriodStepper>(numerics: &Numerics, stepper: &mut S) -> Vec<PointRun> {
    drive_observed(numerics, stepper, &mut NoObserver)
}

/// [`drive`] with an observer of every step of the recorded periods.
#[inline(always)]
pub fn drive_observed<S: PeriodStepper, O: StepObserver>(
    numerics: &Numerics,
    stepper: &mut S,
    observer: &mut O,
) -> Vec<PointRun> {
    let lanes = stepper.lanes();
    let mut runs: Vec<PointRun> = (0..lanes)
        .map(|_| PointRun::empty(numerics.record))
        .collect();
    let mut alive = vec![true; lanes];
    let mut before = vec![[0.0; DIM]; lanes];
    let mut live = lanes;
    for period in 0..numerics.transient + numerics.record {
        if live == 0 {
            break;
        }
        let recorded = period >= numerics.transient;
        for (lane, b) in before.iter_mut().enumerate() {
            if alive[lane] {
                *b = stepper.state(lane);
                if recorded {
                    observer.period_start(lane, b);
                }
            }
        }
        let was = alive.clone();
        if recorded {
            stepper.advance(&mut alive, observer);
        } else {
            stepper.advance(&mut alive, &mut NoObserver);
        }
        for lane in 0..lanes {
            if was[lane] && !alive[lane] {
                live -= 1;
                runs[lane].diverged_at = Some(period);
                runs[lane].final_state = before[lane];
            }
        }
        if live > 0 {
            stepper.end_period(recorded);
        }
        if recorded {
            for (lane, run) in runs.iter_mut().enumerate() {
                if alive[lane] {
                    run.hits.push(stepper.state(lane));
                }
            }
        }
    }
    for (lane, run) in runs.iter_mut().enumerate() {
        if alive[lane] {
            run.final_state = stepper.state(lane);
            run.lyapunov = stepper.exponent(lane);
        }
    }
    runs
}

/// Drive a single point (the scalar steppers) and return its run.
pub fn drive_one<S: PeriodStepper>(numerics: &Numerics, stepper: &mut S) -> PointRun {
    drive(numerics, stepper).pop().expect("one lane")
}

/// Fixed-step RK4 lane-steps of point `index`'s run: its completed periods times N (for rk45,
/// the fixed-step equivalent).
pub fn lane_steps(plan: &Plan, index: u64, run: &PointRun) -> u64 {
    let params = plan.point_params(index);
    let n = steps_per_period(params.period(), plan.numerics.max_step);
    let periods = match run.diverged_at {
        Some(p) => p as u64,
        None => (plan.numerics.transient + plan.numerics.record) as u64,
    };
    periods * n as u64
}
