//! Attractors of one point: its starts' runs grouped by where they ended up.
//!
//! Each run is first classified on its own ([`crate::classify`]). Runs of the same class are
//! then matched against the attractors found so far:
//!
//! - **periodic** (period p): the same attractor when the last p hits of both runs agree
//!   within [`CYCLE_TOL_FACTOR`] x `--tol` (max norm of the positions) under some cyclic
//!   shift of one of them: the cycle is the attractor, the phase it was sampled at is not.
//!   Why more than `--tol`: the period test bounds how much a run's hits still change per
//!   period, not how far they are from the limit cycle; near a bifurcation the contraction
//!   per period is close to 1 and two runs approaching one cycle from different sides were
//!   measured 1e-4..2e-4 apart at the default tolerance (K = 3.8 of the seed's sweep), while
//!   the distinct cycles found (the four symmetric P4 cycles at K = 3.6) are 5e-2 apart;
//! - **non-synchronous** (quasi-periodic or chaotic): a cloud of section hits. Two clouds are
//!   the same attractor when their bounding boxes (min and max of `xd, yd, xj, yj`) agree to
//!   [`BOX_TOL`] of the larger cloud's largest extent, and their occupancy of an
//!   [`OCC`] x [`OCC`] grid over the `(xj, yj)` box overlaps by at least [`OCC_OVERLAP`] (of
//!   the smaller occupied set); or when the smaller cloud is a partial sample of the larger:
//!   its box inside the larger's (with the same slack) and at least [`CONTAINED`] of its hits
//!   on cells the larger occupies (an intermittent chaotic attractor visits parts of itself
//!   for longer than `--record` periods). This is Attractors.jl's featurizing approach
//!   (`AttractorsViaFeaturizing`: a feature vector per trajectory, then grouping) with
//!   features chosen so that clouds sampled with a finite `--record` of the same attractor
//!   match: the box converges from inside as hits accumulate, so a relative tolerance on it
//!   is robust, and the occupancy grid separates clouds with similar boxes but different
//!   shapes (a torus section's closed curve against a filled chaotic band). Recurrence
//!   matching on a fine grid (`AttractorsViaRecurrences`) would need the whole trajectory
//!   per start on the GPU, which is what this tool avoids reading back;
//! - **diverged** runs are one outcome of their own (attractor id -1), not an attractor.
//!
//! Runs are matched in a canonical order of their features (period, then the position of the
//! cycle's lowest `xj` hit; for clouds the largest first, then the box's centre), not in start
//! order, so the result
//! does not depend on how the starts are numbered. Attractors are numbered by basin fraction,
//! largest first (ties in feature order).

use crate::classify::Class;
use crate::engine::metrics::Metrics;
use crate::engine::PointRun;
use crate::floquet::Floquet;
use crate::model::State;
use crate::plan::Numerics;
use crate::section::position_distance;

/// Cycles match within this many `--tol` (see the module's rules).
pub const CYCLE_TOL_FACTOR: f64 = 10.0;
/// Relative tolerance on a cloud's bounding box (fraction of the larger cloud's largest
/// extent).
pub const BOX_TOL: f64 = 0.2;
/// Cells per side of a cloud's occupancy grid.
pub const OCC: usize = 8;
/// Least overlap of two clouds' occupied cells (fraction of the smaller set).
pub const OCC_OVERLAP: f64 = 0.5;
/// Least fraction of a smaller cloud's hits on cells a larger cloud occupies for the smaller
/// to be a partial sample of the larger.
pub const CONTAINED: f64 = 0.9;

/// One start's run at a point.
#[derive(Debug, Clone, Copy)]
pub struct Member<'a> {
    pub start: u32,
    pub run: &'a PointRun,
    pub class: Class,
    /// Its Floquet multipliers, with `--floquet` and a periodic class.
    pub floquet: Option<Floquet>,
}

impl<'a> Member<'a> {
    /// The members of one point: the runs at `offsets` (start `s` at `offsets[s]`), with
    /// `floquet` by run (empty without `--floquet`).
    pub fn of_point(
        offsets: &[usize],
        runs: &'a [PointRun],
        (classes, floquet): (&[Class], &[Option<Floquet>]),
    ) -> Vec<Self> {
        offsets
            .iter()
            .enumerate()
            .map(|(s, &o)| Member {
                start: s as u32,
                run: &runs[o],
                class: classes[o],
                floquet: floquet.get(o).copied().flatten(),
            })
            .collect()
    }
}

