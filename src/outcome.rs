//! What classification made of one tile's runs: each run's class, with `--floquet` its
//! multipliers, and a row per point (and direction) with, for multi-start plans, its starts
//! grouped into attractors ([`crate::attractor`]) and the attractors into families
//! ([`crate::family`]). The sinks write it; the scan keeps its codes and counts.

use rayon::prelude::*;

use crate::attractor::{identify, Identified, Member};
use crate::classify::{run_class, Class, ClassCounts};
use crate::engine::PointRun;
use crate::floquet::Floquet;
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

/// Every periodic run's multipliers, by run offset, on all cores (each is 8 tangent
/// directions over p periods: a few percent of the run itself, `tests/floquet.rs`).
fn tile_floquet(
    plan: &Plan,
    groups: &[(RunPoint, Vec<usize>)],
    runs: &[PointRun],
    classes: &[Class],
) -> Vec<Option<Floquet>> {
    let mut point_of = vec![0u64; runs.len()];
    for (rp, offsets) in groups {
        for &o in offsets {
            point_of[o] = rp.point;
        }
    }
    (0..runs.len())
        .into_par_iter()
        .map(|o| {
            let params = plan.point_params(point_of[o]);
            Floquet::of_run(&params, &plan.numerics, &runs[o], classes[o])
        })
        .collect()
}

impl<'a> TileOutcome<'a> {
    /// Classify `runs` (in [`Plan::tile_runs`] order of `tile`) and group each point's starts.
    pub fn of(plan: &Plan, tile: &Tile, runs: &'a [PointRun]) -> Self {
        let classes: Vec<Class> = runs.iter().map(|r| run_class(r, &plan.numerics)).collect();
        let groups = plan.tile_groups(tile);
        let floquet = match plan.numerics.floquet {
            true => tile_floquet(plan, &groups, runs, &classes),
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
        TileOutcome {
            classes,
            floquet,
            rows,
        }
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
