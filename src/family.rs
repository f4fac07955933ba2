//! Families: a point's attractors grouped into the images of one another under the model's
//! symmetries, found by integrating each attractor's image (issue 37).
//!
//! The symmetries of `shared/MODEL.md`'s equations, checked term by term (and by
//! [`tests`], on the right-hand side itself):
//!
//! - **The quarter turn** R: (x, y) -> (-y, x) on disk, journal and both velocities, with a
//!   time shift of a quarter period: if s(tau) is a solution so is R s(tau - T/4). The magnet
//!   pairs map onto each other (FX+ of -y is FY- of y), the contact force is isotropic, and the
//!   rotating unbalance R (cos, sin)(Omega tau - pi/2) = (cos, sin)(Omega tau). Gravity (W != 0)
//!   points one way and breaks it.
//! - **Mirrors** (x -> -x, or y -> -y): not symmetries of the seed's model. A mirror reverses
//!   the sense of rotation, and both the unbalance forcing (U != 0) and the Coulomb friction
//!   (mu != 0) turn one way only. With U = 0 and mu = 0 the x mirror is one (the y mirror too
//!   when W = 0), with no time shift.
//!
//! An attractor's image under a symmetry g with shift sT: carry each of its section states
//! s_k (phase 0) forward (1 - s) T and apply g; since g s(tau - sT) is a solution, the states
//! reached are section states of the image attractor. The image is then matched against the
//! point's attractors by the rules that grouped the starts ([`crate::attractor`]: a cycle
//! at any phase within `CYCLE_TOL_FACTOR` x `--tol`, a cloud's sample inside another cloud),
//! so two attractors share a family only where one is the integrated image of the other, never
//! because their summary numbers look alike. Families are the classes of the relation this
//! generates (union-find), numbered by their summed basin fraction, largest first.
//!
//! An image that matches no attractor of the point (its basin was not sampled by the starts)
//! leaves its attractor a family of its own.

use crate::attractor::{Feature, Identified, Member};
use crate::classify::Class;
use crate::integrate::rk4::{step, steps_per_period, Stage};
use crate::model::{self, Coeffs, Params, State, DIM};
use crate::plan::Numerics;

/// Section states of a non-synchronous attractor whose images are integrated (its last
/// ones): a sample of its cloud, matched as a partial one.
pub const CLOUD_SAMPLE: usize = 32;

/// A symmetry of the model: a linear map of the plane applied to disk and journal
/// positions and velocities alike, and the time shift (in forcing periods) that comes with it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Symmetry {
    pub name: &'static str,
    /// The map of the plane, row-major: (x, y) -> (a x + b y, c x + d y).
    pub plane: [[f64; 2]; 2],
    /// s(tau) a solution => g s(tau - shift T) one.
    pub shift: f64,
}

/// The quarter turn with a quarter-period shift.
pub const QUARTER_TURN: Symmetry = Symmetry {
    name: "quarter turn",
    plane: [[0.0, -1.0], [1.0, 0.0]],
    shift: 0.25,
};

/// The mirror x -> -x (no shift).
pub const MIRROR_X: Symmetry = Symmetry {
    name: "x mirror",
    plane: [[-1.0, 0.0], [0.0, 1.0]],
    shift: 0.0,
};

impl Symmetry {
    /// The generators of `params`' symmetry group (see the module's checks): the quarter
    /// turn when W = 0, the x mirror when U = 0 and mu = 0. Empty: no symmetry, every
    /// attractor its own family.
    pub fn generators(params: &Params) -> Vec<Symmetry> {
        let mut g = Vec::new();
        if params.w == 0.0 {
            g.push(QUARTER_TURN);
        }
        if params.u == 0.0 && params.mu == 0.0 {
            g.push(MIRROR_X);
        }
        g
    }

    /// `g s`: the plane map on each of the four (x, y) pairs of the state.
    pub fn apply(&self, s: &State<f64>) -> State<f64> {
        let [[a, b], [c, d]] = self.plane;
        let mut out = *s;
        for k in [0, 2, 4, 6] {
            out[k] = a * s[k] + b * s[k + 1];
            out[k + 1] = c * s[k] + d * s[k + 1];
        }
        out
    }

