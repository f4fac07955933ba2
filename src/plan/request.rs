//! What a caller asks for, and the plan's rules that turn it into a [`Plan`]
//! ([`Plan::resolve`]): the seed's Figure 3(a) sweep when nothing is varied nor omega fixed
//! (one point when `--set` fixes omega and nothing is varied), a parameter
//! either fixed or varied, and early exit by start mode (on for fresh starts, asked for
//! under continuation, never with `--lyapunov`). The command line only copies its flags in.

use super::axes::{parse_sets, Axis};
use super::errors::PlanError;
use super::layout::{Plan, StartMode};
use super::numerics::Numerics;
use super::points::PointSet;
use super::starts::Starts;
use crate::model::{State, DEFAULT_INITIAL, PARAM_NAMES};

/// The sweep of a plan that varies nothing and does not fix omega: the seed's Figure 3(a),
/// Omega 0.05..5 in 496 points with mu = 0 and K = 0.
pub const DEFAULT_SWEEP: &str = "omega=0.05:5:496";

/// A plan as asked for, before its rules.
#[derive(Debug, Clone)]
pub struct PlanRequest {
    /// Every `--axis`, parameter and initial-state axes in the order given.
    pub axes: Vec<Axis>,
    pub points: Option<PointSet>,
    /// `--set NAME=VALUE` texts.
    pub sets: Vec<String>,
    pub initial: State<f64>,
    pub start: StartMode,
    pub starts: Option<Starts>,
    /// Its `early_exit` is decided by [`Plan::resolve`] from `early_exit` below.
    pub numerics: Numerics,
    /// `Some(true)` asks for early exit (`--early-exit`), `Some(false)` refuses it
    /// (`--no-early-exit`), `None` takes the start mode's default.
    pub early_exit: Option<bool>,
}

impl Default for PlanRequest {
    fn default() -> Self {
        PlanRequest {
            axes: Vec::new(),
            points: None,
            sets: Vec::new(),
            initial: DEFAULT_INITIAL,
            start: StartMode::Fresh,
            starts: None,
            numerics: Numerics::default(),
            early_exit: None,
        }
    }
}

impl Plan {
    /// The validated plan `r` asks for, with the plan's rules applied.
    pub fn resolve(r: PlanRequest) -> Result<Plan, PlanError> {
        let (state_axes, mut axes): (Vec<Axis>, Vec<Axis>) =
            r.axes.into_iter().partition(Axis::is_state);
        let mut plan = Plan::new(Vec::new());
        plan.state_axes = state_axes;
        plan.points = r.points;
        let sets = parse_sets(&r.sets)?;
        let omega = crate::model::Params::index_of("omega").expect("a parameter");
        let one_point = sets.iter().any(|(i, _)| *i == omega);
        if axes.is_empty() && plan.state_axes.is_empty() && plan.points.is_none() && !one_point {
            axes.push(DEFAULT_SWEEP.parse()?);
            plan.params.mu = 0.0;
            plan.params.k = 0.0;
        }
        plan.axes = axes;
        for (text, (idx, v)) in r.sets.iter().zip(sets) {
            plan.check_fixed(text, idx)?;
            plan.params.set(idx, v);
        }
        plan.initial = r.initial;
        plan.start = r.start;
        plan.starts = r.starts;
        plan.numerics = r.numerics;
        if r.early_exit == Some(true) && r.numerics.lyapunov {
            return Err(PlanError::EarlyExitLyapunov);
        }
        plan.numerics.early_exit = match plan.start {
            StartMode::Fresh => r.early_exit != Some(false),
            StartMode::Continuation | StartMode::Both => r.early_exit == Some(true),
        } && !r.numerics.lyapunov;
        plan.validate()?;
        Ok(plan)
    }

    /// `--set` of parameter `idx` (`text`) may not name a parameter the plan varies.
    fn check_fixed(&self, text: &str, idx: usize) -> Result<(), PlanError> {
        let name = PARAM_NAMES[idx].to_string();
        if let Some(a) = self.axes.iter().find(|a| a.name == name) {
            return Err(PlanError::SetSwept {
                text: text.into(),
                name,
                axis: a.to_string(),
            });
        }
        if let Some(ps) = self
            .points
            .as_ref()
            .filter(|p| p.param_indices().contains(&idx))
        {
            let from = match ps.file.is_some() {
                true => "--points",
                false => "--range",
            };
            return Err(PlanError::SetListed {
                text: text.into(),
                name,
                from,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn axis(t: &str) -> Axis {
        t.parse().unwrap()
    }

    #[test]
    fn early_exit_follows_the_start_mode_and_never_runs_with_lyapunov() {
        let ask = |start, early_exit, lyapunov| {
            let mut r = PlanRequest {
                axes: vec![axis("k=0:5:4")],
                start,
                early_exit,
                ..PlanRequest::default()
            };
            r.numerics.lyapunov = lyapunov;
            Plan::resolve(r).map(|p| p.numerics.early_exit)
        };
        use StartMode::*;
        assert_eq!(ask(Fresh, None, false), Ok(true));
        assert_eq!(ask(Fresh, Some(false), false), Ok(false));
        assert_eq!(ask(Continuation, None, false), Ok(false));
        assert_eq!(ask(Both, Some(true), false), Ok(true));
        assert_eq!(ask(Fresh, None, true), Ok(false));
        assert_eq!(
            ask(Fresh, Some(true), true),
            Err(PlanError::EarlyExitLyapunov)
        );
    }

    #[test]
    fn nothing_varied_is_the_seeds_figure_3a_and_a_set_may_not_name_an_axis() {
        let p = Plan::resolve(PlanRequest::default()).unwrap();
        assert_eq!(p.axes, vec![axis(DEFAULT_SWEEP)]);
        assert_eq!((p.params.mu, p.params.k), (0.0, 0.0));
        let r = PlanRequest {
            axes: vec![axis("k=0:5:4")],
            sets: vec!["k=2".into()],
            ..PlanRequest::default()
        };
        assert!(matches!(Plan::resolve(r), Err(PlanError::SetSwept { .. })));
        let r = PlanRequest {
            sets: vec!["mu=0.3".into()],
            ..PlanRequest::default()
        };
        assert_eq!(Plan::resolve(r).unwrap().params.mu, 0.3);
    }

    #[test]
    fn fixing_omega_with_nothing_varied_is_one_point_at_the_seed_values() {
        let r = PlanRequest {
            sets: vec!["omega=0.75".into(), "k=0.5".into()],
            ..PlanRequest::default()
        };
        let p = Plan::resolve(r).unwrap();
        assert!(p.axes.is_empty());
        assert_eq!(p.n_points(), 1);
        assert_eq!((p.params.omega, p.params.mu, p.params.k), (0.75, 0.2, 0.5));
    }
}
