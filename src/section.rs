//! The stroboscopic Poincaré section (MODEL.md: the state at `tau_n = n T`): the distances
//! between section hits that classification and engine comparisons measure with.
//!
//! Engines record the hits ([`crate::engine::PointRun::hits`]); this module says how far
//! apart two hits, or two cycles of hits, are. Distances use the position part
//! `[xD, yD, xJ, yJ]` and the max norm, so a tolerance reads directly as a distance in units
//! of the air gap on any one coordinate.

use crate::model::State;

/// Largest absolute difference of the position parts of two states.
#[inline]
pub fn position_distance(a: &State<f64>, b: &State<f64>) -> f64 {
    (0..4).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max)
}

/// Distance between the period-p cycles at the end of two hit sequences: for each of `a`'s
/// last `p` hits the nearest of `b`'s last `p`, the largest of those. Independent of which
/// point of the cycle each sequence happens to end on.
pub fn cycle_distance(a: &[State<f64>], b: &[State<f64>], p: usize) -> f64 {
    let ta = &a[a.len().saturating_sub(p)..];
    let tb = &b[b.len().saturating_sub(p)..];
    ta.iter()
        .map(|x| {
            tb.iter()
                .map(|y| position_distance(x, y))
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cycle_distance_ignores_the_phase() {
        let h = |x: f64| [0.0, 0.0, x, 0.0, 9.0, 9.0, 9.0, 9.0];
        let a = [h(0.1), h(0.2), h(0.1), h(0.2)];
        let b = [h(0.2), h(0.1), h(0.2), h(0.1 + 1e-7)];
        assert!(cycle_distance(&a, &b, 2) <= 1e-7 + 1e-15);
        assert!((cycle_distance(&a, &b, 1) - 0.1).abs() < 1e-6);
        // Velocities do not count.
        assert_eq!(
            position_distance(&h(0.3), &[0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0]),
            0.0
        );
    }
}
