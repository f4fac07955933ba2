//! `rotorsweep export DIR --format netcdf [--out FILE]`: a finished scan as a dataset.

use std::fmt::Write;

use rotorsweep::outputs::SCAN_NC;
use rotorsweep::InputError;

use crate::cli::ExportArgs;

pub fn run(a: ExportArgs, out: &mut String) -> anyhow::Result<()> {
    let path = a.out.clone().unwrap_or_else(|| a.dir.join(SCAN_NC));
    if path.exists() && !a.force {
        let m = format!(
            "--out {}: exists; pass --force to overwrite it",
            path.display()
        );
        return Err(InputError::new(m).into());
    }
    let e = rotorsweep::export::export_netcdf(&a.dir, &path)?;
    let dims: Vec<String> = e.dims.iter().map(|(n, l)| format!("{n} {l}")).collect();
    writeln!(out, "dataset:  {} ({})", e.path.display(), dims.join(" x "))?;
    writeln!(out, "vars:     {}", e.variables.join(", "))?;
    writeln!(
        out,
        "open:     xarray.open_dataset(\"{}\")",
        e.path.display()
    )?;
    Ok(())
}