    /// The section state of the image attractor that comes from section state `s`: `s`
    /// carried (1 - shift) of a period, then mapped; `None` where that diverges.
    pub fn image(&self, params: &Params, max_step: f64, s: &State<f64>) -> Option<State<f64>> {
        let carried = match self.shift {
            0.0 => *s,
            shift => advance(params, max_step, s, 1.0 - shift)?,
        };
        Some(self.apply(&carried))
    }
}

/// `s`, at the section (phase 0), carried `fraction` of a forcing period by fixed-step RK4
/// in f64 (steps of at most `max_step`, the phase computed from the time); `None` where it
/// diverges.
pub fn advance(
    params: &Params,
    max_step: f64,
    s: &State<f64>,
    fraction: f64,
) -> Option<State<f64>> {
    let span = fraction * params.period();
    let n = steps_per_period(span, max_step);
    let h = span / n as f64;
    let c = Coeffs::<f64>::new(params);
    let mut y = *s;
    for j in 0..n {
        let t0 = j as f64 * h;
        y = step(
            |stage, y: &[f64; DIM]| {
                let t = t0
                    + match stage {
                        Stage::Start => 0.0,
                        Stage::Mid => 0.5 * h,
                        Stage::End => h,
                    };
                let ph = params.omega * t;
                model::rhs(&c, ph.cos(), ph.sin(), y)
            },
            &y,
            h,
        );
        if model::is_diverged(&y) {
            return None;
        }
    }
    Some(y)
}

/// `periods` section hits from section state `s` at `params` (fixed-step RK4 in f64, the
/// engines' steps): a cycle's or a cloud's trace. `None` where it diverges.
pub fn trace(
    params: &Params,
    max_step: f64,
    mut s: State<f64>,
    periods: u32,
) -> Option<Vec<State<f64>>> {
    let stepper = crate::integrate::rk4::RotorStepper::<f64>::new(params, max_step);
    let mut hits = Vec::with_capacity(periods as usize);
    for _ in 0..periods {
        if !stepper.period(&mut s) {
            return None;
        }
        hits.push(s);
    }
    Some(hits)
}

/// The section states whose images stand for an attractor: a cycle's last p hits, a cloud's
/// last [`CLOUD_SAMPLE`].
fn sample<'a>(m: &Member<'a>) -> &'a [State<f64>] {
    let hits = &m.run.hits;
    let k = match m.class {
        Class::Periodic(p) => p as usize,
        _ => CLOUD_SAMPLE,
    };
    &hits[hits.len().saturating_sub(k)..]
}

/// The attractor of `id` (by index) whose feature the image of attractor `a` under `g`
/// matches, if any; `reps` are the attractors' representative members, `features` theirs.
fn image_of(
    (params, numerics): (&Params, &Numerics),
    g: &Symmetry,
    (reps, features): (&[&Member], &[Feature]),
    a: usize,
) -> Option<usize> {
    let rep = reps[a];
    let images: Option<Vec<State<f64>>> = sample(rep)
        .iter()
        .map(|s| g.image(params, numerics.max_step, s))
        .collect();
    let f = Feature::of(rep.class, &images?);
    (0..reps.len()).find(|&b| reps[b].class == rep.class && f.same(&features[b], numerics.tol))
}