/// One attractor (or the diverged outcome) of a point.
#[derive(Debug, Clone, PartialEq)]
pub struct Attractor {
    pub class: Class,
    /// Starts that reached it.
    pub starts: u32,
    /// `starts` over the point's starts, and its binomial standard error.
    pub fraction: f64,
    pub fraction_stderr: f64,
    /// The lowest start index that reached it, and that run's final state.
    pub rep_start: u32,
    pub final_state: State<f64>,
    /// A section point of it (the cycle's lowest-`xj` hit; a cloud's last hit); none when
    /// diverged.
    pub section: Option<[f64; 4]>,
    /// Mean largest Lyapunov exponent of its runs, with `--lyapunov`.
    pub lyapunov: Option<f64>,
    /// The orbit metrics of its representative run (`rep_start`'s); none when diverged.
    pub metrics: Option<Metrics>,
    /// The Floquet multipliers of its representative run, with `--floquet`; none unless
    /// periodic.
    pub floquet: Option<Floquet>,
    /// Its family ([`crate::family`]): the attractors that are images of one another under
    /// the model's symmetries share one, numbered from 0 by summed basin fraction. None
    /// when diverged, or before [`crate::family::assign`].
    pub family: Option<u32>,
}

/// A point's attractors and which one each start reached.
#[derive(Debug, Clone, PartialEq)]
pub struct Identified {
    /// Non-diverged attractors by basin fraction (ids 0..), then the diverged outcome if any.
    pub attractors: Vec<Attractor>,
    /// Per member (in the order given): its attractor id, -1 when diverged.
    pub of_member: Vec<i32>,
}

impl Identified {
    /// Distinct non-diverged attractors.
    pub fn count(&self) -> usize {
        self.attractors
            .iter()
            .filter(|a| a.class != Class::Diverged)
            .count()
    }

    /// Distinct families of its non-diverged attractors (as many as attractors until
    /// [`crate::family::assign`]).
    pub fn families(&self) -> usize {
        let mut f: Vec<u32> = self.attractors.iter().filter_map(|a| a.family).collect();
        f.sort_unstable();
        f.dedup();
        match f.is_empty() {
            true => self.count(),
            false => f.len(),
        }
    }

    /// The point's class: its dominant attractor's, diverged when every start diverged.
    pub fn class(&self) -> Class {
        self.dominant().map_or(Class::Diverged, |a| a.class)
    }

    /// The most common non-diverged attractor, if any.
    pub fn dominant(&self) -> Option<&Attractor> {
        self.attractors
            .first()
            .filter(|a| a.class != Class::Diverged)
    }

    /// Fraction of starts that diverged.
    pub fn diverged_fraction(&self) -> f64 {
        self.attractors
            .iter()
            .find(|a| a.class == Class::Diverged)
            .map_or(0.0, |a| a.fraction)
    }
}

/// What a run is matched by (and an attractor's image, [`crate::family`]).
#[derive(Debug, Clone)]
pub(crate) enum Feature {
    /// The cycle's last p hits' positions, rotated to start at its lowest-`xj` hit.
    Cycle(Vec<[f64; 4]>),
    Cloud(Cloud),
    Diverged,
}

/// A non-synchronous run's section cloud: bounding box of the positions, occupancy of an
/// [`OCC`] x [`OCC`] grid over its `(xj, yj)` box, and the `(xj, yj)` points.
#[derive(Debug, Clone)]
pub(crate) struct Cloud {
    lo: [f64; 4],
    hi: [f64; 4],
    cells: Vec<bool>,
    points: Vec<[f64; 2]>,
}

impl Cloud {
    fn of(hits: &[State<f64>]) -> Cloud {
        let mut lo = [f64::INFINITY; 4];
        let mut hi = [f64::NEG_INFINITY; 4];
        for h in hits {
            for d in 0..4 {
                lo[d] = lo[d].min(h[d]);
                hi[d] = hi[d].max(h[d]);
            }
        }
        let mut c = Cloud {
            lo,
            hi,
            cells: vec![false; OCC * OCC],
            points: hits.iter().map(|h| [h[2], h[3]]).collect(),
        };
        for i in 0..c.points.len() {
            let [x, y] = c.points[i];
            let k = c.cell(x, y);
            c.cells[k] = true;
        }
        c
    }

