//! Orbit metrics: what an engineer decides on at each point, accumulated over every fixed
//! RK4 step of the recorded periods (contact, load, whirl, shaft bending in the rotating
//! frame, coil-current reversal), per run.
//!
//! An [`Accum`] holds `L` lanes' running sums and extremes in the engine's own arithmetic
//! (f32 for `cpu-f32`, whose twin is the accumulation in `shaders/queue.wgsl`, operation for
//! operation; f64 for `cpu`, `cpu-scalar`, `rk45` and the tangent runs). [`Metrics::finish`]
//! turns one lane's words into the columns, in f64, the same code for every engine (the GPU
//! hands its words back in the point's completion record).
//!
//! Sums are taken about the journal's position when recording began, one period at a time
//! and folded into the totals at each period's end: an f32 sum of xJ ~ 0.5 over 10^5 steps
//! would lose the orbit's variation (~0.01) otherwise.
//!
//! `bending_reversal` is the alternating amplitude the worst shaft fibre sees: the shaft's
//! bending b = (xD - xJ, yD - yJ) turned into the frame rotating with the shaft, projected on
//! a fibre direction, half its range, largest over the directions. That is half the
//! diameter of the rotating-frame bending orbit (0 for synchronous circular whirl, where each
//! fibre sees a constant stress; a in both directions for a circle of radius a about its
//! mean). It is taken over [`FIBRES`] directions 22.5 degrees apart, one pass, so it is low
//! by at most 1 - cos(11.25 degrees) = 1.9 % (tested against every direction of an f64
//! series, `tests/metrics.rs`).

use std::f64::consts::FRAC_1_SQRT_2;

use serde::{Deserialize, Serialize};

use super::lanes::{LaneFloat, Lanes};
use crate::integrate::rk4::each;
use crate::model::{self, Coeffs, Params, Real, State, DIM};

/// Fibre directions of `bending_reversal`: k pi / 8, k = 0..8 (the opposite ones see the
/// same range).
pub const FIBRES: usize = 8;

/// `(cos, sin)` of the fibre directions, the f64 values every arithmetic rounds once (the
/// shader's `FIBRE_C`/`FIBRE_S` hold their f32 roundings).
pub const FIBRE_DIRS: [(f64, f64); FIBRES] = [
    (1.0, 0.0),
    (0.923_879_532_511_286_7, 0.382_683_432_365_089_8),
    (FRAC_1_SQRT_2, FRAC_1_SQRT_2),
    (0.382_683_432_365_089_8, 0.923_879_532_511_286_7),
    (0.0, 1.0),
    (-0.382_683_432_365_089_8, 0.923_879_532_511_286_7),
    (-FRAC_1_SQRT_2, FRAC_1_SQRT_2),
    (-0.923_879_532_511_286_7, 0.382_683_432_365_089_8),
];

/// Words of one lane's accumulator, in the order [`Accum::words`] gives and the shader's
/// completion record holds: the four peaks (rho_J, rho_D^2, |F|^2, |control|), the origin (xJ, yJ), this
/// period's and the total contact steps, the eight sums, the fibres' highs, then their lows.
pub const WORDS: usize = 4 + 4 + 8 + 2 * FIBRES;

/// Start value of a fibre's high (its low starts at minus this): below any bending.
const FAR: f64 = 1e30;

/// `L` lanes' accumulators in arithmetic `T`; lane `i` of each field is lane `i`'s. The
/// shader's `Metrics` holds the same fields as `vec4`s.
#[derive(Debug, Clone, Copy)]
pub struct Accum<T, const L: usize> {
    /// Largest rho_J, rho_D^2, |(FX, FY)|^2 and |P x + D x'| over both axes.
    peak: [Lanes<T, L>; 4],
    /// The journal's position when recording began (the sums' origin), this period's and
    /// the completed periods' steps in contact (counted in `T`, exact per period).
    origin: [Lanes<T, L>; 4],
    /// This period's sums of u, v, xJ', yJ', u yJ', v xJ', u^2, v^2 (u = xJ - x0, v = yJ - y0).
    period: [Lanes<T, L>; 8],
    /// The completed periods' sums.
    total: [Lanes<T, L>; 8],
    high: [Lanes<T, L>; FIBRES],
    low: [Lanes<T, L>; FIBRES],
}

impl<T: LaneFloat, const L: usize> Default for Accum<T, L> {
    fn default() -> Self {
        let z = Lanes::<T, L>::splat(0.0);
        Accum {
            peak: [z; 4],
            origin: [z; 4],
            period: [z; 8],
            total: [z; 8],
            high: [Lanes::splat(-FAR); FIBRES],
            low: [Lanes::splat(FAR); FIBRES],
        }
    }
}

