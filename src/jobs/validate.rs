//! `rotorsweep validate`: an engine against the `rk45` reference on the same points.
//!
//! The plan is thinned to at most `--sample` points (each axis keeps its ends, with fewer
//! values in between) and run on both engines from fresh starts. Reported: the fraction of
//! points with the same period class, and for points both engines call period-p the
//! distance between their cycles: for each of the engine's last p hits the nearest of the
//! reference's last p hits (max-norm on positions), the largest of those. Comparing cycles,
//! not hit sequences, makes the figure independent of which point of a period-p orbit each
//! engine's recording happens to start on.
//!
//! This system has coexisting attractors, and which one a fresh start reaches can hinge on
//! rounding during a chaotic transient, so f32 and f64 runs may legitimately end on different
//! orbits. Every mismatch (class or distance) is therefore re-checked: the reference is
//! started from the engine's own final state. If the reference then stays on the engine's
//! orbit (same class, cycles within `--max-distance`), the engine found a true attractor of
//! the f64 system and the mismatch is counted as `coexisting`, not as an error. Raw figures
//! are always printed too.

use crate::classify::{run_class, Class};
use crate::engine::{rk45::Rk45Engine, Engine, EngineInfo, PointRun};
use crate::plan::{Plan, StartMode};
use crate::section::cycle_distance;

/// The outcome of comparing two engines' runs of the same plan.
#[derive(Debug, Clone, Default)]
pub struct Comparison {
    pub points: u64,
    /// Points with the same class.
    pub agree: u64,
    /// Cycle distances of the points both call periodic with the same period.
    pub distances: Vec<f64>,
    /// (point, engine class, reference class) where they differ.
    pub disagreements: Vec<(u64, Class, Class)>,
}

impl Comparison {
    pub fn agreement(&self) -> f64 {
        if self.points == 0 {
            1.0
        } else {
            self.agree as f64 / self.points as f64
        }
    }

    fn sorted(&self) -> Vec<f64> {
        let mut d = self.distances.clone();
        d.sort_by(f64::total_cmp);
        d
    }

    pub fn max_distance(&self) -> f64 {
        self.sorted().last().copied().unwrap_or(0.0)
    }

    pub fn median_distance(&self) -> f64 {
        let d = self.sorted();
        if d.is_empty() {
            0.0
        } else {
            d[d.len() / 2]
        }
    }

    pub fn outliers(&self, max_distance: f64) -> u64 {
        self.distances.iter().filter(|&&d| d > max_distance).count() as u64
    }

    /// Counts of distances in decades: <=1e-6, <=1e-5, <=1e-4, <=1e-2, >1e-2.
    pub fn histogram(&self) -> [u64; 5] {
        let mut h = [0; 5];
        for &d in &self.distances {
            let k = match d {
                d if d <= 1e-6 => 0,
                d if d <= 1e-5 => 1,
                d if d <= 1e-4 => 2,
                d if d <= 1e-2 => 3,
                _ => 4,
            };
            h[k] += 1;
        }
        h
    }
}

/// Mismatched points of a comparison: class disagreements and distance outliers.
pub fn mismatches(
    plan: &Plan,
    first: u64,
    runs: &[PointRun],
    reference: &[PointRun],
    max_distance: f64,
) -> Vec<u64> {
    runs.iter()
        .zip(reference)
        .enumerate()
        .filter(|(_, (a, r))| {
            let (ca, cr) = (run_class(a, &plan.numerics), run_class(r, &plan.numerics));
            match (ca, cr) {
                (Class::Periodic(p), Class::Periodic(q)) if p == q => {
                    cycle_distance(&a.hits, &r.hits, p as usize) > max_distance
                }
                _ => ca != cr,
            }
        })
        .map(|(k, _)| first + k as u64)
        .collect()
}

