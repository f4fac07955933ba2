//! Bifurcations between neighbouring grid cells, typed from the Floquet multipliers of
//! `--floquet` ([`crate::floquet`]) and located between the two cells.
//!
//! Along each parameter axis, two neighbouring points (of one sweep direction) are a
//! transition where their classes differ, or where one class's orbit is stable on one side
//! and unstable on the other by more than [`STABILITY_TOL`]. A transition is typed by the
//! multiplier that decides it, on the periodic side nearer the unit circle (margin under
//! [`CRITICAL_MARGIN`]):
//!
//! - `period-doubling`: a real multiplier near -1 (also a p to 2p change whose period-p side
//!   has a negative real leading multiplier);
//! - `fold`: a real multiplier near +1 (an orbit that ends and the run jumps);
//! - `neimark-sacker`: a complex pair near the circle (a torus is born);
//! - `grazing`: no multiplier near the circle, and the largest journal radius crosses the
//!   catcher clearance between the cells (contact begins or ends: a non-smooth change);
//! - `other`: none of these (a jump between coexisting attractors, a divergence).
//!
//! Location: on each side, the critical multiplier (the one nearest -1, +1, or the leading
//! pair) is followed to the next cell of the same class further out, and its modulus
//! extrapolated linearly to 1; both sides' estimates that fall between the two cells are
//! averaged (the normal forms are linear in the parameter on both sides: the period-p
//! orbit's multiplier is -(1 + e), the new 2p orbit's 1 - 4e). Without an estimate the
//! midpoint stands; a grazing is located where the radius crosses the clearance.

use nalgebra::Complex;

use crate::model::DIM;
use crate::plan::Plan;

/// A margin within this of 0 is not a change of stability: an orbit the transient has not
/// quite reached at a slow bifurcation measures slightly outside the circle (P4 at K 1.12 of
/// the seed's sweep: margin -0.008, its neighbour +0.064).
pub const STABILITY_TOL: f64 = 0.02;
/// A side whose margin is above this has no multiplier near the circle: what changed is not
/// a local bifurcation of its orbit.
pub const CRITICAL_MARGIN: f64 = 0.25;
/// A multiplier with |im| at most this (relative to its modulus) is real.
pub const REAL_TOL: f64 = 1e-9;

/// A bifurcation's type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Kind {
    PeriodDoubling,
    Fold,
    NeimarkSacker,
    Grazing,
    Other,
}

impl Kind {
    pub const ALL: [Kind; 5] = [
        Kind::PeriodDoubling,
        Kind::Fold,
        Kind::NeimarkSacker,
        Kind::Grazing,
        Kind::Other,
    ];

    /// Its name in `bifurcations.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Kind::PeriodDoubling => "period-doubling",
            Kind::Fold => "fold",
            Kind::NeimarkSacker => "neimark-sacker",
            Kind::Grazing => "grazing",
            Kind::Other => "other",
        }
    }

    pub fn parse(s: &str) -> Option<Kind> {
        Kind::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// How a bifurcation's `at` was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Located {
    /// The critical multiplier's modulus extrapolated to 1.
    Multiplier,
    /// The journal radius interpolated to the clearance.
    Radius,
    /// Neither was possible: halfway between the cells.
    Midpoint,
    /// Bisected with extra runs (`--refine`), then located within the last bracket.
    Refined,
}

impl Located {
    pub fn name(self) -> &'static str {
        match self {
            Located::Multiplier => "multiplier",
            Located::Radius => "radius",
            Located::Midpoint => "midpoint",
            Located::Refined => "refined",
        }
    }
}

/// What one `summary.csv` row says that typing needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cell {
    /// Period code: p, 0 non-synchronous, -1 diverged.
    pub code: i32,
    /// All 8 multipliers, largest modulus first (periodic rows with `--floquet`).
    pub multipliers: Option<[Complex<f64>; DIM]>,
    /// `journal_radius_max` (none where diverged).
    pub radius_max: Option<f64>,
}

impl Cell {
    fn margin(&self) -> Option<f64> {
        self.multipliers.map(|m| 1.0 - m[0].norm())
    }
}

/// One located bifurcation between two neighbouring points along `axis`.
#[derive(Debug, Clone, PartialEq)]
pub struct Bifurcation {
    /// Index into the plan's axes.
    pub axis: usize,
    /// The backward sweep's (`--continuation both`).
    pub backward: bool,
    /// The lower point along the axis, and its neighbour.
    pub from: u64,
    pub to: u64,
    /// The located parameter value, between the two points' values.
    pub at: f64,
    pub located: Located,
    pub kind: Kind,
    pub from_period: i32,
    pub to_period: i32,
}