/// min(a, b) from `Real::max` (exact: IEEE min and max only select).
#[inline(always)]
fn min<R: Real>(a: R, b: R) -> R {
    -((-a).max(-b))
}

impl<T: LaneFloat, const L: usize> Accum<T, L> {
    /// Lane `i` begins its recorded periods at state `s`: its words start afresh, the sums
    /// about `s`'s journal position.
    pub fn start(&mut self, i: usize, s: &State<f64>) {
        let fresh = Self::default();
        for (w, f) in self.fields_mut().zip(fresh.fields()) {
            w.0[i] = f.0[i];
        }
        self.origin[0].0[i] = <T as Real>::splat(s[2]);
        self.origin[1].0[i] = <T as Real>::splat(s[3]);
    }

    fn fields(&self) -> impl Iterator<Item = &Lanes<T, L>> {
        let Accum {
            peak,
            origin,
            period,
            total,
            high,
            low,
        } = self;
        peak.iter()
            .chain(origin)
            .chain(period)
            .chain(total)
            .chain(high)
            .chain(low)
    }

    fn fields_mut(&mut self) -> impl Iterator<Item = &mut Lanes<T, L>> {
        let Accum {
            peak,
            origin,
            period,
            total,
            high,
            low,
        } = self;
        let it = peak
            .iter_mut()
            .chain(origin.iter_mut())
            .chain(period.iter_mut());
        it.chain(total.iter_mut())
            .chain(high.iter_mut())
            .chain(low.iter_mut())
    }

    /// Every lane's state `s` after a step ending at forcing phase `(cos, sin)` of Omega tau
    /// (the shaft's angle): the twin of `metrics_step` in `shaders/queue.wgsl`. Lanes that
    /// are not recording accumulate too; [`Accum::start`] clears them when they begin.
    #[inline(always)]
    pub fn step(&mut self, c: &Coeffs<Lanes<T, L>>, (cos, sin): (T, T), s: &[Lanes<T, L>; DIM]) {
        let [xd, yd, xj, yj, _, _, vxj, vyj] = *s;
        let rho = xj.mul_add(xj, yj * yj).sqrt();
        let (fx, fy) = model::magnet_force(c, xj, yj, vxj, vyj);
        let cx = c.p.mul_add(xj, c.d * vxj);
        let cy = c.p.mul_add(yj, c.d * vyj);
        let ctrl = cx.max(-cx).max(cy.max(-cy));
        let peaks = [rho, xd.mul_add(xd, yd * yd), fx.mul_add(fx, fy * fy), ctrl];
        // Written out with `each` (not a loop over the fields), so that each field's update
        // stays a whole-bundle vector operation: as a loop LLVM vectorised across the fields,
        // with gathers, and the metrics doubled a scan's time.
        each::<4>(
            #[inline(always)]
            |k| self.peak[k] = self.peak[k].max(peaks[k]),
        );
        let (one, zero) = (T::one(), T::zero());
        for i in 0..L {
            let touch = if rho.0[i] > c.clearance.0[i] {
                one
            } else {
                zero
            };
            self.origin[2].0[i] = self.origin[2].0[i] + touch;
        }
        let u = xj - self.origin[0];
        let v = yj - self.origin[1];
        let p = &mut self.period;
        p[0] = p[0] + u;
        p[1] = p[1] + v;
        p[2] = p[2] + vxj;
        p[3] = p[3] + vyj;
        p[4] = u.mul_add(vyj, p[4]);
        p[5] = v.mul_add(vxj, p[5]);
        p[6] = u.mul_add(u, p[6]);
        p[7] = v.mul_add(v, p[7]);
        let (rx, ry) = rotating_bending(&[xd, yd, xj, yj], (Lanes([cos; L]), Lanes([sin; L])));
        let (high, low) = (&mut self.high, &mut self.low);
        each::<FIBRES>(
            #[inline(always)]
            |k| {
                let (dc, ds) = FIBRE_DIRS[k];
                let f = Lanes::<T, L>::splat(dc).mul_add(rx, Lanes::splat(ds) * ry);
                high[k] = high[k].max(f);
                low[k] = min(low[k], f);
            },
        );
    }

