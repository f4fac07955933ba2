//! The files rotorsweep writes into an output directory, named in one place.
//!
//! Writers take their names from here, and `--force` clears exactly what [`is_ours`] says
//! (so a rescan leaves no stale figure of an earlier one, and never touches a user's file).
//! Also here: [`Compression`], the one output option that the manifest, the config file and
//! the MCAP sink all need.

use std::io::Write as _;

use serde::{Deserialize, Serialize};

use crate::names::{display_and_parse, Named};

/// One row per point (the scan's result).
pub const SUMMARY: &str = "summary.csv";
/// One row per (point, attractor) of a multi-start scan.
pub const ATTRACTORS: &str = "attractors.csv";
/// One row per (point, start) of a multi-start scan: where each start went.
pub const STARTS: &str = "starts.csv";
/// Attractor id of each start over two initial-state axes.
pub const BASIN_MAP: &str = "basin_map.png";
/// Number of attractors per cell of a 2-axis multi-start scan.
pub const COEXISTENCE_MAP: &str = "coexistence_map.png";
/// Fraction of starts reaching the dominant (or a chosen) class per cell.
pub const BASIN_STABILITY_MAP: &str = "basin_stability_map.png";
/// `export`'s NetCDF dataset.
pub const SCAN_NC: &str = "scan.nc";
pub const SCAN_ZARR: &str = "scan.zarr";
pub const HITS_PARQUET: &str = "hits.parquet";
/// `summary.csv`'s typed twin.
pub const SUMMARY_PARQUET: &str = "summary.parquet";
/// `reduce`'s table, what it reduced, and its map.
pub const REDUCED: &str = "reduced.csv";
pub const REDUCE_JSON: &str = "reduce.json";
pub const REDUCED_MAP: &str = "reduced_map.png";
pub const PAIRS: &str = "pairs.png";
pub const CLASS_FRACTIONS: &str = "class_fractions.csv";
/// The resolved plan and run facts.
pub const SCAN_JSON: &str = "scan.json";
/// The resumable state of a scan directory.
pub const MANIFEST: &str = "manifest.json";
/// Every recorded section hit.
pub const HITS: &str = "hits.mcap";
/// Durable per-tile files of a running scan.
pub const TILES: &str = "tiles";
/// What `reclassify` did, beside its `summary.csv`.
pub const RECLASSIFY_JSON: &str = "reclassify.json";
/// `reclassify`'s summary of a damaged file (points missing).
pub const SUMMARY_INCOMPLETE: &str = "summary.incomplete.csv";
/// `inspect`'s every-step time series.
pub const TIMESERIES: &str = "timeseries.csv";
/// `inspect`'s figure.
pub const INSPECT_PNG: &str = "inspect.png";
/// The interactive view of a scan directory (`rotorsweep view`).
pub const VIEW_HTML: &str = "view.html";

/// fsync a directory, so the renames in it are durable.
pub fn sync_dir(dir: &std::path::Path) -> std::io::Result<()> {
    let dir = if dir.as_os_str().is_empty() {
        std::path::Path::new(".")
    } else {
        dir
    };
    std::fs::File::open(dir)?.sync_all()
}

/// Write a file durably: as `NAME.partial`, fsync'd, renamed to `NAME`, the directory
/// fsync'd; a crash leaves the old file or the new one, never a part.
pub fn write_durable(path: &std::path::Path, bytes: &[u8]) -> anyhow::Result<()> {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("file");
    let partial = path.with_file_name(partial(name));
    let mut f = std::fs::File::create(&partial)
        .map_err(|e| anyhow::anyhow!("creating {}: {e}", partial.display()))?;
    f.write_all(bytes)
        .and_then(|()| f.sync_all())
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", partial.display()))?;
    drop(f);
    std::fs::rename(&partial, path)?;
    Ok(sync_dir(
        path.parent().unwrap_or(std::path::Path::new(".")),
    )?)
}

/// The in-progress name of `name`: written, fsync'd, then renamed to `name`.
pub fn partial(name: &str) -> String {
    format!("{name}.partial")
}

/// The name a resumed scan builds its new `hits.mcap.partial` under before swapping it in.
pub fn resuming(name: &str) -> String {
    format!("{name}.resume")
}

/// The temporary name an atomic rewrite (the manifest) goes through.
pub fn tmp(name: &str) -> String {
    format!("{name}.tmp")
}

/// Base name (no extension) of a bifurcation diagram of state `coord`, optionally enlarged to
/// `range` of the swept axis.
pub fn bifurcation(coord: &str, range: Option<(f64, f64)>) -> String {
    match range {
        Some((a, b)) => format!("bifurcation_{coord}_{a}_{b}"),
        None => format!("bifurcation_{coord}"),
    }
}