/// The multiplier a type is decided by, as a target on the circle.
#[derive(Debug, Clone, Copy)]
pub enum Target {
    Minus,
    Plus,
    Pair,
}

fn is_real(z: Complex<f64>) -> bool {
    z.im.abs() <= REAL_TOL * z.norm().max(1e-300)
}

/// The multiplier of `m` a target follows: nearest -1, nearest +1, or the leading pair's.
fn critical(m: &[Complex<f64>; DIM], t: Target) -> Complex<f64> {
    let near = |z: Complex<f64>| {
        m.iter()
            .copied()
            .min_by(|a, b| (a - z).norm().total_cmp(&(b - z).norm()))
            .expect("8 multipliers")
    };
    match t {
        Target::Minus => near(Complex::new(-1.0, 0.0)),
        Target::Plus => near(Complex::new(1.0, 0.0)),
        Target::Pair => m.iter().copied().find(|z| !is_real(*z)).unwrap_or(m[0]),
    }
}

/// The type of the change from `a` to `b`, and per side (a, b) which multiplier locates it.
pub fn type_of(a: &Cell, b: &Cell, clearance: f64) -> (Kind, [Option<Target>; 2]) {
    let (pa, pb) = (a.code, b.code);
    if pa > 0 && pb > 0 && (pb == 2 * pa || pa == 2 * pb) {
        let (low, high) = if pa < pb { (a, b) } else { (b, a) };
        if doubles(low, high) {
            let (ta, tb) = match pa < pb {
                true => (Target::Minus, Target::Plus),
                false => (Target::Plus, Target::Minus),
            };
            return (Kind::PeriodDoubling, [Some(ta), Some(tb)]);
        }
    }
    // The periodic side nearer the circle decides.
    let near = [a, b]
        .into_iter()
        .enumerate()
        .filter_map(|(s, c)| {
            c.margin()
                .map(|g| (s, g, c.multipliers.expect("margin")[0]))
        })
        .filter(|&(_, g, _)| g < CRITICAL_MARGIN)
        .min_by(|x, y| x.1.total_cmp(&y.1));
    if let Some((s, _, z)) = near {
        let (kind, t) = match (is_real(z), z.re < 0.0) {
            (false, _) => (Kind::NeimarkSacker, Target::Pair),
            (true, true) => (Kind::PeriodDoubling, Target::Minus),
            (true, false) => (Kind::Fold, Target::Plus),
        };
        let mut targets = [None, None];
        targets[s] = Some(t);
        // The other side shares the orbit only when it has the same class.
        if pa == pb {
            targets[1 - s] = Some(t);
        }
        return (kind, targets);
    }
    match (a.radius_max, b.radius_max) {
        (Some(ra), Some(rb)) if (ra - clearance) * (rb - clearance) < 0.0 => {
            (Kind::Grazing, [None, None])
        }
        _ => (Kind::Other, [None, None]),
    }
}

/// Whether a period-p side `low` and a period-2p side `high` are a doubling: `low` has a
/// real negative multiplier, and it is near -1 or the new orbit's is near +1 (the one that
/// leads need not be the one that doubles: at K 1.18 of the seed's sweep the P4 orbit leads
/// with +0.856 while a pair, just split into -0.703 and -0.371, carries the doubling, and
/// the P8 orbit starts at +0.989).
fn doubles(low: &Cell, high: &Cell) -> bool {
    let Some(m) = low.multipliers else {
        return false;
    };
    let minus = critical(&m, Target::Minus);
    // Twice the margin: near the cascade's accumulation the doubling multiplier moves
    // fast (K 1.16 -> 1.18: from a pair of modulus 0.52 to -0.70), and a coarse grid's last
    // period-p cell sees it far from -1.
    let near_minus = (minus + 1.0).norm() < 2.0 * CRITICAL_MARGIN;
    let near_plus = high
        .multipliers
        .is_some_and(|h| (critical(&h, Target::Plus) - 1.0).norm() < CRITICAL_MARGIN);
    is_real(minus) && minus.re < 0.0 && (near_minus || near_plus)
}

/// Whether `a` and `b` differ: in class, or in stability beyond [`STABILITY_TOL`].
fn changes(a: &Cell, b: &Cell) -> bool {
    if a.code != b.code {
        return true;
    }
    match (a.margin(), b.margin()) {
        (Some(x), Some(y)) => x * y < 0.0 && x.abs().min(y.abs()) > STABILITY_TOL,
        _ => false,
    }
}

