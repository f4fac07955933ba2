//! `rotorsweep inspect`: one point in detail (orbits, Poincaré map, spectrum, optionally the
//! time series), given by its parameters or as a cell of a finished scan.

use std::fmt::Write;
use std::path::Path;

use rotorsweep::classify::{refined_class, Class};
use rotorsweep::integrate::rk4::steps_per_period;
use rotorsweep::jobs::inspect::cell::{locate, Cell, Select, Which};
use rotorsweep::jobs::inspect::{self, Inspection, OutputOptions};
use rotorsweep::model::{Params, State};
use rotorsweep::plan::{check_initial, parse_initial, Numerics, Plan};
use rotorsweep::{engine, InputError};

use crate::cli::settings::{NumericsSettings, DEFAULT_INITIAL};
use crate::cli::InspectArgs;

/// Most bytes of the every-step time series `inspect` holds.
const MAX_SERIES_BYTES: u64 = 4 << 30;

/// Recorded periods when neither `--record` nor a scan says.
const DEFAULT_PERIODS: u32 = 256;

/// The time series holds every recorded step: N x periods states of 64 bytes.
fn check_series_memory(p: &Params, n: &Numerics) -> Result<(), InputError> {
    let steps = steps_per_period(p.period(), n.max_step) as u128 * n.record as u128;
    let bytes = steps * 64;
    if bytes > MAX_SERIES_BYTES as u128 {
        return Err(InputError::new(format!(
            "--record = {}: the time series of {steps} steps would take {:.1} GiB; at most {} \
             GiB allowed (lower --record, or raise --max-step)",
            n.record,
            bytes as f64 / (1u64 << 30) as f64,
            MAX_SERIES_BYTES >> 30
        )));
    }
    Ok(())
}

/// What to integrate: parameters, start, numerics, precision, and the scan cell if any.
struct Target {
    params: Params,
    start: State<f64>,
    numerics: Numerics,
    cell: Option<Cell>,
}

pub fn run(a: InspectArgs, out: &mut String) -> anyhow::Result<()> {
    let look = a.figure.look()?;
    let t = match &a.dir {
        Some(dir) => of_cell(&a, dir)?,
        None => of_flags(&a)?,
    };
    check_series_memory(&t.params, &t.numerics)?;
    let inputs: Vec<&std::path::Path> = a.dir.iter().map(|d| d.as_path()).collect();
    let _lock = rotorsweep::jobs::scandir::prepare_out_dir(&a.out, a.force, "inspect", &inputs)?;
    let f32 = t.cell.as_ref().is_some_and(|c| c.f32);
    let mut ins = match f32 {
        true => inspect::inspect_point::<f32>(&t.params, t.start, &t.numerics),
        false => inspect::inspect_point::<f64>(&t.params, t.start, &t.numerics),
    };
    if a.numerics.lyapunov {
        // The tangent run repeats the integration with dual numbers (same hits, bit for bit).
        let mut lp = Plan::new(Vec::new());
        lp.numerics = Numerics {
            lyapunov: true,
            ..t.numerics
        };
        let stop = engine::Stop::default();
        ins.lyapunov =
            Some(engine::cpu::run_point_tangent(&lp, &t.params, t.start, &stop).lyapunov);
    }
    let opts = OutputOptions {
        timeseries: a.timeseries,
        look: &look,
        origin: t.cell.as_ref().map(|c| c.origin.clone()),
        chaos_threshold: t.numerics.chaos_threshold,
    };
    let written = inspect::write_outputs(&t.params, &ins, t.numerics.transient, &a.out, &opts)?;
    report(out, &t, &ins)?;
    for f in written {
        writeln!(out, "wrote     {}", f.display())?;
    }
    Ok(())
}

/// The point of `--set` and `--initial`.
fn of_flags(a: &InspectArgs) -> anyhow::Result<Target> {
    let initial = parse_initial(&a.model.initial)?;
    check_initial(&initial)?;
    let periods = a.record.unwrap_or(DEFAULT_PERIODS);
    let n = a.numerics.numerics(periods);
    // Periods above the recorded ones are simply not found, as a scan's would not be.
    Numerics {
        record: periods.max(a.numerics.max_period + 1),
        ..n
    }
    .validate()?;
    let mut p = Plan::new(Vec::new()).params;
    for (idx, v) in rotorsweep::plan::parse_sets(&a.model.set)? {
        p.set(idx, v);
    }
    if periods < 2 {
        return Err(InputError::new("--record: allowed >= 2").into());
    }
    p.validate()?;
    n.check_steps(p.omega)?;
    Ok(Target {
        params: p,
        start: initial,
        numerics: n,
        cell: None,
    })
}