    /// A period ended: its sums go into the totals.
    #[inline(always)]
    pub fn end_period(&mut self) {
        let z = Lanes::splat(0.0);
        self.origin[3] = self.origin[3] + self.origin[2];
        self.origin[2] = z;
        let (total, period) = (&mut self.total, &mut self.period);
        each::<8>(
            #[inline(always)]
            |k| {
                total[k] = total[k] + period[k];
                period[k] = z;
            },
        );
    }

    /// Lane `i`'s words at a period's end, in [`WORDS`] order, as f64 (exact from f32).
    pub fn words(&self, i: usize) -> [f64; WORDS] {
        let Accum {
            peak,
            origin,
            total,
            high,
            low,
            ..
        } = self;
        let all = peak
            .iter()
            .chain(origin)
            .chain(total)
            .chain(high)
            .chain(low);
        let mut out = [0.0; WORDS];
        for (o, w) in out.iter_mut().zip(all) {
            *o = w.0[i].to_f64().expect("converts");
        }
        out
    }
}

/// The shaft's bending b = (xD - xJ, yD - yJ) of positions `p = [xD, yD, xJ, yJ]` turned
/// into the frame rotating with the shaft, whose angle has `(cos, sin)`: what
/// `bending_reversal` measures and `inspect` draws.
#[inline(always)]
pub fn rotating_bending<R: Real>(p: &[R; 4], (cos, sin): (R, R)) -> (R, R) {
    let (bx, by) = (p[0] - p[2], p[1] - p[3]);
    (cos.mul_add(bx, sin * by), cos.mul_add(by, -(sin * bx)))
}

/// How the journal meets the auxiliary bearing over the recorded periods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Rub {
    None,
    /// In contact for part of the time.
    Partial,
    /// In contact at every recorded step: annular rub.
    Full,
}

/// One run's orbit metrics (model units, `shared/MODEL.md`); NaN where a value is undefined
/// (`whirl_ratio` of an orbit that does not move).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Largest journal radius rho_J (the clearance is c_a, the pole 1).
    pub journal_radius_max: f64,
    /// Share of recorded steps with rho_J > c_a (0 where K = 0: no catcher bearing).
    pub contact_share: f64,
    /// Largest normal contact force K (rho_J - c_a) (friction is mu times it).
    pub contact_force_max: f64,
    /// Angular momentum about the orbit's centroid over Omega times its variance: +1 forward
    /// synchronous circular whirl, -1 backward, 0.5 half-frequency forward.
    pub whirl_ratio: f64,
    /// Half the diameter of the shaft's bending orbit in the rotating frame: the worst
    /// fibre's alternating bending (fatigue).
    pub bending_reversal: f64,
    /// Smallest control factor of the four magnets, 1 - |P x + D x'|: below 0 the PD law
    /// asks for a negative coil current, outside the force law's validity.
    pub coil_current_min: f64,
    /// Largest magnetic bearing force |(FX, FY)|.
    pub magnet_force_max: f64,
    /// Largest disk radius rho_D.
    pub disk_radius_max: f64,
}

/// The metric columns, in file order (the `rub` label follows them).
pub const METRIC_NAMES: [&str; 8] = [
    "journal_radius_max",
    "contact_share",
    "contact_force_max",
    "whirl_ratio",
    "bending_reversal",
    "coil_current_min",
    "magnet_force_max",
    "disk_radius_max",
];

/// One line per metric: what it is, for help texts and the README.
pub const METRIC_HELP: [&str; 8] = [
    "largest journal radius rho_J (the catcher bearing is at c_a, the magnet pole at 1)",
    "share of the recorded time the journal touches the catcher bearing",
    "largest normal contact force K (rho_J - c_a) (the friction force is mu times it)",
    "whirl direction and speed: +1 forward synchronous, -1 backward, 0.5 half-frequency",
    "alternating bending of the worst shaft fibre in the rotating frame (fatigue)",
    "smallest magnet control factor 1 - |P x + D x'|; below 0 the PD law needs a negative current",
    "largest magnetic bearing force |(FX, FY)|",
    "largest disk radius rho_D",
];

/// The metrics' units, for datasets: lengths in air gaps g0, forces in m_J omega_n^2 g0.
pub const METRIC_UNITS: [&str; 8] = [
    "air gap",
    "1",
    "m_J omega_n^2 g0",
    "1",
    "air gap",
    "1",
    "m_J omega_n^2 g0",
    "air gap",
];

/// The `rub` labels as a dataset's flag meanings, in flag order 0..5.
pub const RUB_FLAGS: [&str; 5] = [
    "none",
    "partial",
    "full",
    "partial backward",
    "full backward",
];