/// The multiplier that locates a `kind` on a side of class `code` facing class `other`
/// (none for a grazing or other change).
pub fn side_target(kind: Kind, code: i32, other: i32) -> Option<Target> {
    match kind {
        Kind::PeriodDoubling if other > code => Some(Target::Minus),
        Kind::PeriodDoubling | Kind::Fold => Some(Target::Plus),
        Kind::NeimarkSacker => Some(Target::Pair),
        Kind::Grazing | Kind::Other => None,
    }
}

/// The modulus of `m`'s multiplier that `t` follows.
pub fn critical_modulus(m: &[Complex<f64>; DIM], t: Target) -> f64 {
    critical(m, t).norm()
}

/// Where the line through (x0, g0) and (x1, g1) reaches modulus 1.
fn crossing((x0, g0): (f64, f64), (x1, g1): (f64, f64)) -> Option<f64> {
    let slope = (g1 - g0) / (x1 - x0);
    (slope.is_finite() && slope != 0.0).then(|| x1 + (1.0 - g1) / slope)
}

/// Where the least-squares line through `pts` (value, modulus) reaches modulus 1; none for
/// fewer than 2 distinct values or a flat line.
pub fn fitted_crossing(pts: &[(f64, f64)]) -> Option<f64> {
    let n = pts.len() as f64;
    let (mx, mg) = pts
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, g)| (a + x / n, b + g / n));
    let sxx: f64 = pts.iter().map(|(x, _)| (x - mx) * (x - mx)).sum();
    let sxg: f64 = pts.iter().map(|(x, g)| (x - mx) * (g - mg)).sum();
    let slope = sxg / sxx;
    (pts.len() >= 2 && slope.is_finite() && slope != 0.0).then(|| mx + (1.0 - mg) / slope)
}

/// One side's estimate: its critical multiplier's modulus at `x` (the side's cell) and
/// `x_out` (the next cell out, same class) extrapolated to 1.
fn extrapolate(t: Target, (x, c): (f64, &Cell), (x_out, out): (f64, &Cell)) -> Option<f64> {
    if out.code != c.code {
        return None;
    }
    let (m, m_out) = (c.multipliers?, out.multipliers?);
    crossing(
        (x_out, critical(&m_out, t).norm()),
        (x, critical(&m, t).norm()),
    )
}

/// The neighbours of a grid's rows: `cells` holds every `summary.csv` row (point-major,
/// forward before backward), `clearance` the catcher clearance by point.
pub struct Grid<'a> {
    pub plan: &'a Plan,
    pub cells: &'a [Cell],
    pub clearance: &'a dyn Fn(u64) -> f64,
}

