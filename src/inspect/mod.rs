//! `rotorsweep inspect`: one parameter point in detail, the three views the seed uses to tell
//! a long period from chaos: the orbits of journal and disk after the transient (with the
//! auxiliary bearing's clearance circle), the Poincaré map (section hits in the xJ–yJ plane),
//! and the power spectrum of xJ (Hann window, frequency in units of the forcing frequency,
//! log amplitude), drawn by [`figure`]. With `--timeseries` the time series goes to
//! `timeseries.csv`. [`cell`] finds a finished scan's cell (`inspect DIR --point N` or
//! `--at omega=..,k=..`) with the state its run started from, so the cell is rerun exactly.
//!
//! Integration is fixed-step RK4 through the one point driver ([`crate::engine::run`]), in
//! the precision of the scan being reproduced (f64 alone), so the section hits are the ones
//! a scan of the same point records.

pub mod cell;
pub mod figure;

use std::io::Write;
use std::path::{Path, PathBuf};

use rustfft::{num_complex::Complex, FftPlanner};

use crate::classify::{run_class, Class};
use crate::engine::cpu::ScalarRk4;
use crate::engine::run::{drive_observed, StepObserver};
use num_traits::Float;

use crate::model::{self, Params, Real, State};
use crate::outputs::{INSPECT_PNG, TIMESERIES};
use crate::plan::Numerics;
use crate::sink::figure::Look;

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
pub fn inspect_point<T: Float + Real>(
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

/// What `write_outputs` writes besides the figure, and how the figure looks.
pub struct OutputOptions<'a> {
    /// Write `timeseries.csv` too.
    pub timeseries: bool,
    pub look: &'a Look,
    /// Where the point comes from (a scan cell), for the figure's subtitle.
    pub origin: Option<String>,
}

/// Write `inspect.png` and `inspect.svg` (and with `timeseries`, `timeseries.csv`) into
/// `out`; returns the files written.
pub fn write_outputs(
    params: &Params,
    ins: &Inspection,
    transient: u32,
    out: &Path,
    o: &OutputOptions,
) -> anyhow::Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    if o.timeseries {
        let path = out.join(TIMESERIES);
        write_timeseries(params, ins, transient, &path)?;
        written.push(path);
    }
    let fig = figure::InspectFigure {
        params,
        ins,
        transient,
        origin: o.origin.as_deref(),
    };
    written.extend(crate::sink::figure::save(
        &fig,
        o.look,
        &out.join(INSPECT_PNG),
    )?);
    Ok(written)
}

/// `timeseries.csv`: time and state of every recorded step, written durably.
fn write_timeseries(
    params: &Params,
    ins: &Inspection,
    transient: u32,
    path: &Path,
) -> anyhow::Result<()> {
    let mut w = Vec::with_capacity(ins.series.len() * 160);
    writeln!(w, "tau,{}", model::STATE_NAMES.join(","))?;
    let t0 = transient as f64 * params.period();
    for (i, s) in ins.series.iter().enumerate() {
        write!(w, "{}", t0 + i as f64 * ins.h)?;
        for v in s {
            write!(w, ",{v}")?;
        }
        writeln!(w)?;
    }
    crate::outputs::write_durable(path, &w)
}
