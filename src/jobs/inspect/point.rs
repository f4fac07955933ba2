//! One point integrated in detail for `inspect`: every RK4 step of the recorded periods kept
//! (through the one point driver, [`crate::engine::run`]), its period class, the section
//! hits and the spectrum of xJ.

use rustfft::{num_complex::Complex, FftPlanner};

use crate::classify::{run_class, Class};
use crate::engine::cpu::ScalarRk4;
use crate::engine::metrics::Metrics;
use crate::engine::run::{drive_observed, StepObserver};

use crate::model::{Params, State};
use crate::plan::Numerics;

/// What an inspection found.
#[derive(Debug, Clone)]
pub struct Inspection {
    pub class: Class,
    /// Steps per forcing period.
    pub n: u32,
    /// Section hits after the transient.
    pub hits: Vec<State<f64>>,
    /// Every step after the transient (`n * periods + 1` states, fewer if diverged).
    pub series: Vec<State<f64>>,
    /// (frequency / forcing frequency, amplitude) of xJ.
    pub spectrum: Vec<(f64, f64)>,
    /// Step size.
    pub h: f64,
    pub diverged: bool,
    /// Largest Lyapunov exponent (1/tau) when asked for: `Some(None)` if none (diverged).
    pub lyapunov: Option<Option<f64>>,
    /// The precision integrated in ("f64", "f32").
    pub precision: &'static str,
    /// The orbit metrics of the recorded periods, as a scan's row has them; none when
    /// diverged.
    pub metrics: Option<Metrics>,
}

/// The time series of the recorded periods: their first state, then every step's.
struct Series(Vec<State<f64>>);

impl StepObserver for Series {
    fn period_start(&mut self, _lane: usize, s: &State<f64>) {
        if self.0.is_empty() {
            self.0.push(*s);
        }
    }
    fn step(&mut self, _lane: usize, s: &State<f64>) {
        self.0.push(*s);
    }
}

/// Integrate one point through the point driver in precision `T`: `numerics.transient`
/// periods unrecorded, then `numerics.record` periods recorded at every step; classified
/// with `numerics`.
pub fn inspect_point<T: crate::engine::simd::LaneFloat>(
    params: &Params,
    initial: State<f64>,
    numerics: &Numerics,
) -> Inspection {
    let mut stepper = ScalarRk4::<T>::new(params, numerics.max_step, initial);
    let (n, h) = (stepper.n(), stepper.h());
    let mut series = Series(Vec::new());
    let (_, run) = drive_observed(numerics, &mut stepper, &mut series)
        .pop()
        .expect("one lane");
    let diverged = run.diverged_at.is_some();
    let series = series.0;
    let spectrum = if diverged {
        Vec::new()
    } else {
        spectrum_xj(&series[..series.len() - 1], numerics.record)
    };
    Inspection {
        class: run_class(&run, numerics),
        metrics: run.metrics,
        n,
        hits: run.hits,
        series,
        spectrum,
        h,
        diverged,
        lyapunov: None,
        precision: if std::mem::size_of::<T>() == 4 {
            "f32"
        } else {
            "f64"
        },
    }
}

/// One-sided amplitude spectrum of xJ over a whole number of forcing periods, with a Hann
/// window; bin k is k / periods times the forcing frequency.
fn spectrum_xj(series: &[State<f64>], periods: u32) -> Vec<(f64, f64)> {
    let n = series.len();
    if n < 4 {
        return Vec::new();
    }
    let mean = series.iter().map(|s| s[2]).sum::<f64>() / n as f64;
    let mut buf: Vec<Complex<f64>> = series
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let w = 0.5 - 0.5 * (std::f64::consts::TAU * i as f64 / n as f64).cos();
            Complex::new((s[2] - mean) * w, 0.0)
        })
        .collect();
    FftPlanner::new().plan_fft_forward(n).process(&mut buf);
    // Hann's coherent gain is 1/2: scale so a sinusoid of amplitude A reads A.
    (1..n / 2)
        .map(|k| (k as f64 / periods as f64, 4.0 * buf[k].norm() / n as f64))
        .collect()
}
