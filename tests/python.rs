//! The README's Python recipes against a real scan: pandas and pyarrow read
//! `summary.parquet`, polars too, and xarray opens `export`'s Zarr store (and the NetCDF file
//! in a build with `--features netcdf`); `docs/python/check_outputs.py` checks every value
//! against `summary.csv`. Without the modules the test is reported ignored, with the
//! reason (`common::harness`; CI requires them).

use std::process::Command;

mod common;
use common::rotorsweep_ok;

fn pandas_polars_and_xarray_read_the_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("scan");
    let o = out.to_str().unwrap();
    rotorsweep_ok(&[
        "scan",
        "--axis",
        "omega=0.5:3:12",
        "--axis",
        "k=0:5:9",
        "--lyapunov",
        "--transient",
        "60",
        "--record",
        "40",
        "--engine",
        "cpu",
        "--out",
        o,
        "--quiet",
    ]);
    rotorsweep_ok(&["export", o, "--format", "zarr"]);
    rotorsweep_ok(&["export", o, "--hits", "parquet"]);
    if cfg!(feature = "netcdf") {
        rotorsweep_ok(&["export", o, "--format", "netcdf"]);
    }
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/python/check_outputs.py");
    let r = Command::new("python3").arg(script).arg(o).output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&r.stdout),
        String::from_utf8_lossy(&r.stderr)
    );
    assert!(r.status.success(), "{text}");
    assert!(text.starts_with("ok: 108 rows"), "{text}");
    assert_eq!(text.contains("netcdf"), cfg!(feature = "netcdf"), "{text}");
    assert!(text.contains("hits.parquet"), "{text}");
}

fn main() -> std::process::ExitCode {
    use common::harness::Need;
    common::harness::main(harness_tests![
        Need::Python("pandas, pyarrow, polars, xarray, zarr, mcap", "pandas pyarrow polars xarray zarr mcap") => [
            pandas_polars_and_xarray_read_the_outputs,
        ],
    ])
}
