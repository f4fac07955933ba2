//! `rotorsweep bench`: every engine on the same workload, as a table or JSON.

use rotorsweep::InputError;

use crate::cli::BenchArgs;

pub fn run(a: BenchArgs) -> anyhow::Result<()> {
    if a.points < 4 || a.periods < 4 {
        return Err(InputError::new("bench: --points >= 4 and --periods >= 4").into());
    }
    let rows = rotorsweep::bench::run(a.points, a.periods, a.no_rk45)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        print!("{}", rotorsweep::bench::markdown(&rows));
    }
    Ok(())
}
