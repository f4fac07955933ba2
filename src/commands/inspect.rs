//! `rotorsweep inspect`: one point in detail (orbits, Poincaré map, spectrum, time series).

use std::fmt::Write;

use rotorsweep::classify::refined_class;
use rotorsweep::integrate::rk4::steps_per_period;
use rotorsweep::model::Params;
use rotorsweep::outputs::{INSPECT_PNG, TIMESERIES};
use rotorsweep::plan::{check_initial, parse_initial, parse_set, Numerics, Plan};
use rotorsweep::{engine, inspect, scan, InputError};

use crate::cli::InspectArgs;

/// Most bytes of the every-step time series `inspect` holds.
const MAX_SERIES_BYTES: u64 = 4 << 30;

/// The time series holds every recorded step: N x periods states of 64 bytes.
fn check_series_memory(p: &Params, n: &Numerics) -> Result<(), InputError> {
    let steps = steps_per_period(p.period(), n.max_step) as u128 * n.record as u128;
    let bytes = steps * 64;
    if bytes > MAX_SERIES_BYTES as u128 {
        return Err(InputError::new(format!(
            "--periods = {}: the time series of {steps} steps would take {:.1} GiB; at most {} \
             GiB allowed (lower --periods, or raise --max-step)",
            n.record,
            bytes as f64 / (1u64 << 30) as f64,
            MAX_SERIES_BYTES >> 30
        )));
    }
    Ok(())
}

pub fn run(a: InspectArgs, out: &mut String) -> anyhow::Result<()> {
    let initial = parse_initial(&a.initial)?;
    check_initial(&initial)?;
    let n = a.period.numerics(a.periods);
    // Periods above the recorded ones are simply not found, as a scan's would not be.
    Numerics {
        record: a.periods.max(a.period.max_period + 1),
        ..n
    }
    .validate()?;
    let mut p = Plan::new(Vec::new()).params;
    for s in &a.sets {
        let (idx, v) = parse_set(s)?;
        p.set(idx, v);
    }
    if a.periods < 2 {
        return Err(InputError::new("--periods: allowed >= 2").into());
    }
    p.validate()?;
    n.check_steps(p.omega)?;
    check_series_memory(&p, &n)?;
    let _lock = scan::prepare_out_dir(&a.out, a.force, "inspect")?;
    let ins = inspect::inspect_point(&p, initial, &n);
    inspect::write_outputs(&p, &ins, n.transient, &a.out)?;
    writeln!(out, "point:    omega={} mu={} k={}", p.omega, p.mu, p.k)?;
    writeln!(
        out,
        "class:    {:?} ({} hits after {} transient periods)",
        ins.class,
        ins.hits.len(),
        n.transient
    )?;
    if a.lyapunov {
        // The tangent run repeats the integration with dual numbers (same hits, bit for bit).
        let mut lp = Plan::new(Vec::new());
        lp.numerics = Numerics {
            lyapunov: true,
            ..n
        };
        let run = engine::cpu::run_point_tangent(&lp, &p, initial);
        match run.lyapunov {
            Some(l) => writeln!(
                out,
                "lyapunov: {l:.6} per unit tau ({})",
                refined_class(ins.class, Some(l), lp.numerics.chaos_threshold)
            )?,
            None => writeln!(out, "lyapunov: none (diverged)")?,
        }
    }
    writeln!(out, "figure:   {}", a.out.join(INSPECT_PNG).display())?;
    writeln!(out, "series:   {}", a.out.join(TIMESERIES).display())?;
    Ok(())
}
