//! The plan itself and its layout: points, starts and directions numbered into runs, chains
//! and tiles (the module's overview, [`super`], says how).

use std::ops::Range;

use serde::{Deserialize, Serialize};

use super::axes::{check_initial, Axis};
use super::errors::{PlanError, MAX_AXES, MAX_POINTS};
use super::numerics::Numerics;
use super::points::PointSet;
use super::starts::Starts;
use crate::model::{Params, State, DEFAULT_INITIAL, PARAM_NAMES};

/// A unit of work: a block of chains and a segment of positions along them (the first axis).
/// Under fresh starts a chain is one point and the segment is `0..1`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Tile {
    pub chains: Range<u64>,
    pub positions: Range<u32>,
}

impl Tile {
    /// Runs of the tile (chains times positions).
    pub fn n_runs(&self) -> u64 {
        (self.chains.end - self.chains.start) * (self.positions.end - self.positions.start) as u64
    }
}

/// How each point's integration starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StartMode {
    /// Every point from the plan's initial state.
    Fresh,
    /// Along the first axis, each point from the previous point's final state.
    Continuation,
    /// Continuation forward along the first axis, then backward from the forward sweep's
    /// last state (hysteresis).
    Both,
}

impl StartMode {
    /// How outputs name it: `fresh`, `continuation`, `continuation both ways`.
    pub fn label(self) -> &'static str {
        match self {
            StartMode::Fresh => "fresh",
            StartMode::Continuation => "continuation",
            StartMode::Both => "continuation both ways",
        }
    }
}

/// Which start and direction of which point a run is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunPoint {
    pub point: u64,
    /// Start index within the point.
    pub start: u32,
    /// The backward sweep of `--continuation both`.
    pub backward: bool,
}

impl RunPoint {
    /// `forward` or `backward`, the `direction` column.
    pub fn direction(&self) -> &'static str {
        if self.backward {
            "backward"
        } else {
            "forward"
        }
    }
}

/// Everything needed to run a scan exactly again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// Fixed parameter values (an axis overrides its parameter).
    pub params: Params,
    /// Parameter axes (with the state axes, at most [`MAX_AXES`]); the first is the
    /// continuation axis.
    pub axes: Vec<Axis>,
    /// Initial-state axes (`xj0`): a grid of starts at every point.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub state_axes: Vec<Axis>,
    /// Initial state of every fresh point and of every chain's first point (the components
    /// that state axes and `--starts` do not set).
    pub initial: State<f64>,
    pub start: StartMode,
    /// `--starts N` Sobol starts per point.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub starts: Option<Starts>,
    /// A point list or sample instead of parameter axes: point `i` is its row `i`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub points: Option<PointSet>,
    pub numerics: Numerics,
}

impl Plan {
    /// A plan with the seed's parameters, default numerics and the given axes.
    pub fn new(axes: Vec<Axis>) -> Self {
        Plan {
            params: Params::SEED,
            axes,
            state_axes: Vec::new(),
            initial: DEFAULT_INITIAL,
            start: StartMode::Fresh,
            starts: None,
            points: None,
            numerics: Numerics::default(),
        }
    }

    /// Check everything a run depends on; the error names the field.
    pub fn validate(&self) -> Result<(), PlanError> {
        self.params.validate()?;
        // No axes and no points: one point, at `params`.
        if let Some(ps) = &self.points {
            self.validate_points(ps)?;
        }
        if self.start != StartMode::Fresh && self.axes.is_empty() {
            let first = self.state_axes.first().map_or("-", |a| a.name.as_str());
            return Err(PlanError::ContinuationAxis(first.into()));
        }
        if let Some(a) = self.axes.iter().find(|a| a.is_state()) {
            // State axes live in `state_axes`; here the name is not a parameter.
            return Err(PlanError::AxisName(a.name.clone()));
        }
        if self.axes.len() + self.state_axes.len() > MAX_AXES {
            return Err(PlanError::TooManyAxes(
                self.axes.len() + self.state_axes.len(),
            ));
        }
        for (i, a) in self.axes.iter().enumerate() {
            let idx = Params::index_of(&a.name)?;
            if self.axes[..i].iter().any(|b| b.name == a.name) {
                return Err(PlanError::DuplicateAxis(a.name.clone()));
            }
            if a.count == 0 {
                return Err(PlanError::AxisCount(a.name.clone()));
            }
            // Every validity constraint is an interval, so the extremes decide.
            let (lo, hi) = a.extent();
            for v in [lo, hi] {
                Params::check_value(PARAM_NAMES[idx], v).map_err(|source| {
                    PlanError::AxisParam {
                        name: a.name.clone(),
                        source,
                    }
                })?;
            }
        }
        super::starts::validate(&self.state_axes, self.starts.as_ref())?;
        let total: u128 =
            self.n_points() as u128 * self.n_starts() as u128 * self.directions() as u128;
        if total > MAX_POINTS as u128 {
            return Err(PlanError::TooLarge(total));
        }
        check_initial(&self.initial)?;
        self.numerics.validate()?;
        if self.numerics.refine > 0 && (self.multi_start() || self.axes.is_empty()) {
            return Err(PlanError::Numerics {
                field: "--refine",
                value: self.numerics.refine.to_string(),
                range: "0 for multi-start plans and point lists (a bisection follows one run \
                        between grid neighbours)",
            });
        }
        self.numerics.check_steps(self.omega_min())
    }

