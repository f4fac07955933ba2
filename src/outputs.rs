//! The files rotorsweep writes into an output directory, named in one place, and the rules
//! of writing and reading them that every command shares.
//!
//! - Writers take their names from here, and `--force` clears exactly what [`clear_ours`]
//!   says, in a directory [`is_our_dir`] says rotorsweep wrote (so a rescan leaves no stale
//!   output of an earlier one, and never touches a user's file); [`check_apart`] keeps an
//!   `--out` away from the inputs.
//! - No write follows a link: [`create_fresh`] makes every `.partial`, [`real_dir`] every
//!   directory, and [`refuse_links`] checks a directory as it is taken.
//! - Every read of a user's file is bounded ([`read_bounded`]) and every echo of a user's
//!   value is cut ([`echo`]).
//!
//! Also here: [`Compression`], the one output option that the manifest, the config file and
//! the MCAP sink all need.

use std::fs::File;
use std::io::Write as _;
use std::os::unix::fs::OpenOptionsExt as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::names::{display_and_parse, Named};
use crate::InputError;

/// One row per point (the scan's result).
pub const SUMMARY: &str = "summary.csv";
/// One row per (point, attractor) of a multi-start scan.
pub const ATTRACTORS: &str = "attractors.csv";
/// One row per (point, start) of a multi-start scan: where each start went.
pub const STARTS: &str = "starts.csv";
/// With `--floquet`: one row per located bifurcation between neighbouring grid points.
pub const BIFURCATIONS: &str = "bifurcations.csv";
/// Attractor id of each start over two initial-state axes.
pub const BASIN_MAP: &str = "basin_map.png";
/// Number of attractors per cell of a 2-axis multi-start scan.
pub const COEXISTENCE_MAP: &str = "coexistence_map.png";
/// Number of families (attractors that are images of one another counted once) per cell.
pub const FAMILY_MAP: &str = "family_map.png";
/// Basin fraction of each attractor track along a one-axis multi-start scan.
pub const BASIN_FRACTION: &str = "basin_fraction.png";
/// The family of each start's attractor over two initial-state axes.
pub const BASIN_FAMILY_MAP: &str = "basin_family_map.png";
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
/// The lock file of a directory ([`crate::lock`]), also its ownership record.
pub const LOCK: &str = ".rotorsweep.lock";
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
pub fn sync_dir(dir: &Path) -> std::io::Result<()> {
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    std::fs::File::open(dir)?.sync_all()
}

/// Write a file durably: as `NAME.partial`, fsync'd, renamed to `NAME`, the directory
/// fsync'd; a crash leaves the old file or the new one, never a part. The partial file is
/// made by [`create_fresh`], so a planted link is refused, never written through.
pub fn write_durable(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("file");
    let partial = path.with_file_name(partial(name));
    let mut f = create_fresh(&partial)?;
    f.write_all(bytes)
        .and_then(|()| f.sync_all())
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", partial.display()))?;
    drop(f);
    std::fs::rename(&partial, path).map_err(|e| {
        anyhow::anyhow!("renaming {} to {}: {e}", partial.display(), path.display())
    })?;
    Ok(sync_dir(path.parent().unwrap_or(Path::new(".")))?)
}

/// A new file at `path` to write, never through a link: a regular file left there (a
/// stale `.partial` of a killed run) is removed first, and the file is then created with
/// `O_EXCL | O_NOFOLLOW`, so a link planted at `path`, even between the two steps, is
/// refused rather than followed. A link or a directory at `path` is an input error naming it.
pub fn create_fresh(path: &Path) -> anyhow::Result<File> {
    refuse_link_or_dir(path)?;
    match std::fs::remove_file(path) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => anyhow::bail!("removing the stale {}: {e}", path.display()),
    }
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .custom_flags(libc::O_NOFOLLOW)
        .mode(0o644)
        .open(path)
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::AlreadyExists => InputError::new(format!(
                "{}: appeared while rotorsweep was creating it (another process is writing \
                 here?)",
                path.display()
            ))
            .into(),
            _ => anyhow::anyhow!("creating {}: {e}", path.display()),
        })
}