    /// The largest extent of the box.
    fn extent(&self) -> f64 {
        (0..4).map(|d| self.hi[d] - self.lo[d]).fold(0.0, f64::max)
    }

    /// The grid cell of `(xj, yj)` (clamped to the box).
    fn cell(&self, x: f64, y: f64) -> usize {
        let bin = |v: f64, d: usize| {
            let ext = self.hi[d] - self.lo[d];
            if ext <= 0.0 {
                0
            } else {
                ((((v - self.lo[d]) / ext) * OCC as f64).max(0.0) as usize).min(OCC - 1)
            }
        };
        bin(x, 2) * OCC + bin(y, 3)
    }

    /// Same box (to [`BOX_TOL`] of the larger extent) and overlapping occupancy.
    fn same_shape(&self, o: &Cloud, tol: f64) -> bool {
        let ext = self.extent().max(o.extent()).max(tol);
        let boxes = (0..4).all(|d| {
            (self.lo[d] - o.lo[d]).abs() <= BOX_TOL * ext
                && (self.hi[d] - o.hi[d]).abs() <= BOX_TOL * ext
        });
        let n1 = self.cells.iter().filter(|c| **c).count();
        let n2 = o.cells.iter().filter(|c| **c).count();
        let both = self
            .cells
            .iter()
            .zip(&o.cells)
            .filter(|(a, b)| **a && **b)
            .count();
        boxes && both as f64 >= OCC_OVERLAP * n1.min(n2).max(1) as f64
    }

    /// Does this (smaller) cloud lie on `big`: its box inside `big`'s (with [`BOX_TOL`]
    /// slack), and at least [`CONTAINED`] of its points in cells `big` occupies?
    fn inside(&self, big: &Cloud) -> bool {
        let slack = BOX_TOL * big.extent();
        let boxed =
            (0..4).all(|d| self.lo[d] >= big.lo[d] - slack && self.hi[d] <= big.hi[d] + slack);
        let on = self
            .points
            .iter()
            .filter(|[x, y]| big.cells[big.cell(*x, *y)])
            .count();
        boxed && on as f64 >= CONTAINED * self.points.len() as f64
    }
}

fn positions(s: &State<f64>) -> [f64; 4] {
    [s[0], s[1], s[2], s[3]]
}

impl Feature {
    /// A member's feature: from its run's hits.
    pub(crate) fn of_member(m: &Member) -> Feature {
        Feature::of(m.class, &m.run.hits)
    }

    /// The feature of section hits `hits` of class `class` (a cycle from the last p).
    pub(crate) fn of(class: Class, hits: &[State<f64>]) -> Feature {
        match class {
            Class::Diverged => Feature::Diverged,
            Class::Periodic(p) => {
                let hits = &hits[hits.len().saturating_sub(p as usize)..];
                let lowest = (0..hits.len())
                    .min_by(|&a, &b| hits[a][2].total_cmp(&hits[b][2]))
                    .expect("p >= 1");
                let cycle = (0..hits.len())
                    .map(|i| positions(&hits[(lowest + i) % hits.len()]))
                    .collect();
                Feature::Cycle(cycle)
            }
            Class::NonSync => Feature::Cloud(Cloud::of(hits)),
        }
    }

    /// Do two features of the same class describe the same attractor?
    pub(crate) fn same(&self, other: &Feature, tol: f64) -> bool {
        same(self, other, tol)
    }
}

/// The sort key that makes matching independent of start order: class, then for cycles
/// the lowest-`xj` hit, for clouds the largest first (so a partial sample of an attractor
/// meets the fuller one), then the box centre.
fn key(class: Class, f: &Feature) -> (u32, f64, f64) {
    let rank = match class {
        Class::Periodic(p) => p,
        Class::NonSync => u32::MAX - 1,
        Class::Diverged => u32::MAX,
    };
    match f {
        Feature::Cycle(c) => (rank, c[0][2], c[0][3]),
        Feature::Cloud(c) => (rank, -c.extent(), (c.lo[2] + c.hi[2]) / 2.0),
        Feature::Diverged => (rank, 0.0, 0.0),
    }
}