/// Does the f64 reference, started from the engine's final state, stay on the engine's orbit?
/// True when it gives the engine's class and (for periodic points) cycles within
/// `max_distance`. Diverged engine runs are never confirmed this way.
pub fn confirmed_by_reference(plan: &Plan, index: u64, run: &PointRun, max_distance: f64) -> bool {
    let class = run_class(run, &plan.numerics);
    if class == Class::Diverged {
        return false;
    }
    let mut p = plan.clone();
    // Long enough for the f32-to-f64 offset (~1e-6) to decay on a stable orbit.
    p.numerics.transient = 200;
    let params = plan.point_params(index);
    let (r, _) =
        crate::engine::rk45::run_point_rk45(&p, &params, run.final_state, &Default::default());
    let rc = run_class(&r, &p.numerics);
    match (class, rc) {
        (Class::Periodic(a), Class::Periodic(b)) if a == b => {
            cycle_distance(&run.hits, &r.hits, a as usize) <= max_distance
        }
        _ => class == rc,
    }
}

/// Compare runs of the same points (`first` is the index of the first).
pub fn compare(plan: &Plan, first: u64, runs: &[PointRun], reference: &[PointRun]) -> Comparison {
    let mut c = Comparison::default();
    for (k, (a, r)) in runs.iter().zip(reference).enumerate() {
        let (ca, cr) = (run_class(a, &plan.numerics), run_class(r, &plan.numerics));
        c.points += 1;
        if ca == cr {
            c.agree += 1;
            if let Class::Periodic(p) = ca {
                c.distances
                    .push(cycle_distance(&a.hits, &r.hits, p as usize));
            }
        } else {
            c.disagreements.push((first + k as u64, ca, cr));
        }
    }
    c
}

/// A plan of at most `sample` points spanning the same ranges, started fresh from the
/// plan's initial state (one start a point).
pub fn thin_plan(plan: &Plan, sample: u64) -> Plan {
    let mut p = plan.clone();
    p.start = StartMode::Fresh;
    p.starts = None;
    p.state_axes.clear();
    let total = plan.n_points() as f64;
    if total > sample as f64 {
        let f = (sample as f64 / total).powf(1.0 / plan.axes.len() as f64);
        p.axes = plan
            .axes
            .iter()
            .map(|a| a.subsample(((a.count as f64 * f).floor() as u32).clamp(1, a.count)))
            .collect();
    }
    p
}

/// The thresholds a validation must meet (`validate`'s flags).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thresholds {
    /// Points sampled evenly from the plan (all when the plan is smaller).
    pub sample: u64,
    /// Least fraction of points whose period class must agree.
    pub min_agreement: f64,
    /// Largest cycle distance at points both call period-p.
    pub max_distance: f64,
    /// Points allowed above `max_distance`; `None`: 2% of the periodic points.
    pub allowed_outliers: Option<u64>,
}

impl Thresholds {
    /// Each bound is a number in its range: `--compare` >= 1, `--min-agreement` in 0 ..= 1,
    /// `--max-distance` finite and >= 0 (a NaN bound would pass everything).
    pub fn check(&self) -> Result<(), crate::InputError> {
        let bad = |m: String| Err(crate::InputError::new(m));
        if self.sample == 0 {
            return bad("--compare = 0: allowed >= 1 points".into());
        }
        if !(0.0..=1.0).contains(&self.min_agreement) {
            return bad(format!(
                "--min-agreement = {}: allowed 0 ..= 1",
                self.min_agreement
            ));
        }
        if !(self.max_distance.is_finite() && self.max_distance >= 0.0) {
            return bad(format!(
                "--max-distance = {}: allowed a finite number >= 0",
                self.max_distance
            ));
        }
        Ok(())
    }
}

/// What a validation found; [`std::fmt::Display`] is the report `validate` prints.
#[derive(Debug, Clone)]
pub struct Report {
    pub engine: EngineInfo,
    /// The thinned plan both engines ran.
    pub plan: Plan,
    pub thresholds: Thresholds,
    pub comparison: Comparison,
    pub engine_s: f64,
    pub reference_s: f64,
    /// Points above `max_distance`, and how many are allowed.
    pub outliers: u64,
    pub allowed: u64,
    /// Mismatched points (class or distance).
    pub mismatches: Vec<u64>,
    /// Mismatches the reference does not confirm as coexisting attractors.
    pub unconfirmed: Vec<u64>,
}

impl Report {
    /// Did the engine meet every threshold?
    pub fn passed(&self) -> bool {
        self.comparison.agreement() >= self.thresholds.min_agreement
            && self.outliers <= self.allowed
            && self.unconfirmed.len() as u64 <= self.allowed
    }
}