impl Metrics {
    /// The columns of a run whose `steps` recorded steps left `words`, at `params`.
    pub fn finish(words: &[f64; WORDS], steps: u64, params: &Params) -> Metrics {
        let n = steps as f64;
        let w = |k: usize| words[k];
        let mean = |k: usize| w(8 + k) / n;
        let (mu, mv) = (mean(0), mean(1));
        let momentum = (mean(4) - mu * mean(3)) - (mean(5) - mv * mean(2));
        let variance = (mean(6) - mu * mu) + (mean(7) - mv * mv);
        let whirl = match variance > 0.0 {
            true => momentum / (params.omega * variance),
            false => f64::NAN,
        };
        let bending = (0..FIBRES)
            .map(|k| 0.5 * (w(16 + k) - w(16 + FIBRES + k)))
            .fold(0.0, f64::max);
        Metrics {
            journal_radius_max: w(0),
            // K = 0 is the rotor without a catcher bearing: nothing to touch.
            contact_share: if params.k > 0.0 { w(7) / n } else { 0.0 },
            contact_force_max: params.k * (w(0) - params.clearance).max(0.0),
            whirl_ratio: whirl,
            bending_reversal: bending,
            coil_current_min: 1.0 - w(3),
            magnet_force_max: w(2).sqrt(),
            disk_radius_max: w(1).sqrt(),
        }
    }

    /// The values in [`METRIC_NAMES`] order.
    pub fn values(&self) -> [f64; 8] {
        [
            self.journal_radius_max,
            self.contact_share,
            self.contact_force_max,
            self.whirl_ratio,
            self.bending_reversal,
            self.coil_current_min,
            self.magnet_force_max,
            self.disk_radius_max,
        ]
    }

    /// Inverse of [`Metrics::values`].
    pub fn from_values(v: [f64; 8]) -> Metrics {
        let [journal_radius_max, contact_share, contact_force_max, whirl_ratio, bending_reversal, coil_current_min, magnet_force_max, disk_radius_max] =
            v;
        Metrics {
            journal_radius_max,
            contact_share,
            contact_force_max,
            whirl_ratio,
            bending_reversal,
            coil_current_min,
            magnet_force_max,
            disk_radius_max,
        }
    }

    pub fn rub(&self) -> Rub {
        match self.contact_share {
            s if s >= 1.0 => Rub::Full,
            s if s > 0.0 => Rub::Partial,
            _ => Rub::None,
        }
    }

    /// The `rub` label: `none`, `partial` or `full`, with `backward` added when the orbit
    /// whirls backward.
    pub fn rub_label(&self) -> String {
        let base = match self.rub() {
            Rub::None => "none",
            Rub::Partial => "partial",
            Rub::Full => "full",
        };
        match self.whirl_ratio < 0.0 && self.rub() != Rub::None {
            true => format!("{base} backward"),
            false => base.to_string(),
        }
    }

    /// Whether the PD law asks for a negative coil current somewhere on the orbit.
    pub fn current_reverses(&self) -> bool {
        self.coil_current_min < 0.0
    }
}

/// A scalar stepper's accumulator and whether its point records: what `cpu-scalar`, the
/// tangent runs and `rk45` keep beside their state, in their arithmetic `T`.
#[derive(Debug, Clone)]
pub struct Recorder<T> {
    accum: Accum<T, 1>,
    coeffs: Coeffs<Lanes<T, 1>>,
    recording: bool,
}

impl<T: LaneFloat> Recorder<T> {
    pub fn new(params: &Params) -> Self {
        Recorder {
            accum: Accum::default(),
            coeffs: Coeffs::<T>::new(params).map(|x| Lanes([x])),
            recording: false,
        }
    }

    /// Whether the point's recorded periods have begun.
    pub fn recording(&self) -> bool {
        self.recording
    }

    /// The state after a step ending at phase `(cos, sin)`, while recording.
    #[inline(always)]
    pub fn step(&mut self, phase: (T, T), s: &State<T>) {
        if self.recording {
            self.accum.step(&self.coeffs, phase, &s.map(|x| Lanes([x])));
        }
    }

    /// A period ended.
    pub fn end_period(&mut self) {
        self.accum.end_period();
    }

    /// The recorded periods begin at state `s`.
    pub fn start(&mut self, s: &State<f64>) {
        self.recording = true;
        self.accum.start(0, s);
    }

    /// The metrics of `steps` recorded steps at `params`.
    pub fn finish(&self, steps: u64, params: &Params) -> Option<Metrics> {
        self.recording
            .then(|| Metrics::finish(&self.accum.words(0), steps, params))
    }
}
