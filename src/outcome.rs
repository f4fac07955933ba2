//! What classification made of one tile's runs: each run's class, with `--floquet` its
//! multipliers, and a row per point (and direction) with, for multi-start plans, its starts
//! grouped into attractors ([`crate::attractor`]) and the attractors into families
//! ([`crate::family`]). The sinks write it; the scan keeps its codes and counts.

use rayon::prelude::*;

use crate::attractor::{identify, Identified, Member};
use crate::classify::{run_class, Class, ClassCounts};
use crate::engine::{Engine, MonodromyJob, PointRun};
use crate::floquet::{monodromy, Floquet};
use crate::plan::{Numerics, Plan, RunPoint, Tile};

/// What classification made of one tile's runs: a row per point (and direction), in
/// [`Plan::tile_groups`] order. The sinks write it; the scan keeps its codes and counts.
#[derive(Debug)]
pub struct TileOutcome<'a> {
    /// Each run's own class, in [`Plan::tile_runs`] order.
    pub classes: Vec<Class>,
    /// Each run's Floquet multipliers with `--floquet` (none unless periodic), in the same
    /// order; empty without it.
    pub floquet: Vec<Option<Floquet>>,
    pub rows: Vec<RowOutcome<'a>>,
}

/// One point's (and direction's) outcome: its starts' runs and, for multi-start plans,
/// the attractors they were grouped into.
#[derive(Debug)]
pub struct RowOutcome<'a> {
    pub rp: RunPoint,
    pub members: Vec<Member<'a>>,
    pub attractors: Option<Identified>,
}

impl RowOutcome<'_> {
    /// The exponent of the row's class: its run's, or its dominant attractor's.
    pub fn lyapunov(&self) -> Option<f64> {
        match &self.attractors {
            None => self.members[0].run.lyapunov,
            Some(id) => id.dominant().and_then(|a| a.lyapunov),
        }
    }

    /// The multipliers of the row's class: its run's, or its dominant attractor's.
    pub fn floquet(&self) -> Option<Floquet> {
        match &self.attractors {
            None => self.members[0].floquet,
            Some(id) => id.dominant().and_then(|a| a.floquet),
        }
    }

    /// The row's class: its one run's, or its dominant attractor's (diverged when none is).
    pub fn class(&self) -> Class {
        match &self.attractors {
            None => self.members[0].class,
            Some(id) => id.class(),
        }
    }
}

/// The monodromy jobs of a tile's runs ([`crate::floquet::job`]), each with its run's
/// offset.
fn tile_jobs(
    plan: &Plan,
    groups: &[(RunPoint, Vec<usize>)],
    runs: &[PointRun],
    classes: &[Class],
) -> Vec<(usize, MonodromyJob)> {
    let mut jobs = Vec::new();
    for (rp, offsets) in groups {
        let params = plan.point_params(rp.point);
        for &o in offsets {
            if let Some(j) = crate::floquet::job(&params, &runs[o], classes[o]) {
                jobs.push((o, j));
            }
        }
    }
    jobs
}

/// Every periodic run's multipliers, by run offset: from `engine`'s device where it computes
/// monodromies (the GPU engine, f32), else on all cores in f64 (each is 8 tangent directions
/// over p periods: a few percent of the run itself, `tests/floquet.rs`).
fn tile_floquet(
    engine: Option<&mut dyn Engine>,
    plan: &Plan,
    runs: usize,
    jobs: &[(usize, MonodromyJob)],
) -> anyhow::Result<Vec<Option<Floquet>>> {
    let max_step = plan.numerics.max_step;
    let flat: Vec<MonodromyJob> = jobs.iter().map(|(_, j)| *j).collect();
    let device = match engine {
        Some(e) => e.monodromies(max_step, &flat)?,
        None => None,
    };
    let host = || {
        flat.par_iter()
            .map(|j| monodromy(&j.params, max_step, &j.start, j.periods).map(|(m, _)| m))
            .collect::<Vec<_>>()
    };
    let ms = device.unwrap_or_else(host);
    let mut out = vec![None; runs];
    for ((o, _), m) in jobs.iter().zip(ms) {
        out[*o] = m.map(|m| Floquet::of(&m));
    }
    Ok(out)
}

impl<'a> TileOutcome<'a> {
    /// Classify `runs` (in [`Plan::tile_runs`] order of `tile`) and group each point's
    /// starts; with `--floquet` the multipliers computed on the host.
    pub fn of(plan: &Plan, tile: &Tile, runs: &'a [PointRun]) -> Self {
        Self::on(None, plan, tile, runs).expect("the host's multipliers do not fail")
    }

    /// [`TileOutcome::of`] with `--floquet`'s monodromies on `engine`'s device where it
    /// has one for them (the GPU engine's), else on the host.
    pub fn on(
        engine: Option<&mut dyn Engine>,
        plan: &Plan,
        tile: &Tile,
        runs: &'a [PointRun],
    ) -> anyhow::Result<Self> {
        let classes: Vec<Class> = runs.iter().map(|r| run_class(r, &plan.numerics)).collect();
        let groups = plan.tile_groups(tile);
        let floquet = match plan.numerics.floquet {
            true => {
                let jobs = tile_jobs(plan, &groups, runs, &classes);
                tile_floquet(engine, plan, runs.len(), &jobs)?
            }
            false => Vec::new(),
        };
        // Each point's attractors and families on all cores: a family's image is a short
        // integration per attractor (`family::assign`).
        let rows = groups
            .into_par_iter()
            .map(|(rp, offsets)| {
                let members = Member::of_point(&offsets, runs, (&classes, &floquet));
                let attractors = plan.multi_start().then(|| {
                    let mut id = identify(&members, &plan.numerics);
                    let params = plan.point_params(rp.point);
                    crate::family::assign(&params, &plan.numerics, &members, &mut id);
                    id
                });
                RowOutcome {
                    rp,
                    members,
                    attractors,
                }
            })
            .collect();
        Ok(TileOutcome {
            classes,
            floquet,
            rows,
        })
    }

    /// The rows' period codes, in row order.
    pub fn codes(&self) -> Vec<i32> {
        self.rows.iter().map(|r| r.class().code()).collect()
    }

    /// The rows' class counts; with `--lyapunov` the non-synchronous ones split by
    /// `numerics`' chaos threshold.
    pub fn counts(&self, numerics: &Numerics) -> ClassCounts {
        let mut c = ClassCounts {
            chaotic: numerics.lyapunov.then_some(0),
            ..Default::default()
        };
        for r in &self.rows {
            c.add_refined(r.class(), r.lyapunov(), numerics.chaos_threshold);
        }
        c
    }
}
