"""Open a scan directory's outputs with pandas, pyarrow, polars and xarray, and check them
against summary.csv. The README's recipes, run as a test (tests/python.rs, CI).

    pip install pandas pyarrow polars xarray zarr      # netCDF4 too for scan.nc, mcap for hits
    python3 check_outputs.py DIR  # DIR: summary.csv, summary.parquet, scan.zarr [scan.nc, hits.parquet]
"""

import os
import warnings
import sys

import numpy as np
import pandas as pd
import polars as pl
import pyarrow.parquet as pq
import xarray as xr


def main(d):
    csv = pd.read_csv(f"{d}/summary.csv")
    # pandas (pyarrow engine) and pyarrow: the same rows, typed.
    pdq = pd.read_parquet(f"{d}/summary.parquet")
    assert list(pdq.columns) == list(csv.columns), (pdq.columns, csv.columns)
    for c in csv.columns:
        a, b = pdq[c].to_numpy(), csv[c].to_numpy()
        if a.dtype == np.float32:  # the --floquet multipliers: f32 in the parquet
            assert np.allclose(a, b, rtol=1e-6, atol=1e-7, equal_nan=True), c
        elif a.dtype.kind in "if":
            assert np.array_equal(a.astype(float), b.astype(float), equal_nan=True), c
        else:
            assert list(a) == list(b), c
    assert pdq["point"].dtype == np.int64 and pdq["period"].dtype == np.int32
    assert pq.read_table(f"{d}/summary.parquet").num_rows == len(csv)
    # polars.
    plq = pl.read_parquet(f"{d}/summary.parquet")
    assert plq.height == len(csv) and plq["omega"].to_list() == csv["omega"].tolist()
    # xarray: the map in one line, in point order when flattened.
    code = np.where(csv["status"] == "diverged", -1, csv["period"])
    # The store opens as xarray expects it, consolidated, without a warning, and carries no
    # writer-private attributes.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        zs = xr.open_zarr(f"{d}/scan.zarr")
    assert not any(k.startswith("_zarr") for v in zs.variables.values() for k in v.attrs), zs
    opened = [("zarr", zs)]
    if os.path.exists(f"{d}/scan.nc"):
        opened.append(("netcdf", xr.open_dataset(f"{d}/scan.nc")))
    for fmt, ds in opened:
        assert np.array_equal(ds["period"].values.ravel(), code), fmt
        for axis in ("omega", "k"):
            if axis in ds.dims:
                assert np.array_equal(np.unique(csv[axis]), np.sort(ds[axis].values)), (fmt, axis)
        if "lyapunov" in csv:
            assert np.allclose(ds["lyapunov"].values.ravel(), csv["lyapunov"], equal_nan=True), fmt
        assert ds.attrs["Conventions"] == "CF-1.8", fmt
        # The map of one class, as a user would ask for it.
        p1 = (ds["period"] == 1).mean().item()
        assert abs(p1 - (code == 1).mean()) < 1e-12, fmt
    # export --hits parquet: the hits of hits.mcap, row for row.
    if os.path.exists(f"{d}/hits.parquet"):
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from load_hits import load_hits

        h = pd.read_parquet(f"{d}/hits.parquet").sort_values(["point", "period"])
        point, period, state = load_hits(f"{d}/hits.mcap")
        order = np.lexsort((period, point))
        assert np.array_equal(h["point"].to_numpy(), point[order])
        assert np.array_equal(h[["xd", "yd", "xj", "yj", "vxd", "vyd", "vxj", "vyj"]].to_numpy(), state[order])
        opened.append(("hits.parquet", None))
    print(f"ok: {len(csv)} rows; parquet (pandas, pyarrow, polars) and {', '.join(f for f, _ in opened)} agree with summary.csv")


main(sys.argv[1])