    /// A point list or sample goes with no parameter axes, fresh starts, and initial-state
    /// columns only without other starts.
    fn validate_points(&self, ps: &PointSet) -> Result<(), PlanError> {
        let field = if ps.file.is_some() {
            "--points"
        } else {
            "--sample"
        };
        if let Some(a) = self.axes.first() {
            return Err(PlanError::Points(format!(
                "{field} gives the points: --axis {a} cannot be added (initial-state axes can)"
            )));
        }
        if self.start != StartMode::Fresh {
            return Err(PlanError::Points(format!(
                "{field}: points are not a sweep, so --continuation does not apply"
            )));
        }
        if ps.has_states() && self.multi_start() {
            return Err(PlanError::Points(format!(
                "{field}: initial-state columns give each point its start; drop the state axes and --starts, or those columns"
            )));
        }
        ps.validate()
    }

    /// The smallest forcing frequency of the plan (an axis's ends, a point list's smallest,
    /// or the fixed value).
    pub fn omega_min(&self) -> f64 {
        if let Some(ps) = &self.points {
            if let Some(c) = ps.names.iter().position(|n| n == "omega") {
                return ps.rows.iter().map(|r| r[c]).fold(f64::INFINITY, f64::min);
            }
        }
        match self.axes.iter().find(|a| a.name == "omega") {
            Some(a) => a.extent().0,
            None => self.params.omega,
        }
    }

    /// Number of grid points (parameter points; 1 without parameter axes).
    pub fn n_points(&self) -> u64 {
        if let Some(ps) = &self.points {
            return ps.rows.len() as u64;
        }
        self.axes.iter().map(|a| a.count as u64).product()
    }

    /// `summary.csv` rows of tile `t`: its points times directions.
    pub fn tile_rows(&self, t: &Tile) -> u64 {
        t.n_runs() / self.n_starts()
    }

    /// Grid coordinates of a point (unused axes are 0).
    pub fn coords(&self, index: u64) -> [u32; MAX_AXES] {
        let mut c = [0u32; MAX_AXES];
        let mut rest = index;
        for (k, a) in self.axes.iter().enumerate() {
            c[k] = (rest % a.count as u64) as u32;
            rest /= a.count as u64;
        }
        c
    }

    /// The parameters of one point.
    pub fn point_params(&self, index: u64) -> Params {
        if let Some(ps) = &self.points {
            return ps.params(index, &self.params);
        }
        let c = self.coords(index);
        let mut p = self.params;
        for (k, a) in self.axes.iter().enumerate() {
            p.set(a.param_index(), a.value(c[k]));
        }
        p
    }

    /// Starts per point: the state grid's cells times `--starts` (1 without either).
    pub fn n_starts(&self) -> u64 {
        let grid: u64 = self.state_axes.iter().map(|a| a.count as u64).product();
        grid * self.starts.as_ref().map_or(1, |s| s.count as u64)
    }

    /// Does every point run from several starts (state axes or `--starts`)? Then the outputs
    /// group them into attractors.
    pub fn multi_start(&self) -> bool {
        !self.state_axes.is_empty() || self.starts.is_some()
    }

    /// Sweep directions: 2 for `--continuation both`, else 1.
    pub fn directions(&self) -> u32 {
        if self.start == StartMode::Both {
            2
        } else {
            1
        }
    }

    /// Points along the first axis (1 without axes).
    fn first_len(&self) -> u64 {
        self.axes.first().map_or(1, |a| a.count as u64)
    }

    /// Positions per chain: 1 when starting fresh, the first axis's count under continuation,
    /// twice that for `both`.
    pub fn chain_len(&self) -> u64 {
        match self.start {
            StartMode::Continuation => self.first_len(),
            StartMode::Both => 2 * self.first_len(),
            StartMode::Fresh => 1,
        }
    }

    /// Grid chains (chains of the first start): points when starting fresh.
    pub fn n_grid_chains(&self) -> u64 {
        match self.start {
            StartMode::Fresh => self.n_points(),
            _ => self.n_points() / self.first_len(),
        }
    }

    /// Number of chains: grid chains times starts.
    pub fn n_chains(&self) -> u64 {
        self.n_grid_chains() * self.n_starts()
    }

    /// Number of runs (points times starts times directions).
    pub fn n_runs(&self) -> u64 {
        self.n_chains() * self.chain_len()
    }

    /// Rows of `summary.csv`: points times directions.
    pub fn n_rows(&self) -> u64 {
        self.n_points() * self.directions() as u64
    }