/// Give each non-diverged attractor of `id` its family (see the module's rules).
/// `members` are the point's runs that `id` grouped, `params` the point's parameters.
pub fn assign(params: &Params, numerics: &Numerics, members: &[Member], id: &mut Identified) {
    let alive: Vec<usize> = (0..id.attractors.len())
        .filter(|&a| id.attractors[a].class != Class::Diverged)
        .collect();
    let reps: Vec<&Member> = alive
        .iter()
        .map(|&a| {
            let start = id.attractors[a].rep_start;
            members
                .iter()
                .find(|m| m.start == start)
                .expect("its start")
        })
        .collect();
    let features: Vec<Feature> = reps.iter().map(|m| Feature::of_member(m)).collect();
    let mut root: Vec<usize> = (0..alive.len()).collect();
    fn find(root: &mut [usize], mut i: usize) -> usize {
        while root[i] != i {
            root[i] = root[root[i]];
            i = root[i];
        }
        i
    }
    for g in Symmetry::generators(params) {
        for a in 0..alive.len() {
            if let Some(b) = image_of((params, numerics), &g, (&reps, &features), a) {
                let (ra, rb) = (find(&mut root, a), find(&mut root, b));
                root[ra.max(rb)] = ra.min(rb);
            }
        }
    }
    // Families by summed fraction, largest first; ties by their lowest attractor.
    let roots: Vec<usize> = (0..alive.len()).map(|a| find(&mut root, a)).collect();
    let mut fams: Vec<(usize, f64)> = Vec::new();
    for (a, &r) in roots.iter().enumerate() {
        let f = id.attractors[alive[a]].fraction;
        match fams.iter_mut().find(|(x, _)| *x == r) {
            Some((_, s)) => *s += f,
            None => fams.push((r, f)),
        }
    }
    fams.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
    for (a, r) in roots.iter().enumerate() {
        let fam = fams.iter().position(|(x, _)| x == r).expect("listed");
        id.attractors[alive[a]].family = Some(fam as u32);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A state in contact (|xJ| past the clearance) with every component non-zero.
    const S: State<f64> = [0.31, -0.12, 0.42, 0.33, 0.05, -0.07, 0.11, -0.09];

    fn rhs(p: &Params, phase: f64, s: &State<f64>) -> State<f64> {
        model::rhs(&Coeffs::<f64>::new(p), phase.cos(), phase.sin(), s)
    }

    /// f(phase, g s) = g f(phase - 2 pi shift, s): g maps solutions to solutions.
    fn equivariance_gap(p: &Params, g: &Symmetry) -> f64 {
        let mut gap: f64 = 0.0;
        for phase in [0.0, 0.7, 2.1, 4.4] {
            let lhs = rhs(p, phase, &g.apply(&S));
            let back = phase - std::f64::consts::TAU * g.shift;
            let rhs = g.apply(&rhs(p, back, &S));
            for i in 0..DIM {
                gap = gap.max((lhs[i] - rhs[i]).abs());
            }
        }
        gap
    }

    #[test]
    fn the_quarter_turn_is_a_symmetry_exactly_when_there_is_no_gravity() {
        let p = Params::SEED;
        assert!(equivariance_gap(&p, &QUARTER_TURN) < 1e-14);
        let heavy = Params { w: 0.05, ..p };
        assert!(equivariance_gap(&heavy, &QUARTER_TURN) > 1e-3);
        assert_eq!(Symmetry::generators(&p), vec![QUARTER_TURN]);
        assert!(Symmetry::generators(&heavy).is_empty());
    }

    #[test]
    fn a_mirror_is_one_only_without_unbalance_and_friction() {
        let p = Params::SEED;
        assert!(equivariance_gap(&p, &MIRROR_X) > 1e-3);
        assert!(equivariance_gap(&Params { u: 0.0, ..p }, &MIRROR_X) > 1e-3);
        assert!(equivariance_gap(&Params { mu: 0.0, ..p }, &MIRROR_X) > 1e-3);
        let still = Params {
            u: 0.0,
            mu: 0.0,
            w: 0.05,
            ..p
        };
        assert!(equivariance_gap(&still, &MIRROR_X) < 1e-14);
        assert_eq!(Symmetry::generators(&still), vec![MIRROR_X]);
    }

    #[test]
    fn advancing_a_whole_period_is_the_engines_period_map() {
        // `advance` computes its own phases; over one period with the same steps it must
        // agree with the forcing table's RK4 to rounding.
        let p = Params::SEED;
        let max_step = Numerics::default().max_step;
        let table = crate::integrate::rk4::RotorStepper::<f64>::new(&p, max_step);
        let mut s = S;
        assert!(table.period(&mut s));
        let a = advance(&p, max_step, &S, 1.0).unwrap();
        let gap = (0..DIM).map(|i| (a[i] - s[i]).abs()).fold(0.0, f64::max);
        assert!(gap < 1e-12, "{gap}");
    }
}
