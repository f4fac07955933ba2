//! `rotorsweep bench`: every engine on the same workload, as a table or JSON.

use std::fmt::Write;

use rotorsweep::jobs::bench::emulate::Simt;
use rotorsweep::InputError;

use crate::cli::BenchArgs;

pub fn run(a: BenchArgs, out: &mut String) -> anyhow::Result<()> {
    if a.emulate {
        return emulate(&a, out);
    }
    // Half the periods are recorded, so --record's limit bounds them.
    let max_periods = 2 * rotorsweep::plan::MAX_RECORD;
    if a.runs < 4 || !(4..=max_periods).contains(&a.periods) {
        return Err(InputError::new(format!(
            "bench: --runs = {}, --periods = {}: allowed --runs >= 4 and --periods 4 ..= \
             {max_periods}",
            a.runs, a.periods
        ))
        .into());
    }
    if a.starts == 0 || a.starts as u64 > a.runs / 4 {
        return Err(InputError::new(format!(
            "bench: --starts = {}: allowed 1 ..= runs / 4 ({})",
            a.starts,
            a.runs / 4
        ))
        .into());
    }
    if let Some(p) = &a.raw {
        check_new(p)?;
    }
    if a.kernel {
        return kernel(&a, out);
    }
    let skip = rotorsweep::jobs::bench::Skip {
        rk45: a.no_rk45,
        cpu: a.no_cpu,
    };
    let rows = rotorsweep::jobs::bench::run(a.runs, a.periods, a.starts, skip)?;
    if let Some(p) = &a.raw {
        rotorsweep::outputs::write_durable(p, &rotorsweep::jobs::bench::raw_csv(&rows)?)?;
    }
    if a.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&rows)?)?;
    } else {
        write!(out, "{}", rotorsweep::jobs::bench::markdown(&rows))?;
    }
    Ok(())
}

/// `bench --kernel`: the GPU kernel's steady-state rate, each row printed as it is measured
/// (on stdout at once, so a record cut short keeps the rows it has).
fn kernel(a: &BenchArgs, out: &mut String) -> anyhow::Result<()> {
    use rotorsweep::engine::gpu::queue::MAX_LANES;
    use rotorsweep::jobs::bench::kernel;
    if let Some(&n) = a.lanes.iter().find(|&&n| !(1..=MAX_LANES).contains(&n)) {
        return Err(InputError::new(format!("bench --lanes {n}: allowed 1..={MAX_LANES}")).into());
    }
    if a.starts != 1 {
        return Err(
            InputError::new("bench --kernel: --starts is not used (one start a point)").into(),
        );
    }
    let mut stdout = std::io::stdout();
    let json = a.json;
    let mut each = |r: &kernel::KernelRow| {
        use std::io::Write;
        if !json {
            let _ = stdout.write_all(kernel::markdown_row(r).as_bytes());
            let _ = stdout.flush();
        }
    };
    if !json {
        print!("{}", kernel::markdown_header());
    }
    let rows = kernel::run(a.runs, a.periods, &a.lanes, &mut each)?;
    if json {
        writeln!(out, "{}", serde_json::to_string_pretty(&rows)?)?;
    }
    Ok(())
}

/// `--raw FILE` must be a new file in an existing directory (checked before the bench runs).
fn check_new(p: &std::path::Path) -> Result<(), InputError> {
    let dir = match p.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => std::path::Path::new("."),
    };
    if std::fs::symlink_metadata(p).is_ok() {
        return Err(InputError::new(format!(
            "--raw {}: exists; give a new file",
            p.display()
        )));
    }
    if !dir.is_dir() {
        return Err(InputError::new(format!(
            "--raw {}: no directory {}",
            p.display(),
            dir.display()
        )));
    }
    Ok(())
}

/// `bench --emulate`: the schedule of a big map on a device of many lanes, no integration.
fn emulate(a: &BenchArgs, out: &mut String) -> anyhow::Result<()> {
    let bad = |flag: &str, v: u64, lo: u64, hi: u64| {
        InputError::new(format!("bench {flag} {v}: allowed {lo}..={hi}"))
    };
    if !(64..=1 << 24).contains(&a.lanes_in_flight) {
        return Err(bad("--lanes-in-flight", a.lanes_in_flight as u64, 64, 1 << 24).into());
    }
    if !(2..=4096).contains(&a.grid) {
        return Err(bad("--grid", a.grid as u64, 2, 4096).into());
    }
    if !(1..=1 << 24).contains(&a.tile_points) {
        return Err(bad("--tile-points", a.tile_points, 1, 1 << 24).into());
    }
    if let Some(k) = a.sample_early_exit {
        if !(2..=a.grid).contains(&k) {
            return Err(bad("--sample-early-exit", k as u64, 2, a.grid as u64).into());
        }
    }
    if !(1..=128).contains(&a.subgroup) {
        return Err(bad("--subgroup", a.subgroup as u64, 1, 128).into());
    }
    if !(0.0..=100.0).contains(&a.period_end_steps) {
        return Err(InputError::new(format!(
            "bench --period-end-steps {}: allowed 0..=100",
            a.period_end_steps
        ))
        .into());
    }
    let simt = Simt {
        subgroup: a.subgroup,
        period_end_steps: a.period_end_steps,
    };
    let rows = rotorsweep::jobs::bench::emulate(
        a.grid,
        a.lanes_in_flight,
        a.tile_points,
        a.sample_early_exit,
        simt,
    )?;
    if a.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&rows)?)?;
    } else {
        write!(out, "{}", rotorsweep::jobs::bench::emulated_markdown(&rows))?;
    }
    Ok(())
}
