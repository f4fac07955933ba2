//! The README's Python recipes against a real scan: pandas and pyarrow read
//! `summary.parquet`, polars too, and xarray opens `export`'s Zarr store (and the NetCDF file
//! in a build with `--features netcdf`); `docs/python/check_outputs.py` checks every value
//! against `summary.csv`. Without the modules the test is reported ignored, with the
//! reason (`common::harness`; CI requires them).

use std::process::Command;

mod common;
use common::rotorsweep_ok;

/// `python3 ARGS...`: whether it succeeded, and its stdout then stderr.
fn python(args: &[&str]) -> (bool, String) {
    let r = Command::new("python3").args(args).output().unwrap();
    let text =
        String::from_utf8_lossy(&r.stdout).into_owned() + &String::from_utf8_lossy(&r.stderr);
    (r.status.success(), text)
}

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
        "--floquet",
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
    let (ok, text) = python(&[script, o]);
    assert!(ok, "{text}");
    assert!(text.starts_with("ok: 108 rows"), "{text}");
    assert_eq!(text.contains("netcdf"), cfg!(feature = "netcdf"), "{text}");
    assert!(text.contains("hits.parquet"), "{text}");
    // --floquet: the 8 multipliers over one more dimension, as summary.parquet has them
    // (FLOAT there), NaN where a point is not periodic.
    let check = format!(
        "import numpy as np, pandas as pd, xarray as xr\n\
         ds = xr.open_zarr('{o}/scan.zarr')\n\
         m = ds.multiplier_re\n\
         assert m.dims[-1] == 'multiplier' and m.sizes['multiplier'] == 8, m\n\
         t = pd.read_parquet('{o}/summary.parquet')\n\
         a = m.isel(multiplier=0).transpose('k', 'omega').values.ravel()\n\
         b = t.multiplier_1_re.to_numpy(dtype=float)\n\
         assert np.array_equal(np.isnan(a), np.isnan(b)) and (~np.isnan(a)).sum() > 0\n\
         assert np.allclose(a[~np.isnan(a)], b[~np.isnan(b)], atol=1e-6)\n\
         assert np.allclose(ds.stability_margin, 1 - ds.floquet_modulus, equal_nan=True)\n\
         print('ok', int((~np.isnan(a)).sum()))"
    );
    let (ok, text) = python(&["-c", &check]);
    assert!(ok && text.starts_with("ok "), "{text}");
    // A design study's export: its parameters are coordinates over `point`, not data.
    let design = dir.path().join("design");
    common::Scan::over(&[])
        .with("--sample", "sobol:32")
        .with("--range", "omega=0.5:3")
        .with("--range", "d=0.01:0.3:log")
        .switch("--no-hits")
        .periods(60, 40)
        .run(&design);
    let d = design.to_str().unwrap();
    rotorsweep_ok(&["export", d]);
    let check = format!(
        "import warnings, xarray as xr\n\
         warnings.simplefilter('error')\n\
         ds = xr.open_zarr('{d}/scan.zarr')\n\
         assert set(ds.coords) == {{'omega', 'd'}}, ds\n\
         assert set(ds.data_vars) >= {{'period', 'class'}} and 'omega' not in ds.data_vars, ds\n\
         print('ok', ds.sizes['point'])"
    );
    let (ok, text) = python(&["-c", &check]);
    assert!(ok && text.starts_with("ok 32"), "{text}");
}

fn main() -> std::process::ExitCode {
    use common::harness::Need;
    common::harness::main(harness_tests![
        Need::Python("pandas, pyarrow, polars, xarray, zarr, mcap", "pandas pyarrow polars xarray zarr mcap") => [
            pandas_polars_and_xarray_read_the_outputs,
        ],
    ])
}