/// Validate `engine` against the rk45 reference on `plan` thinned to `t.sample` points,
/// started fresh. The caller checks `t` and says what it ignores (continuation).
pub fn validate(plan: &Plan, engine: &mut dyn Engine, t: Thresholds) -> anyhow::Result<Report> {
    let thin = thin_plan(plan, t.sample.max(1));
    let n = thin.n_points();
    let t0 = std::time::Instant::now();
    let runs = engine.run(&thin, 0..n)?;
    let engine_s = t0.elapsed().as_secs_f64();
    let t1 = std::time::Instant::now();
    let reference = Rk45Engine::default().run(&thin, 0..n)?;
    let reference_s = t1.elapsed().as_secs_f64();
    let comparison = compare(&thin, 0, &runs, &reference);
    let allowed = t
        .allowed_outliers
        .unwrap_or(((comparison.distances.len() as f64) * 0.02).ceil() as u64);
    let outliers = comparison.outliers(t.max_distance);
    let bad = mismatches(&thin, 0, &runs, &reference, t.max_distance);
    let unconfirmed: Vec<u64> = {
        use rayon::prelude::*;
        bad.par_iter()
            .copied()
            .filter(|&i| !confirmed_by_reference(&thin, i, &runs[i as usize], t.max_distance))
            .collect()
    };
    Ok(Report {
        engine: engine.info(),
        plan: thin,
        thresholds: t,
        comparison,
        engine_s,
        reference_s,
        outliers,
        allowed,
        mismatches: bad,
        unconfirmed,
    })
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (c, t, info) = (&self.comparison, &self.thresholds, &self.engine);
        let h = c.histogram();
        writeln!(
            f,
            "engine:            {} ({}{})",
            info.name,
            info.precision,
            info.adapter
                .as_ref()
                .map(|s| format!(", {s}"))
                .unwrap_or_default()
        )?;
        writeln!(
            f,
            "points:            {} (engine {:.2} s, rk45 {:.2} s)",
            self.plan.n_points(),
            self.engine_s,
            self.reference_s
        )?;
        writeln!(
            f,
            "class agreement:   {}/{} = {:.4} (min {})",
            c.agree,
            c.points,
            c.agreement(),
            t.min_agreement
        )?;
        writeln!(f, "periodic compared: {}", c.distances.len())?;
        writeln!(
            f,
            "cycle distance:    median {:.3e}, max {:.3e}",
            c.median_distance(),
            c.max_distance()
        )?;
        writeln!(
            f,
            "distance counts:   <=1e-6 {}, <=1e-5 {}, <=1e-4 {}, <=1e-2 {}, >1e-2 {}",
            h[0], h[1], h[2], h[3], h[4]
        )?;
        writeln!(
            f,
            "above {:.1e}:      {} (allowed {})",
            t.max_distance, self.outliers, self.allowed
        )?;
        let n = self.mismatches.len();
        writeln!(
            f,
            "mismatches:        {n} = {} of another class + {} with cycles over {:.1e} apart; {} \
             coexisting (rk45 from the engine's final state stays on the engine's orbit), {} \
             unconfirmed (allowed {})",
            c.disagreements.len(),
            self.outliers,
            t.max_distance,
            n - self.unconfirmed.len(),
            self.unconfirmed.len(),
            self.allowed
        )?;
        let at = |i: u64| {
            let p = self.plan.point_params(i);
            format!("point {i} (omega {}, mu {}, k {})", p.omega, p.mu, p.k)
        };
        for (i, ca, cr) in c.disagreements.iter().take(20) {
            writeln!(f, "  class differs at {}: engine {ca}, rk45 {cr}", at(*i))?;
        }
        let far = self
            .mismatches
            .iter()
            .filter(|i| !c.disagreements.iter().any(|(j, ..)| j == *i));
        for i in far.take(20) {
            writeln!(f, "  cycles apart at {}", at(*i))?;
        }
        for i in &self.unconfirmed {
            writeln!(f, "  unconfirmed: point {i}")?;
        }
        Ok(())
    }
}