/// Do two features of the same class describe the same attractor?
fn same(a: &Feature, b: &Feature, tol: f64) -> bool {
    match (a, b) {
        (Feature::Diverged, Feature::Diverged) => true,
        (Feature::Cycle(x), Feature::Cycle(y)) if x.len() == y.len() => {
            let p = x.len();
            let d = |u: &[f64; 4], v: &[f64; 4]| {
                let (mut a, mut b) = ([0.0; 8], [0.0; 8]);
                a[..4].copy_from_slice(u);
                b[..4].copy_from_slice(v);
                position_distance(&a, &b)
            };
            let tol = CYCLE_TOL_FACTOR * tol;
            (0..p).any(|k| (0..p).all(|i| d(&x[i], &y[(i + k) % p]) <= tol))
        }
        (Feature::Cloud(x), Feature::Cloud(y)) => {
            let (small, big) = if x.extent() <= y.extent() {
                (x, y)
            } else {
                (y, x)
            };
            x.same_shape(y, tol) || small.inside(big)
        }
        _ => false,
    }
}

/// Group a point's runs into attractors (see the module's rules).
pub fn identify(members: &[Member], numerics: &Numerics) -> Identified {
    let features: Vec<Feature> = members.iter().map(Feature::of_member).collect();
    let mut order: Vec<usize> = (0..members.len()).collect();
    order.sort_by(|&a, &b| {
        let (ka, kb) = (
            key(members[a].class, &features[a]),
            key(members[b].class, &features[b]),
        );
        ka.0.cmp(&kb.0)
            .then(ka.1.total_cmp(&kb.1))
            .then(ka.2.total_cmp(&kb.2))
            .then(members[a].start.cmp(&members[b].start))
    });
    // Clusters in feature order: (representative member, members).
    let mut clusters: Vec<(usize, Vec<usize>)> = Vec::new();
    for &i in &order {
        let class = members[i].class;
        let found = clusters.iter_mut().find(|(r, _)| {
            members[*r].class == class && same(&features[*r], &features[i], numerics.tol)
        });
        match found {
            Some((_, ms)) => ms.push(i),
            None => clusters.push((i, vec![i])),
        }
    }
    // Largest basin first; diverged last; ties keep feature order (the sort is stable).
    clusters.sort_by_key(|(r, ms)| {
        (
            members[*r].class == Class::Diverged,
            std::cmp::Reverse(ms.len()),
        )
    });
    let total = members.len().max(1) as f64;
    let mut of_member = vec![-1; members.len()];
    let mut attractors = Vec::with_capacity(clusters.len());
    for (id, (r, ms)) in clusters.iter().enumerate() {
        let class = members[*r].class;
        if class != Class::Diverged {
            for &m in ms {
                of_member[m] = id as i32;
            }
        }
        attractors.push(summarise(members, &features[*r], class, ms, total));
    }
    Identified {
        attractors,
        of_member,
    }
}

