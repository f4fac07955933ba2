//! The figures' colours, seen through colour-vision deficiency: neighbours in a period
//! cascade (P1, P2, P4, P8, P16), each of them against non-synchronous black, and the two
//! sweep directions against each other and against the classes beside them in a legend,
//! must stay apart for protan, deutan and tritan viewers.
//!
//! Simulation: Machado, Oliveira & Fernandes (2009), severity 1.0 (dichromacy), applied in
//! linear sRGB as the paper prescribes; distance: CIEDE2000 from the `palette` crate. The
//! matrices are the paper's published table, not fitted here.

use palette::color_difference::Ciede2000;
use palette::{IntoColor, Lab, LinSrgb, Srgb};
use plotters::style::RGBColor;
use rotorsweep::sink::figure::{Palette, BACKWARD_COLOR, NONSYNC_COLOR};

/// Machado et al. 2009, Table 1, severity 1.0.
const VISIONS: [(&str, [[f32; 3]; 3]); 4] = [
    (
        "normal",
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    ),
    (
        "protan",
        [
            [0.152286, 1.052583, -0.204868],
            [0.114503, 0.786281, 0.099216],
            [-0.003882, -0.048116, 1.051998],
        ],
    ),
    (
        "deutan",
        [
            [0.367322, 0.860646, -0.227968],
            [0.280085, 0.672501, 0.047413],
            [-0.011820, 0.042940, 0.968881],
        ],
    ),
    (
        "tritan",
        [
            [1.255528, -0.076749, -0.178779],
            [-0.078411, 0.930809, 0.147602],
            [0.004733, 0.691367, 0.303900],
        ],
    ),
];

/// Smallest CIEDE2000 difference allowed for any listed pair under any vision: about ten
/// reads as a different colour side by side.
const MIN_DE: f32 = 10.0;
/// Smallest difference for normal vision between cascade neighbours and the two sweeps,
/// which sit side by side in most figures. The old palette's P2/P8 (orange/vermillion)
/// measured 22.2 and P2/P4 (orange/yellow) 21.7: "both orange", as a reader said.
const MIN_DE_NEIGHBOURS: f32 = 30.0;

fn seen(c: RGBColor, m: &[[f32; 3]; 3]) -> Lab {
    let lin: LinSrgb = Srgb::new(c.0, c.1, c.2).into_format::<f32>().into_linear();
    let v = [lin.red, lin.green, lin.blue];
    let row = |r: &[f32; 3]| (r[0] * v[0] + r[1] * v[1] + r[2] * v[2]).clamp(0.0, 1.0);
    LinSrgb::new(row(&m[0]), row(&m[1]), row(&m[2])).into_color()
}

fn difference(a: RGBColor, b: RGBColor, m: &[[f32; 3]; 3]) -> f32 {
    seen(a, m).difference(seen(b, m))
}

/// The smallest difference of `a` and `b` over the visions, and the vision that gives it.
fn closest(a: RGBColor, b: RGBColor) -> (f32, &'static str) {
    VISIONS
        .iter()
        .map(|(name, m)| (difference(a, b, m), *name))
        .min_by(|x, y| x.0.total_cmp(&y.0))
        .unwrap()
}

#[test]
fn cascade_neighbours_and_sweep_directions_stay_apart_for_colour_blind_viewers() {
    let p = Palette::default();
    let class = |period: i32| p.color(period);
    // (name, a, b, whether they are side-by-side neighbours)
    let mut pairs: Vec<(String, RGBColor, RGBColor, bool)> = Vec::new();
    for (a, b) in [(1, 2), (2, 4), (4, 8), (8, 16), (2, 8)] {
        pairs.push((format!("P{a}/P{b}"), class(a), class(b), true));
    }
    for (a, b) in [(1, 4), (2, 3), (3, 4), (4, 6), (6, 8)] {
        pairs.push((format!("P{a}/P{b}"), class(a), class(b), false));
    }
    for a in [1, 2, 3, 4, 6, 8, 16] {
        pairs.push((
            format!("P{a}/non-synchronous"),
            class(a),
            NONSYNC_COLOR,
            true,
        ));
    }
    // Forward hits are black; the legend puts the backward dot beside the class swatches.
    pairs.push((
        "forward/backward".into(),
        NONSYNC_COLOR,
        BACKWARD_COLOR,
        true,
    ));
    for a in [2, 4, 8, 16] {
        pairs.push((format!("backward/P{a}"), BACKWARD_COLOR, class(a), false));
    }
    let mut failed = Vec::new();
    for (name, a, b, neighbours) in &pairs {
        let (de, vision) = closest(*a, *b);
        let normal = difference(*a, *b, &VISIONS[0].1);
        println!("{name:>22}: CIEDE2000 {normal:5.1} normal, {de:5.1} at worst ({vision})");
        if de < MIN_DE || (*neighbours && normal < MIN_DE_NEIGHBOURS) {
            failed.push(format!("{name} {normal:.1} normal, {de:.1} ({vision})"));
        }
    }
    assert!(failed.is_empty(), "too close: {failed:?}");
}

/// The measure itself: a pair every dichromat confuses must fail, and black/white pass.
#[test]
fn the_measure_tells_a_confusable_pair_from_a_distinct_one() {
    // Red and green of equal lightness: the textbook protan/deutan confusion.
    let (de, vision) = closest(RGBColor(0xC0, 0x50, 0x40), RGBColor(0x70, 0x78, 0x20));
    assert!(de < MIN_DE, "{de} ({vision})");
    assert!(vision == "protan" || vision == "deutan", "{vision}");
    assert!(closest(RGBColor(0, 0, 0), RGBColor(255, 255, 255)).0 > 90.0);
}