/// The error for a link found where rotorsweep writes, naming it (`shown` as the path is
/// to be said, e.g. `--out DIR`).
pub fn link_refused(shown: impl std::fmt::Display) -> InputError {
    InputError::new(format!(
        "{shown}: is a symbolic link; rotorsweep never writes through a link (remove it)"
    ))
}

/// Does the regular file `path` start with `magic` (a format's first bytes)?
pub fn starts_with_magic(path: &Path, magic: &[u8]) -> bool {
    use std::io::Read as _;
    let regular = std::fs::symlink_metadata(path).is_ok_and(|m| m.is_file());
    let mut head = Vec::new();
    regular
        && File::open(path)
            .and_then(|f| f.take(magic.len() as u64).read_to_end(&mut head))
            .is_ok()
        && head == magic
}

/// Refuse a symbolic link or a directory at `path` (nothing there is fine).
pub fn refuse_link_or_dir(path: &Path) -> Result<(), InputError> {
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => Err(link_refused(path.display())),
        Ok(m) if m.is_dir() => Err(InputError::new(format!(
            "{}: is a directory where rotorsweep writes a file (remove it)",
            path.display()
        ))),
        _ => Ok(()),
    }
}

/// Make the directory `path` (and its parents) unless it exists as a real directory; a link
/// there is refused, so no write goes through it.
pub fn real_dir(path: &Path) -> anyhow::Result<()> {
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => Err(link_refused(path.display()).into()),
        Ok(m) if m.is_dir() => Ok(()),
        Ok(_) => Err(InputError::new(format!(
            "{}: is a file where rotorsweep needs a directory",
            path.display()
        ))
        .into()),
        Err(_) => std::fs::create_dir_all(path)
            .map_err(|e| anyhow::anyhow!("creating {}: {e}", path.display())),
    }
}

/// Read at most `limit` bytes of `path`, the file `what` names (`--config`, `scan.json`):
/// a larger file, or one that is not a regular file (`/dev/zero`, a FIFO), is an input
/// error naming it and the limit, found before anything is read into memory.
pub fn read_bounded(path: &Path, limit: u64, what: &str) -> Result<Vec<u8>, InputError> {
    use std::io::Read as _;
    let shown = echo(&path.display().to_string());
    let bad = |m: String| InputError::new(format!("{what} {shown}: {m}"));
    let meta = std::fs::metadata(path).map_err(|e| bad(e.to_string()))?;
    if !meta.is_file() {
        return Err(bad("not a regular file".into()));
    }
    if meta.len() > limit {
        return Err(bad(format!(
            "{} bytes: allowed at most {limit} bytes",
            meta.len()
        )));
    }
    let f = File::open(path).map_err(|e| bad(e.to_string()))?;
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    f.take(limit + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| bad(e.to_string()))?;
    if bytes.len() as u64 > limit {
        return Err(bad(format!(
            "grew past the allowed {limit} bytes while read"
        )));
    }
    Ok(bytes)
}

/// [`read_bounded`] as UTF-8 text.
pub fn read_bounded_text(path: &Path, limit: u64, what: &str) -> Result<String, InputError> {
    String::from_utf8(read_bounded(path, limit, what)?)
        .map_err(|_| InputError::new(format!("{what} {}: not UTF-8 text", path.display())))
}

/// Most bytes of a user-given value echoed back in a message: a 10 MB `--points` is cut.
pub const ECHO_LIMIT: usize = 200;

/// `text` as a message quotes it: whole up to [`ECHO_LIMIT`] bytes, else its start and
/// how long it was.
pub fn echo(text: &str) -> String {
    if text.len() <= ECHO_LIMIT {
        return text.to_string();
    }
    let mut end = ECHO_LIMIT;
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}... ({} bytes in all)", &text[..end], text.len())
}

/// Refuse a directory holding a link where rotorsweep writes: an output's name (or its
/// `.partial`), the tile directory, or the lock. Every writing command checks this as it
/// takes the directory ([`crate::lock::DirLock::acquire`]), before it creates or deletes
/// anything, so a planted link is named at once rather than found hours later.
pub fn refuse_links(dir: &Path) -> Result<(), InputError> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(());
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(name) = name.to_str() else { continue };
        // The lock itself is opened with O_NOFOLLOW by its taker.
        let ours = is_ours(name) || name == TILES;
        if ours && e.file_type().is_ok_and(|t| t.is_symlink()) {
            return Err(link_refused(e.path().display()));
        }
    }
    Ok(())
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