    /// Chains (run index ranges integrated in order, state carried) within a range of runs
    /// that starts and ends on chain boundaries.
    pub fn chains(&self, runs: Range<u64>) -> impl Iterator<Item = Range<u64>> + '_ {
        let len = self.chain_len();
        assert!(
            runs.start.is_multiple_of(len)
                && (runs.end.is_multiple_of(len) || runs.end == self.n_runs()),
            "run range {runs:?} is not aligned to chains of {len}"
        );
        (runs.start / len..runs.end.div_ceil(len)).map(move |c| c * len..(c + 1) * len)
    }

    /// Run index of position `pos` along chain `chain`.
    pub fn run_of(&self, chain: u64, pos: u32) -> u64 {
        chain * self.chain_len() + pos as u64
    }

    /// The point, start and direction of run `run`.
    pub fn run_point(&self, run: u64) -> RunPoint {
        let len = self.chain_len();
        let (chain, pos) = (run / len, run % len);
        let s = self.n_starts();
        let (g, start) = (chain / s, (chain % s) as u32);
        let n0 = self.first_len();
        let backward = self.start == StartMode::Both && pos >= n0;
        let i0 = if backward { 2 * n0 - 1 - pos } else { pos };
        let point = match self.start {
            StartMode::Fresh => g,
            _ => g * n0 + i0,
        };
        RunPoint {
            point,
            start,
            backward,
        }
    }

    /// The parameters of run `run`.
    pub fn run_params(&self, run: u64) -> Params {
        self.point_params(self.run_point(run).point)
    }

    /// Start state `start` of a point: state grid cell `start % G`, Sobol sample
    /// `start / G`, the rest from `initial`.
    pub fn start_state(&self, start: u32) -> State<f64> {
        let mut s = self.initial;
        let mut rest = start as u64;
        for a in &self.state_axes {
            let i = (rest % a.count as u64) as u32;
            rest /= a.count as u64;
            let c = crate::model::state_axis_index(&a.name).expect("validated state axis");
            s[c] = a.value(i);
        }
        match &self.starts {
            Some(st) => st.state(&s, rest as u32),
            None => s,
        }
    }

    /// The state chain `chain` starts from (and restarts from after a divergence).
    pub fn chain_initial(&self, chain: u64) -> State<f64> {
        if let Some(ps) = self.points.as_ref().filter(|p| p.has_states()) {
            return ps.initial(chain, &self.initial); // one start a point: chain = point
        }
        if !self.multi_start() {
            return self.initial;
        }
        self.start_state((chain % self.n_starts()) as u32)
    }

    /// The tile covering whole chains `chains` (all positions).
    pub fn whole_chains(&self, chains: Range<u64>) -> Tile {
        Tile {
            chains,
            positions: 0..self.chain_len() as u32,
        }
    }

    /// A tile's runs, chain by chain, positions in order (the order engines return them).
    pub fn tile_runs<'a>(&'a self, t: &'a Tile) -> impl Iterator<Item = u64> + 'a {
        t.chains
            .clone()
            .flat_map(move |c| t.positions.clone().map(move |p| self.run_of(c, p)))
    }

    /// A tile's row groups: for each point (and direction) of the tile, the offsets of its
    /// starts' runs in [`Plan::tile_runs`] order. Tiles hold whole S-chain blocks.
    pub fn tile_groups(&self, t: &Tile) -> Vec<(RunPoint, Vec<usize>)> {
        let s = self.n_starts() as usize;
        let seg = (t.positions.end - t.positions.start) as usize;
        let n = (t.chains.end - t.chains.start) as usize;
        debug_assert!(
            n.is_multiple_of(s),
            "tile {t:?} is not aligned to {s} starts"
        );
        let mut out = Vec::with_capacity(n / s * seg);
        for b in 0..n / s {
            for k in 0..seg {
                let offsets: Vec<usize> = (0..s).map(|j| (b * s + j) * seg + k).collect();
                let first = self.run_of(
                    t.chains.start + (b * s) as u64,
                    t.positions.start + k as u32,
                );
                out.push((self.run_point(first), offsets));
            }
        }
        out
    }

    /// The parameters the plan varies: its parameter axes, or a point list's columns.
    pub fn varied_params(&self) -> Vec<String> {
        match &self.points {
            Some(ps) => ps
                .param_indices()
                .iter()
                .map(|&i| PARAM_NAMES[i].to_string())
                .collect(),
            None => self.axes.iter().map(|a| a.name.clone()).collect(),
        }
    }

    /// The parameter columns of `summary.csv`: `omega, mu, k` always, then any other axis
    /// parameters in [`PARAM_NAMES`] order.
    pub fn summary_params(&self) -> Vec<usize> {
        let mut cols = vec![0, 1, 2];
        let listed = self
            .points
            .as_ref()
            .map(|p| p.param_indices())
            .unwrap_or_default();
        for (i, n) in PARAM_NAMES.iter().enumerate().skip(3) {
            if self.axes.iter().any(|a| a.name == *n) || listed.contains(&i) {
                cols.push(i);
            }
        }
        cols
    }
}
