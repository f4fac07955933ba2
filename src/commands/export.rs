//! `rotorsweep export DIR --format netcdf|zarr [--out PATH]`: a finished scan as a dataset.

use std::fmt::Write;

use rotorsweep::jobs::export::OutKind;
use rotorsweep::jobs::scandir::{ScanDir, Scope};
use rotorsweep::outputs::{HITS, HITS_PARQUET, SCAN_NC, SCAN_ZARR};
use rotorsweep::InputError;

use crate::cli::ExportArgs;

pub fn run(a: ExportArgs, out: &mut String) -> anyhow::Result<()> {
    if a.hits.is_some() {
        return hits(a, out);
    }
    let zarr = a.format == "zarr";
    let default = if zarr { SCAN_ZARR } else { SCAN_NC };
    let path = a.out.clone().unwrap_or_else(|| a.dir.join(default));
    let kind = if zarr { OutKind::Zarr } else { OutKind::NetCdf };
    rotorsweep::jobs::export::check_out(&a.dir, &path, kind, a.force)?;
    let ds = if zarr {
        rotorsweep::jobs::export::export_zarr(&a.dir, &path)?
    } else {
        rotorsweep::jobs::export::export_netcdf(&a.dir, &path)?
    };
    let dims: Vec<String> = ds.dims.iter().map(|(n, l)| format!("{n} {l}")).collect();
    let vars: Vec<&str> = ds.vars.iter().map(|v| v.name.as_str()).collect();
    let open = if zarr { "open_zarr" } else { "open_dataset" };
    writeln!(out, "dataset:  {} ({})", path.display(), dims.join(" x "))?;
    writeln!(out, "vars:     {}", vars.join(", "))?;
    writeln!(out, "open:     xarray.{open}(\"{}\")", path.display())?;
    Ok(())
}

/// `--hits parquet`: DIR/hits.mcap as one Parquet row per hit.
fn hits(a: ExportArgs, out: &mut String) -> anyhow::Result<()> {
    let path = a.out.clone().unwrap_or_else(|| a.dir.join(HITS_PARQUET));
    rotorsweep::jobs::export::check_out(&a.dir, &path, OutKind::HitsParquet, a.force)?;
    let mcap = a.dir.join(HITS);
    if !mcap.exists() {
        let m = format!(
            "--hits parquet: {} does not exist (scanned with --no-hits?)",
            mcap.display()
        );
        return Err(InputError::new(m).into());
    }
    let plan = ScanDir::open(&a.dir, "export", Scope::Whole)?.plan;
    let n = rotorsweep::jobs::export::write_hits(&plan, &mcap, &path)?;
    writeln!(out, "hits:     {} ({n} rows)", path.display())?;
    writeln!(out, "open:     pandas.read_parquet(\"{}\")", path.display())?;
    Ok(())
}