/// File name of a map named `stem`, like [`period_map`] (the metric maps).
pub fn map_name(stem: &str, slice: Option<&str>, zoom: &str) -> String {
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

/// Stems of the orbit metrics' maps ([`map_name`]; `sink::metric_map::METRIC_MAPS` draws
/// them): the contact share, whirl, bending reversal, coil current, and with `--floquet`
/// the stability margin.
pub const METRIC_MAP_STEMS: [&str; 5] = [
    "contact_share_map",
    "whirl_map",
    "bending_reversal_map",
    "coil_current_map",
    "stability_margin_map",
];

/// Prefixes of the figures [`bifurcation`], [`period_map`] and [`lyapunov_map`] name (and
/// the metric maps, [`METRIC_MAP_STEMS`]).
const FIGURE_PREFIXES: [&str; 3] = ["bifurcation_", "period_map", "lyapunov_map"];

/// Is `name` a file some rotorsweep command writes into an output directory?
pub fn is_ours(name: &str) -> bool {
    let fixed = [
        SUMMARY,
        ATTRACTORS,
        STARTS,
        BIFURCATIONS,
        BASIN_MAP,
        COEXISTENCE_MAP,
        FAMILY_MAP,
        BASIN_FAMILY_MAP,
        BASIN_FRACTION,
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
            && FIGURE_PREFIXES
                .iter()
                .chain(&METRIC_MAP_STEMS)
                .any(|p| base.starts_with(p))
}

/// Is `name` a file of a scan's tile directory (`000012.csv`, `000012.state`,
/// `000012.attractors.csv`, and their `.partial`s)?
pub fn is_tile_file(name: &str) -> bool {
    let base = name.strip_suffix(".partial").unwrap_or(name);
    let (num, rest) = base.split_at(base.find('.').unwrap_or(base.len()));
    num.len() == 6
        && num.bytes().all(|b| b.is_ascii_digit())
        && [".csv", ".state", ".attractors.csv", ".starts.csv"].contains(&rest)
}

/// Remove the tile directory `dir/tiles`: the tile files it holds, then the directory if
/// that left it empty. A user's file in it, or a link in its place, stays.
pub fn clear_tiles(dir: &Path) -> std::io::Result<()> {
    let tiles = dir.join(TILES);
    match std::fs::symlink_metadata(&tiles) {
        Ok(m) if m.is_dir() => {}
        _ => return Ok(()),
    }
    for e in std::fs::read_dir(&tiles)? {
        let e = e?;
        let ours = e.file_name().to_str().is_some_and(is_tile_file);
        if ours && e.file_type()?.is_file() {
            std::fs::remove_file(e.path())?;
        }
    }
    match std::fs::remove_dir(&tiles) {
        Err(e) if e.kind() != std::io::ErrorKind::DirectoryNotEmpty => Err(e),
        _ => Ok(()),
    }
}

/// Is the directory `path` a Zarr store that `export` wrote (its root group's attributes
/// carry `rotorsweep_plan`)? Only such a store is replaced by `--force`.
pub fn is_our_zarr(path: &Path) -> bool {
    let meta = path.join("zarr.json");
    let Ok(text) = read_bounded_text(&meta, 64 << 20, "zarr.json") else {
        return false;
    };
    serde_json::from_str::<serde_json::Value>(&text)
        .is_ok_and(|v| v["attributes"]["rotorsweep_plan"].is_string())
}

/// Remove what an earlier run left in `out` (for `--force`): the files [`is_ours`] names,
/// the tile files, and a Zarr store that [`is_our_zarr`]; nothing else, and never through
/// a link (a link named like an output is removed as a link, its target untouched).
pub fn clear_ours(out: &Path) -> anyhow::Result<()> {
    clear_tiles(out).map_err(|e| anyhow::anyhow!("clearing {}: {e}", out.join(TILES).display()))?;
    for e in std::fs::read_dir(out)? {
        let e = e?;
        let Some(name) = e.file_name().to_str().map(str::to_string) else {
            continue;
        };
        if !is_ours(&name) {
            continue;
        }
        let (p, t) = (e.path(), e.file_type()?);
        let zarr = name.trim_end_matches(".partial") == SCAN_ZARR;
        if t.is_dir() && zarr && is_our_zarr(&p) {
            std::fs::remove_dir_all(&p)?;
        } else if !t.is_dir() {
            std::fs::remove_file(&p)?;
        }
    }
    Ok(())
}

/// Does the non-empty directory `dir` say that rotorsweep wrote it? Its ownership record is
/// the lock file every writing command makes there and never removes ([`crate::lock`]),
/// or, in a directory copied without it, a `scan.json` or `manifest.json` of ours. Only
/// such a directory is cleared by `--force`.
pub fn is_our_dir(dir: &Path) -> bool {
    let regular = |p: &Path| std::fs::symlink_metadata(p).is_ok_and(|m| m.is_file());
    if regular(&dir.join(LOCK)) {
        return true;
    }
    [SCAN_JSON, MANIFEST].iter().any(|name| {
        let p = dir.join(name);
        regular(&p)
            && read_bounded_text(&p, RECORD_LIMIT, name).is_ok_and(|t| {
                serde_json::from_str::<serde_json::Value>(&t)
                    .is_ok_and(|v| v["rotorsweep_version"].is_string())
            })
    })
}

/// Most bytes of a scan record (`scan.json`, `manifest.json`) or a config file read: far
/// above any real one (a 2^30-point plan's manifest is under 1 MB of tile records per
/// thousand tiles), far below what would exhaust memory.
pub const RECORD_LIMIT: u64 = 256 << 20;

/// Refuse an output path `out` that is, contains or lies inside one of `inputs` (what
/// the command reads): `--force` would delete its own input. Paths are compared after
/// resolving links, so `a/../b` and a link to an input are caught too.
pub fn check_apart(out: &Path, inputs: &[&Path]) -> Result<(), InputError> {
    let resolved = |p: &Path| -> Option<std::path::PathBuf> {
        if let Ok(c) = p.canonicalize() {
            return Some(c);
        }
        // Not there yet: its parent resolved, plus its name.
        let parent = match p.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.canonicalize().ok()?,
            _ => std::env::current_dir().ok()?,
        };
        Some(parent.join(p.file_name()?))
    };
    let Some(o) = resolved(out) else {
        return Ok(());
    };
    for input in inputs {
        let Some(i) = resolved(input) else {
            continue;
        };
        let how = if o == i {
            "is"
        } else if i.starts_with(&o) {
            "contains"
        } else if o.starts_with(&i) {
            "lies inside"
        } else {
            continue;
        };
        return Err(InputError::new(format!(
            "--out {}: {how} the input {}; write to a directory apart from what is read",
            out.display(),
            input.display()
        )));
    }
    Ok(())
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
            FAMILY_MAP.to_string(),
            "basin_family_map.svg".to_string(),
            BASIN_FRACTION.to_string(),
            BASIN_STABILITY_MAP.to_string(),
        ] {
            assert!(is_ours(&n), "{n}");
        }
        for n in ["keep.txt", "notes.png", "summary.csv.bak", "period_map.txt"] {
            assert!(!is_ours(n), "{n}");
        }
    }

    #[test]
    fn tile_files_are_told_from_a_users_files() {
        for n in [
            "000000.csv",
            "012345.state",
            "000003.attractors.csv",
            "000003.csv.partial",
        ] {
            assert!(is_tile_file(n), "{n}");
        }
        for n in [
            "notes.csv",
            "00001.csv",
            "000001.txt",
            "0000001.csv",
            "abcdef.csv",
        ] {
            assert!(!is_tile_file(n), "{n}");
        }
    }

    #[test]
    fn echo_cuts_long_input_on_a_character_boundary() {
        assert_eq!(echo("short"), "short");
        let long = "é".repeat(300);
        let e = echo(&long);
        assert!(
            e.len() < ECHO_LIMIT + 40 && e.ends_with("(600 bytes in all)"),
            "{e}"
        );
    }

    #[test]
    fn compression_names_round_trip() {
        for n in Compression::names() {
            assert_eq!(n.parse::<Compression>().unwrap().name(), n);
        }
        assert!("gzip".parse::<Compression>().is_err());
    }
}
