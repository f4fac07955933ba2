//! `rotorsweep inspect`: one parameter point in detail, the three views the seed uses to tell
//! a long period from chaos: the orbits of journal and disk after the transient (with the
//! auxiliary bearing's clearance circle), the Poincaré map (section hits in the xJ–yJ plane),
//! and the power spectrum of xJ (Hann window, frequency in units of the forcing frequency,
//! log amplitude). The time series goes to `timeseries.csv`.
//!
//! Integration is the `cpu` engine's fixed-step RK4 in f64 through the one point driver
//! ([`crate::engine::run`]), so the section hits are the ones a scan of the same point
//! records.

use std::io::Write;
use std::path::Path;

use anyhow::Context;
use plotters::prelude::*;
use rustfft::{num_complex::Complex, FftPlanner};

use crate::classify::{run_class, Class};
use crate::engine::cpu::ScalarRk4;
use crate::engine::run::{drive_observed, StepObserver};
use crate::model::{self, Params, State};
use crate::outputs::{INSPECT_PNG, TIMESERIES};
use crate::plan::Numerics;
use crate::sink::png::init_fonts;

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

/// Integrate one point through the point driver: `numerics.transient` periods unrecorded,
/// then `numerics.record` periods recorded at every step; classified with `numerics`.
pub fn inspect_point(params: &Params, initial: State<f64>, numerics: &Numerics) -> Inspection {
    let mut stepper = ScalarRk4::<f64>::new(params, numerics.max_step, initial);
    let (n, h) = (stepper.n(), stepper.h());
    let mut series = Series(Vec::new());
    let run = drive_observed(numerics, &mut stepper, &mut series)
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

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("drawing: {e:?}")
}

/// Write `timeseries.csv` and `inspect.png` into `out`.
pub fn write_outputs(
    params: &Params,
    ins: &Inspection,
    transient: u32,
    out: &Path,
) -> anyhow::Result<()> {
    write_timeseries(params, ins, transient, &out.join(TIMESERIES))?;
    draw_figure(params, ins, transient, &out.join(INSPECT_PNG))
}

/// `timeseries.csv`: time and state of every recorded step.
fn write_timeseries(
    params: &Params,
    ins: &Inspection,
    transient: u32,
    path: &Path,
) -> anyhow::Result<()> {
    let mut w = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
    );
    writeln!(w, "tau,{}", model::STATE_NAMES.join(","))?;
    let t0 = transient as f64 * params.period();
    for (i, s) in ins.series.iter().enumerate() {
        write!(w, "{}", t0 + i as f64 * ins.h)?;
        for v in s {
            write!(w, ",{v}")?;
        }
        writeln!(w)?;
    }
    w.flush()?;
    Ok(())
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// `inspect.png`: title, parameters, and the four panels.
fn draw_figure(
    params: &Params,
    ins: &Inspection,
    transient: u32,
    path: &Path,
) -> anyhow::Result<()> {
    init_fonts();
    let root = BitMapBackend::new(path, (1400, 1100)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (top, bottom) = root.split_vertically(60);
    top.draw(&Text::new(
        format!(
            "omega={} mu={} k={}: {} (N = {} steps/period, {} periods after {} transient)",
            params.omega,
            params.mu,
            params.k,
            match ins.class {
                Class::Periodic(p) => format!("period {p}"),
                Class::NonSync => "non-synchronous".into(),
                Class::Diverged => "diverged".into(),
            },
            ins.n,
            ins.hits.len(),
            transient
        ),
        (20, 8),
        ("sans-serif", 22),
    ))
    .map_err(err)?;
    top.draw(&Text::new(
        fixed_params_caption_for(params),
        (20, 38),
        ("sans-serif", 13),
    ))
    .map_err(err)?;
    let panels = bottom.split_evenly((2, 2));
    let c = params.clearance;
    let journal = "Journal orbit (xJ, yJ)";
    orbit_panel(&panels[0], journal, (2, 3), &ins.series, false, c)?;
    orbit_panel(
        &panels[1],
        "Disk orbit (xD, yD)",
        (0, 1),
        &ins.series,
        false,
        c,
    )?;
    let poincare = "Poincare map: section hits (xJ, yJ)";
    orbit_panel(&panels[2], poincare, (2, 3), &ins.hits, true, c)?;
    spectrum_panel(&panels[3], &ins.spectrum)?;
    root.present().map_err(err)?;
    Ok(())
}

/// An orbit (a line through `pts`, or dots) in state coordinates `(ix, iy)`, with the
/// auxiliary bearing's clearance circle of radius `c`.
fn orbit_panel(
    area: &Area,
    title: &str,
    (ix, iy): (usize, usize),
    pts: &[State<f64>],
    dots: bool,
    c: f64,
) -> anyhow::Result<()> {
    let circle: Vec<(f64, f64)> = (0..=360)
        .map(|d| {
            let a = (d as f64).to_radians();
            (c * a.cos(), c * a.sin())
        })
        .collect();
    let lim = pts
        .iter()
        .flat_map(|s| [s[ix].abs(), s[iy].abs()])
        .fold(c * 1.1, f64::max)
        * 1.05;
    let mut ch = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(-lim..lim, -lim..lim)
        .map_err(err)?;
    ch.configure_mesh()
        .disable_mesh()
        .x_desc(model::STATE_NAMES[ix])
        .y_desc(model::STATE_NAMES[iy])
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    let orange = RGBColor(0xD5, 0x5E, 0x00);
    ch.draw_series(LineSeries::new(circle, orange.stroke_width(2)))
        .map_err(err)?
        .label(format!("auxiliary bearing clearance {c}"))
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], orange));
    if dots {
        ch.draw_series(
            pts.iter()
                .map(|s| Circle::new((s[ix], s[iy]), 2, BLACK.filled())),
        )
        .map_err(err)?;
    } else {
        ch.draw_series(LineSeries::new(
            pts.iter().map(|s| (s[ix], s[iy])),
            BLACK.mix(0.5),
        ))
        .map_err(err)?;
    }
    ch.configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .draw()
        .map_err(err)?;
    Ok(())
}

/// The spectrum of xJ up to 3 times the forcing frequency, log amplitude.
fn spectrum_panel(area: &Area, spectrum: &[(f64, f64)]) -> anyhow::Result<()> {
    let fmax = 3.0;
    let spec: Vec<(f64, f64)> = spectrum
        .iter()
        .filter(|(f, _)| *f <= fmax)
        .map(|&(f, a)| (f, a.max(1e-12).log10()))
        .collect();
    let (lo, hi) = spec
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &(_, a)| {
            (l.min(a), h.max(a))
        });
    let (lo, hi) = if lo.is_finite() {
        ((lo - 0.5).max(hi - 9.0), hi + 0.5)
    } else {
        (-12.0, 0.0)
    };
    let mut ch = ChartBuilder::on(area)
        .caption("Spectrum of xJ (Hann window)", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..fmax, lo..hi)
        .map_err(err)?;
    ch.configure_mesh()
        .disable_mesh()
        .x_desc("frequency / forcing frequency")
        .y_desc("log10 amplitude")
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    ch.draw_series(LineSeries::new(spec.iter().copied(), BLUE))
        .map_err(err)?;
    Ok(())
}

fn fixed_params_caption_for(p: &Params) -> String {
    crate::model::PARAM_NAMES
        .iter()
        .enumerate()
        .map(|(i, n)| format!("{n}={}", p.get(i)))
        .collect::<Vec<_>>()
        .join("  ")
}