/// File name of a period map; on plans of more than 2 axes `slice` names the values of the
/// others (`mu=0.2`, `mu=0.2_u=0.1`).
pub fn period_map(slice: Option<&str>, zoom: &str) -> String {
    map_name("period_map", slice, zoom)
}

/// File name of a Lyapunov map, like [`period_map`].
pub fn lyapunov_map(slice: Option<&str>, zoom: &str) -> String {
    map_name("lyapunov_map", slice, zoom)
}

fn map_name(stem: &str, slice: Option<&str>, zoom: &str) -> String {
    match slice {
        Some(s) => format!("{stem}_{s}{zoom}.png"),
        None => format!("{stem}{zoom}.png"),
    }
}

/// The part of a zoomed map's name that says its ranges: `_omega_1_2_k_0_1` (empty for
/// none).
pub fn zoom_suffix(ranges: &[(String, f64, f64)]) -> String {
    ranges
        .iter()
        .map(|(n, a, b)| format!("_{n}_{a}_{b}"))
        .collect()
}

/// Prefixes of the figures [`bifurcation`], [`period_map`] and [`lyapunov_map`] name.
const FIGURE_PREFIXES: [&str; 3] = ["bifurcation_", "period_map", "lyapunov_map"];

/// Is `name` a file some rotorsweep command writes into an output directory?
pub fn is_ours(name: &str) -> bool {
    let fixed = [
        SUMMARY,
        ATTRACTORS,
        STARTS,
        BASIN_MAP,
        COEXISTENCE_MAP,
        BASIN_STABILITY_MAP,
        SCAN_JSON,
        MANIFEST,
        HITS,
        RECLASSIFY_JSON,
        SUMMARY_INCOMPLETE,
        TIMESERIES,
        INSPECT_PNG,
        SUMMARY_PARQUET,
        SCAN_NC,
        SCAN_ZARR,
        HITS_PARQUET,
        REDUCED,
        REDUCE_JSON,
        REDUCED_MAP,
        PAIRS,
        CLASS_FRACTIONS,
        VIEW_HTML,
    ];
    let base = name
        .strip_suffix(".partial")
        .or_else(|| name.strip_suffix(".tmp"))
        .or_else(|| name.strip_suffix(".resume"))
        .unwrap_or(name);
    let png_of_svg = base.strip_suffix(".svg").map(|b| format!("{b}.png"));
    fixed.contains(&base)
        || png_of_svg.is_some_and(|p| fixed.contains(&p.as_str()))
        || (base.ends_with(".png") || base.ends_with(".svg"))
            && FIGURE_PREFIXES.iter().any(|p| base.starts_with(p))
}

/// Chunk compression of `hits.mcap`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Compression {
    None,
    Lz4,
    #[default]
    Zstd,
}

impl Named for Compression {
    const ALL: &'static [Compression] = &[Compression::None, Compression::Lz4, Compression::Zstd];

    fn name(self) -> &'static str {
        match self {
            Compression::None => "none",
            Compression::Lz4 => "lz4",
            Compression::Zstd => "zstd",
        }
    }
}

display_and_parse!(Compression);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_written_name_is_ours_and_nothing_else() {
        for n in [
            SUMMARY.to_string(),
            partial(SUMMARY),
            tmp(MANIFEST),
            partial(HITS),
            bifurcation("xj", None) + ".png",
            bifurcation("xj", Some((0.0, 2.5))) + ".svg",
            period_map(None, ""),
            period_map(Some("mu=0.3"), "_omega_1_2"),
            lyapunov_map(None, ""),
            lyapunov_map(Some("mu=0_k=1.5"), ""),
            "coexistence_map.svg".to_string(),
            VIEW_HTML.to_string(),
            INSPECT_PNG.to_string(),
            ATTRACTORS.to_string(),
            partial(STARTS),
            BASIN_MAP.to_string(),
            COEXISTENCE_MAP.to_string(),
            BASIN_STABILITY_MAP.to_string(),
        ] {
            assert!(is_ours(&n), "{n}");
        }
        for n in ["keep.txt", "notes.png", "summary.csv.bak", "period_map.txt"] {
            assert!(!is_ours(n), "{n}");
        }
    }

    #[test]
    fn compression_names_round_trip() {
        for n in Compression::names() {
            assert_eq!(n.parse::<Compression>().unwrap().name(), n);
        }
        assert!("gzip".parse::<Compression>().is_err());
    }
}
