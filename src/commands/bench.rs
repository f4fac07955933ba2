//! `rotorsweep bench`: every engine on the same workload, as a table or JSON.

use std::fmt::Write;

use rotorsweep::InputError;

use crate::cli::BenchArgs;

pub fn run(a: BenchArgs, out: &mut String) -> anyhow::Result<()> {
    if a.points < 4 || a.periods < 4 {
        return Err(InputError::new("bench: --points >= 4 and --periods >= 4").into());
    }
    if a.starts == 0 || a.starts as u64 > a.points / 4 {
        return Err(InputError::new(format!(
            "bench: --starts = {}: allowed 1 ..= points / 4 ({})",
            a.starts,
            a.points / 4
        ))
        .into());
    }
    let rows = rotorsweep::bench::run(a.points, a.periods, a.starts, a.no_rk45)?;
    if a.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&rows)?)?;
    } else {
        write!(out, "{}", rotorsweep::bench::markdown(&rows))?;
    }
    Ok(())
}
