//! Where a scan's results go: `summary.csv` ([`csv`]) and its typed twin `summary.parquet`
//! ([`parquet`]), and every section hit in
//! `hits.mcap` ([`mcap`], with its hand-written CDR codec [`cdr`]), and figures ([`png`]: bifurcation diagrams; [`map`]: period and Lyapunov maps; [`metric_map`]: the orbit metrics' maps;
//! multi-start maps in [`basins`], tracks' basin fractions in [`basin_fraction`]), and with `--floquet` `bifurcations.csv`
//! ([`bifurcations`]).

pub mod basin_fraction;
pub mod basins;
pub mod bifurcations;
pub mod cdr;
pub mod csv;
pub mod figure;
pub mod map;
pub mod marks;
pub mod mcap;
pub mod metric_map;
pub mod parquet;
pub mod png;
pub mod rich;