/// A cell of scan `dir`: its parameters, start and numerics come from the scan, so the
/// flags that would set them are refused rather than silently ignored.
fn of_cell(a: &InspectArgs, dir: &Path) -> anyhow::Result<Target> {
    let d = NumericsSettings::default();
    let n = &a.numerics;
    let refused = [
        (!a.model.set.is_empty(), "--set"),
        (a.model.initial != *DEFAULT_INITIAL, "--initial"),
        (
            (n.transient, n.max_step, n.tol, n.max_period)
                != (d.transient, d.max_step, d.tol, d.max_period),
            "--transient/--max-step/--tol/--max-period",
        ),
        (n.chaos_threshold != d.chaos_threshold, "--chaos-threshold"),
        (a.record.is_some(), "--record"),
    ];
    if let Some((_, flag)) = refused.iter().find(|(given, _)| *given) {
        return Err(InputError::new(format!(
            "{flag}: not with a scan directory (the cell's parameters, start and numerics \
             come from {})",
            dir.display()
        ))
        .into());
    }
    let select = match (&a.point, &a.at) {
        (Some(p), _) => Select::Point(*p),
        (None, Some(at)) => Select::At(parse_at(at)?),
        (None, None) => {
            return Err(InputError::new(format!(
                "inspect {}: which cell? give --point N or --at NAME=V,...",
                dir.display()
            ))
            .into())
        }
    };
    let which = Which {
        backward: a.direction == "backward",
        start: a.start,
        attractor: a.attractor,
    };
    let cell = locate(dir, &select, which)?;
    Ok(Target {
        params: cell.params,
        start: cell.start,
        numerics: cell.numerics,
        cell: Some(cell),
    })
}

/// `omega=2.31,k=1.2` for `--at`.
fn parse_at(text: &str) -> Result<Vec<(String, f64)>, InputError> {
    text.split(',')
        .map(|part| {
            let (n, v) = part.split_once('=').unwrap_or((part, ""));
            match v.trim().parse::<f64>() {
                Ok(v) if v.is_finite() => Ok((n.trim().to_string(), v)),
                _ => Err(InputError::new(format!(
                    "--at '{text}': '{part}' is not NAME=VALUE with a finite value"
                ))),
            }
        })
        .collect()
}

/// The report on stdout: the point, its class (and the scan's, for a cell), the exponent.
fn report(out: &mut String, t: &Target, ins: &Inspection) -> anyhow::Result<()> {
    let p = &t.params;
    writeln!(out, "point:    omega={} mu={} k={}", p.omega, p.mu, p.k)?;
    if let Some(c) = &t.cell {
        writeln!(out, "cell:     {}", c.origin)?;
    }
    writeln!(
        out,
        "class:    {} ({} hits after {} transient periods, {} RK4)",
        ins.class,
        ins.hits.len(),
        t.numerics.transient,
        ins.precision
    )?;
    if let Some(c) = &t.cell {
        let same = Class::from_code(c.code) == ins.class;
        let verdict = if same { "same" } else { "DIFFERENT" };
        writeln!(out, "scan:     {} ({verdict})", Class::from_code(c.code))?;
    }
    match ins.lyapunov {
        Some(Some(l)) => writeln!(
            out,
            "lyapunov: {l:.6} per unit tau ({})",
            refined_class(ins.class, Some(l), t.numerics.chaos_threshold)
        )?,
        Some(None) => writeln!(out, "lyapunov: none (diverged)")?,
        None => {}
    }
    if let (Class::Periodic(period), Some(s)) = (ins.class, ins.hits.last()) {
        floquet_report(out, t, period, s)?;
    }
    Ok(())
}

/// Four decimals, or two significant digits where that would print a zero.
fn number(x: f64) -> String {
    match x.abs() >= 1e-3 || x == 0.0 {
        true => format!("{x:.4}"),
        false => format!("{x:.1e}"),
    }
}

/// The Floquet multipliers of a periodic point's p-period map, from its last section hit
/// (`rotorsweep::floquet`: the monodromy in f64 by dual numbers).
fn floquet_report(out: &mut String, t: &Target, period: u32, s: &State<f64>) -> anyhow::Result<()> {
    use rotorsweep::floquet::{monodromy, Floquet};
    let Some((m, _)) = monodromy(&t.params, t.numerics.max_step, s, period) else {
        return Ok(());
    };
    let f = Floquet::of(&m);
    let mu = f.leading();
    let kind = match mu.im.abs() < 1e-9 {
        true => "real",
        false => "a complex pair",
    };
    let all: Vec<String> = f
        .multipliers
        .iter()
        .filter(|z| z.im >= 0.0)
        .map(|z| match z.im.abs() < 1e-9 {
            true => number(z.re),
            false => format!("{}±{}i", number(z.re), number(z.im)),
        })
        .collect();
    writeln!(
        out,
        "floquet:  largest |multiplier| {:.4} ({kind}), stability margin {:.4}, of the \
         {period}-period map; all: {}",
        f.modulus(),
        f.stability_margin(),
        all.join(", ")
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn at_parses_and_rejects() {
        let v = super::parse_at("omega=2.5,k=1").unwrap();
        assert_eq!(v, [("omega".to_string(), 2.5), ("k".to_string(), 1.0)]);
        for bad in ["omega", "omega=", "k=nan", "k=1,,"] {
            assert!(super::parse_at(bad).is_err(), "{bad}");
        }
    }
}