impl Grid<'_> {
    fn cell(&self, point: u64, backward: bool) -> &Cell {
        let d = self.plan.directions() as u64;
        &self.cells[(point * d + backward as u64) as usize]
    }

    /// Every transition of the grid (none for a point list or sample, which has no
    /// neighbours), axis by axis, in point order.
    pub fn find(&self) -> Vec<Bifurcation> {
        let plan = self.plan;
        if plan.points.is_some() {
            return Vec::new();
        }
        let mut out = Vec::new();
        let mut stride = 1u64;
        for (axis, ax) in plan.axes.iter().enumerate() {
            for point in 0..plan.n_points() {
                let i = plan.coords(point)[axis];
                if i + 1 >= ax.count {
                    continue;
                }
                for backward in [false, true].into_iter().take(plan.directions() as usize) {
                    let to = point + stride;
                    let (a, b) = (self.cell(point, backward), self.cell(to, backward));
                    if !changes(a, b) {
                        continue;
                    }
                    let at = self.locate(axis, stride, (point, to), backward);
                    out.push(Bifurcation {
                        axis,
                        backward,
                        from: point,
                        to,
                        at: at.0,
                        located: at.1,
                        kind: at.2,
                        from_period: a.code,
                        to_period: b.code,
                    });
                }
            }
            stride *= ax.count as u64;
        }
        out
    }

    /// Where between points `from` and `to` (neighbours along `axis`) the change is, how
    /// that was found, and its type.
    fn locate(
        &self,
        axis: usize,
        stride: u64,
        (from, to): (u64, u64),
        backward: bool,
    ) -> (f64, Located, Kind) {
        let ax = &self.plan.axes[axis];
        let i = self.plan.coords(from)[axis];
        let (xa, xb) = (ax.value(i), ax.value(i + 1));
        let (a, b) = (self.cell(from, backward), self.cell(to, backward));
        let (kind, targets) = type_of(a, b, (self.clearance)(from));
        let (lo, hi) = (xa.min(xb), xa.max(xb));
        let mut est = Vec::new();
        if let Some(t) = targets[0].filter(|_| i > 0) {
            let out = (ax.value(i - 1), self.cell(from - stride, backward));
            est.extend(extrapolate(t, (xa, a), out));
        }
        if let Some(t) = targets[1].filter(|_| i + 2 < ax.count) {
            let out = (ax.value(i + 2), self.cell(to + stride, backward));
            est.extend(extrapolate(t, (xb, b), out));
        }
        est.retain(|x| (lo..=hi).contains(x));
        if !est.is_empty() {
            let at = est.iter().sum::<f64>() / est.len() as f64;
            return (at, Located::Multiplier, kind);
        }
        if kind == Kind::Grazing {
            let (ra, rb) = (
                a.radius_max.expect("grazing"),
                b.radius_max.expect("grazing"),
            );
            let c = (self.clearance)(from);
            return (xa + (c - ra) / (rb - ra) * (xb - xa), Located::Radius, kind);
        }
        (0.5 * (xa + xb), Located::Midpoint, kind)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cell(code: i32, lead: Complex<f64>) -> Cell {
        let mut m = [Complex::new(0.1, 0.0); DIM];
        m[0] = lead;
        if !is_real(lead) {
            m[1] = lead.conj();
        }
        Cell {
            code,
            multipliers: (code > 0).then_some(m),
            radius_max: Some(0.3),
        }
    }

    #[test]
    fn types_follow_the_deciding_multiplier() {
        let r = |x| Complex::new(x, 0.0);
        let t = |a: &Cell, b: &Cell| type_of(a, b, 0.5).0;
        assert_eq!(
            t(&cell(1, r(-0.95)), &cell(2, r(0.9))),
            Kind::PeriodDoubling
        );
        assert_eq!(
            t(&cell(2, r(0.9)), &cell(1, r(-0.95))),
            Kind::PeriodDoubling
        );
        assert_eq!(t(&cell(1, r(0.97)), &cell(3, r(0.5))), Kind::Fold);
        let pair = Complex::from_polar(0.96, 1.2);
        assert_eq!(t(&cell(1, pair), &cell(0, r(0.0))), Kind::NeimarkSacker);
        assert_eq!(t(&cell(8, r(-0.9)), &cell(0, r(0.0))), Kind::PeriodDoubling);
        // Far from the circle on both sides: not a local bifurcation.
        assert_eq!(t(&cell(1, r(0.3)), &cell(3, r(0.4))), Kind::Other);
        let mut touching = cell(3, r(0.4));
        touching.radius_max = Some(0.6);
        assert_eq!(t(&cell(1, r(0.3)), &touching), Kind::Grazing);
        // A p to 2p change with no multiplier near -1 or +1 is not called a doubling.
        assert_eq!(t(&cell(1, r(-0.3)), &cell(2, r(0.2))), Kind::Other);
        // The doubling multiplier need not lead (K 1.18 -> 1.19 of the seed's sweep).
        let mut p4 = cell(4, r(0.856));
        p4.multipliers.as_mut().unwrap()[1] = r(-0.703);
        assert_eq!(t(&p4, &cell(8, r(0.989))), Kind::PeriodDoubling);
    }

    #[test]
    fn a_slow_orbit_just_outside_the_circle_is_not_a_change() {
        let r = |x| Complex::new(x, 0.0);
        assert!(!changes(&cell(4, r(1.008)), &cell(4, r(0.936))));
        assert!(changes(&cell(4, r(1.05)), &cell(4, r(0.936))));
        assert!(changes(&cell(4, r(0.9)), &cell(2, r(0.9))));
    }

    #[test]
    fn both_sides_extrapolate_to_the_normal_forms_crossing() {
        // x -> -(1 + e) x + x^3 with e = (K - 1): the fixed point's multiplier -(1 + e) for
        // K < 1, the 2-cycle's 1 - 4 e above; cells at 0.9, 0.96 | 1.02, 1.08.
        let r = |x| Complex::new(x, 0.0);
        let p1 = |k: f64| cell(1, r(-(1.0 + (k - 1.0))));
        let p2 = |k: f64| cell(2, r(1.0 - 4.0 * (k - 1.0)));
        let (a, a_out) = (p1(0.96), p1(0.9));
        let (b, b_out) = (p2(1.02), p2(1.08));
        let ea = extrapolate(Target::Minus, (0.96, &a), (0.9, &a_out)).unwrap();
        let eb = extrapolate(Target::Plus, (1.02, &b), (1.08, &b_out)).unwrap();
        assert!(
            (ea - 1.0).abs() < 1e-12 && (eb - 1.0).abs() < 1e-12,
            "{ea} {eb}"
        );
    }
}