/// An attractor's row from its members.
fn summarise(
    members: &[Member],
    rep: &Feature,
    class: Class,
    ms: &[usize],
    total: f64,
) -> Attractor {
    let first = *ms
        .iter()
        .min_by_key(|&&m| members[m].start)
        .expect("non-empty");
    let f = ms.len() as f64 / total;
    let exps: Vec<f64> = ms.iter().filter_map(|&m| members[m].run.lyapunov).collect();
    let section = match rep {
        Feature::Cycle(c) => Some(c[0]),
        Feature::Cloud { .. } => members[first].run.last_hit().map(positions),
        Feature::Diverged => None,
    };
    Attractor {
        class,
        starts: ms.len() as u32,
        fraction: f,
        fraction_stderr: (f * (1.0 - f) / total).sqrt(),
        rep_start: members[first].start,
        final_state: members[first].run.final_state,
        section,
        lyapunov: (!exps.is_empty()).then(|| exps.iter().sum::<f64>() / exps.len() as f64),
        metrics: members[first].run.metrics,
        floquet: members[first].floquet,
        family: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::classify::run_class;

    /// 128 section hits (in xj, scaled by 0.1) of a 1-D map after 500 iterations: maps with
    /// known attractors stand in for the rotor.
    fn orbit(mut x: f64, f: impl Fn(f64) -> f64, n: usize) -> PointRun {
        for _ in 0..500 {
            x = f(x);
        }
        let mut run = PointRun::empty(n as u32);
        for _ in 0..n {
            x = f(x);
            run.hits.push([0.0, 0.0, x * 0.1, 0.0, 0.0, 0.0, 0.0, 0.0]);
        }
        run.final_state = *run.hits.last().unwrap();
        run
    }

    fn identify_runs(runs: &[PointRun]) -> Identified {
        let n = Numerics::default();
        let members: Vec<Member> = runs
            .iter()
            .enumerate()
            .map(|(i, r)| Member {
                start: i as u32,
                run: r,
                class: run_class(r, &n),
                floquet: None,
            })
            .collect();
        identify(&members, &n)
    }

    #[test]
    fn a_bistable_map_has_two_attractors_with_their_basins() {
        // Bistable: fixed points -1 and 1 attract x < 0 and 0 < x < sqrt(3); 0 repels.
        let f = |x: f64| 1.5 * x - 0.5 * x * x * x;
        // 10 starts left of 0, 30 right of 0: basins 1/4 and 3/4.
        let runs: Vec<PointRun> = (0..40)
            .map(|i| {
                let x0 = if i < 10 {
                    -0.9 + 0.05 * i as f64
                } else {
                    0.05 + 0.03 * i as f64
                };
                orbit(x0, f, 128)
            })
            .collect();
        let id = identify_runs(&runs);
        assert_eq!(id.count(), 2);
        let a0 = &id.attractors[0];
        assert_eq!((a0.class, a0.starts), (Class::Periodic(1), 30));
        assert!((a0.section.unwrap()[2] - 0.1).abs() < 1e-9);
        assert!((a0.fraction - 0.75).abs() < 1e-12);
        assert!((a0.fraction_stderr - (0.75f64 * 0.25 / 40.0).sqrt()).abs() < 1e-12);
        assert_eq!(id.attractors[1].starts, 10);
        assert!((0..10).all(|i| id.of_member[i] == 1) && (10..40).all(|i| id.of_member[i] == 0));
    }

    #[test]
    fn cycles_match_at_any_phase_and_clouds_by_shape() {
        // The same period-2 cycle sampled at both phases; a different one; tent-map chaos
        // from two starts (one cloud) and a chaotic band on another interval.
        let p2 = |x: f64| if x > 0.5 { 0.2 } else { 0.8 };
        let tent = |x: f64| if x < 0.5 { 1.99 * x } else { 1.99 * (1.0 - x) };
        let shifted = |x: f64| 3.0 + tent(x - 3.0);
        let runs = vec![
            orbit(0.1, p2, 128),
            orbit(0.9, p2, 129),
            orbit(0.3, |x| if x > 0.5 { 0.3 } else { 0.7 }, 128),
            orbit(0.1234, tent, 128),
            orbit(0.3771, tent, 128),
            orbit(3.21, shifted, 128),
        ];
        let id = identify_runs(&runs);
        let classes: Vec<(Class, u32)> =
            id.attractors.iter().map(|a| (a.class, a.starts)).collect();
        assert_eq!(
            classes,
            vec![
                (Class::Periodic(2), 2),
                (Class::NonSync, 2),
                (Class::Periodic(2), 1),
                (Class::NonSync, 1)
            ],
            "{id:?}"
        );
        assert_eq!(id.of_member[0], id.of_member[1]);
        assert_eq!(id.of_member[3], id.of_member[4]);
        assert_ne!(id.of_member[3], id.of_member[5]);
    }

    #[test]
    fn identification_does_not_depend_on_start_order() {
        let f = |x: f64| 1.5 * x - 0.5 * x * x * x;
        let tent = |x: f64| if x < 0.5 { 1.99 * x } else { 1.99 * (1.0 - x) };
        let mut runs: Vec<PointRun> = (0..12)
            .map(|i| orbit(-0.8 + 0.13 * i as f64, f, 64))
            .collect();
        runs.extend((0..5).map(|i| orbit(0.11 + 0.07 * i as f64, tent, 64)));
        let mut diverged = PointRun::empty(64);
        diverged.diverged_at = Some(3);
        runs.push(diverged);
        let a = identify_runs(&runs);
        runs.reverse();
        let b = identify_runs(&runs);
        let view = |id: &Identified| {
            id.attractors
                .iter()
                // A cloud's section point is its lowest start's last hit: not order-free.
                .map(|a| match a.class {
                    Class::Periodic(_) => (a.class, a.starts, a.section.map(|s| s[2].to_bits())),
                    _ => (a.class, a.starts, None),
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(view(&a), view(&b));
        assert_eq!(a.attractors.last().unwrap().class, Class::Diverged);
        assert!((a.diverged_fraction() - 1.0 / 18.0).abs() < 1e-12);
    }
}
