//! `rotorsweep export DIR --format netcdf`: a finished scan as a gridded dataset that
//! `xarray.open_dataset("DIR/scan.nc")` opens in one line.
//!
//! - Dimensions are the grid's axes, slowest first (the last axis outermost, as the point
//!   index runs first-axis fastest), with `direction` innermost for `--continuation both`;
//!   a point list or sample has one dimension `point`, with each varied parameter as a
//!   coordinate variable over it (named in every other variable's CF `coordinates`).
//! - Coordinates: the axis values, with CF `long_name` and the parameter's role.
//! - Variables: `period` (int32: p periodic, 0 non-synchronous, -1 diverged), `class` (int8
//!   with CF `flag_values` / `flag_meanings`), `lyapunov` (1/tau, NaN fill) and `attractors`
//!   where the scan has them, the last section hit `xd yd xj yj`, the orbit metrics
//!   (`crate::engine::metrics`, NaN fill where diverged) and `rub` (int8 CF flags); with
//!   `--floquet` the leading multiplier and `stability_margin`, and all 8 multipliers as
//!   `multiplier_re` / `multiplier_im` over one more dimension `multiplier` (innermost).
//! - Global attributes: `Conventions = CF-1.8`, `title`, `source`, `history`, every fixed
//!   parameter (`mu = 0.2`) and the whole plan as JSON (`rotorsweep_plan`).
//!
//! The `netcdf` crate over the system libnetcdf (Debian: `libnetcdf-dev`), NetCDF-4 format.
//! Why NetCDF and this crate, and not Zarr: `docs/export.md`. Written to `scan.nc.partial`,
//! fsync'd and renamed.

use std::path::{Path, PathBuf};

use crate::engine::metrics::{METRIC_HELP, METRIC_NAMES, METRIC_UNITS, RUB_FLAGS};
use crate::model::{DIM, PARAM_NAMES};
use crate::plan::Plan;
use crate::sink::csv::Columns;

/// Class codes of the `class` variable, CF flags.
const FLAG_MEANINGS: &str = "periodic nonsynchronous quasiperiodic chaotic diverged";

fn class_code(status: &str, class: Option<&str>) -> i8 {
    match (status, class) {
        ("periodic", _) => 0,
        ("diverged", _) => 4,
        (_, Some("quasiperiodic")) => 2,
        (_, Some("chaotic")) => 3,
        _ => 1,
    }
}

/// An in-memory dataset: what every format writes.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// Dimensions, outermost first.
    pub dims: Vec<(String, usize)>,
    pub vars: Vec<Var>,
    pub attrs: Vec<(String, Attr)>,
}

/// One variable over some of the dataset's dimensions (C order).
#[derive(Debug, Clone, PartialEq)]
pub struct Var {
    pub name: String,
    pub dims: Vec<String>,
    pub data: Data,
    pub attrs: Vec<(String, Attr)>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Data {
    F64(Vec<f64>),
    I32(Vec<i32>),
    I8(Vec<i8>),
}

#[derive(Debug, Clone, PartialEq)]
pub enum Attr {
    Text(String),
    F64(f64),
    I8s(Vec<i8>),
}

fn text(k: &str, v: impl Into<String>) -> (String, Attr) {
    (k.to_string(), Attr::Text(v.into()))
}

impl Var {
    fn new(name: &str, dims: &[&str], data: Data, attrs: Vec<(String, Attr)>) -> Self {
        Var {
            name: name.into(),
            dims: dims.iter().map(|d| d.to_string()).collect(),
            data,
            attrs,
        }
    }
}

/// What `export` writes at its `--out`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutKind {
    Zarr,
    NetCdf,
    HitsParquet,
}

impl OutKind {
    fn what(self) -> &'static str {
        match self {
            OutKind::Zarr => "a Zarr store rotorsweep exported",
            OutKind::NetCdf => "a NetCDF file",
            OutKind::HitsParquet => "a hits Parquet file",
        }
    }

    /// Is the existing `out` an output of this kind (so `--force` may replace it)?
    fn holds(self, out: &Path) -> bool {
        let meta = std::fs::symlink_metadata(out);
        match self {
            OutKind::Zarr => meta.is_ok_and(|m| m.is_dir()) && crate::outputs::is_our_zarr(out),
            OutKind::NetCdf => {
                let magic = crate::outputs::starts_with_magic;
                magic(out, b"\x89HDF\r\n\x1a\n") || magic(out, b"CDF")
            }
            OutKind::HitsParquet => meta.is_ok_and(|m| m.is_file()) && is_hits_parquet(out),
        }
    }
}

/// A Parquet file whose schema is `hits` (what [`write_hits`] writes),
/// not `summary.parquet` or a user's table.
fn is_hits_parquet(path: &Path) -> bool {
    use parquet::file::reader::{FileReader, SerializedFileReader};
    std::fs::File::open(path)
        .ok()
        .and_then(|f| SerializedFileReader::new(f).ok())
        .is_some_and(|r| r.metadata().file_metadata().schema().name() == "hits")
}

/// Check the `--out` of an export of `dir` as `kind` before anything is read or written:
/// it may not be, or contain, one of the scan's files, and where it exists it is replaced
/// only with `force` and only if it is an output of the same kind; never a directory of
/// anything else (a parent directory, the scan itself) and never a link.
pub fn check_out(
    dir: &Path,
    out: &Path,
    kind: OutKind,
    force: bool,
) -> Result<(), crate::InputError> {
    let inputs: Vec<PathBuf> = [
        crate::outputs::SUMMARY,
        crate::outputs::SCAN_JSON,
        crate::outputs::MANIFEST,
        crate::outputs::HITS,
    ]
    .iter()
    .map(|n| dir.join(n))
    .collect();
    let refs: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
    crate::outputs::check_apart(out, &refs)?;
    let meta = std::fs::symlink_metadata(out);
    if meta.as_ref().is_ok_and(|m| m.file_type().is_symlink()) {
        return Err(crate::outputs::link_refused(format_args!(
            "--out {}",
            out.display()
        )));
    }
    if meta.is_err() {
        return Ok(());
    }
    if !force {
        return Err(crate::InputError::new(format!(
            "--out {}: exists; pass --force to overwrite it",
            out.display()
        )));
    }
    if !kind.holds(out) {
        return Err(crate::InputError::new(format!(
            "--out {}: exists and is not {}; --force replaces only an output of the same kind",
            out.display(),
            kind.what()
        )));
    }
    Ok(())
}

/// The dataset of a finished scan directory.
pub fn dataset(dir: &Path) -> anyhow::Result<Dataset> {
    let plan =
        crate::jobs::scandir::ScanDir::open(dir, "export", crate::jobs::scandir::Scope::Whole)?
            .plan;
    let t = Columns::read(&dir.join(crate::outputs::SUMMARY))?;
    let rows = t.cols[0].len() as u64;
    anyhow::ensure!(
        rows == plan.n_rows(),
        "{}: {rows} rows, the plan has {} (an unfinished scan cannot be exported)",
        dir.display(),
        plan.n_rows()
    );
    let dims = dimensions(&plan);
    let all: Vec<&str> = dims.iter().map(|(n, _)| n.as_str()).collect();
    let mut vars = coordinates(&plan, &dims, &t);
    let status = t.get("status").expect("summary has status");
    let class = t.get("class");
    let period: Vec<i32> = t
        .numbers("period")
        .expect("period")
        .iter()
        .zip(status)
        .map(|(&p, s)| match s.as_str() {
            "diverged" => -1,
            _ => p as i32,
        })
        .collect();
    vars.push(Var::new(
        "period",
        &all,
        Data::I32(period),
        vec![text(
        "long_name",
        "period of the Poincare section sequence (p >= 1 period-p, 0 non-synchronous, -1 diverged)",
    )],
    ));
    let codes: Vec<i8> = (0..rows as usize)
        .map(|i| class_code(&status[i], class.map(|c| c[i].as_str())))
        .collect();
    vars.push(Var::new(
        "class",
        &all,
        Data::I8(codes),
        vec![
            text("long_name", "dynamical class"),
            ("flag_values".into(), Attr::I8s(vec![0, 1, 2, 3, 4])),
            text("flag_meanings", FLAG_MEANINGS),
        ],
    ));
    for (name, long, units) in [
        ("lyapunov", "largest Lyapunov exponent", "1/tau"),
        (
            "attractors",
            "distinct attractors reached from the point's starts",
            "1",
        ),
        ("xd", "disk x at the last section hit", "air gap"),
        ("yd", "disk y at the last section hit", "air gap"),
        ("xj", "journal x at the last section hit", "air gap"),
        ("yj", "journal y at the last section hit", "air gap"),
    ] {
        if let Some(x) = t.numbers(name) {
            vars.push(Var::new(
                name,
                &all,
                Data::F64(x),
                vec![text("long_name", long), text("units", units)],
            ));
        }
    }
    vars.extend(metric_vars(&t, &all));
    let (floquet, multipliers) = floquet_vars(&t, &all);
    vars.extend(floquet);
    let mut dims = dims.clone();
    if let Some(m) = multipliers {
        dims.push((MULTIPLIER_DIM.into(), DIM));
        vars.extend(m);
    }
    mark_coordinates(&plan, &mut vars);
    Ok(Dataset {
        dims,
        vars,
        attrs: global_attributes(&plan, dir)?,
    })
}

/// The dimension of the 8 Floquet multipliers (innermost), largest modulus first.
const MULTIPLIER_DIM: &str = "multiplier";

/// With `--floquet`: the leading multiplier and the margin over the grid (NaN where not
/// periodic), and the 8 multipliers' real and imaginary parts over the grid and
/// [`MULTIPLIER_DIM`].
fn floquet_vars(t: &Columns, all: &[&str]) -> (Vec<Var>, Option<Vec<Var>>) {
    let mut vars = Vec::new();
    for (name, long) in [
        (
            "floquet_modulus",
            "largest modulus of the Floquet multipliers",
        ),
        (
            "floquet_re",
            "real part of the multiplier of largest modulus",
        ),
        (
            "floquet_im",
            "imaginary part of the multiplier of largest modulus",
        ),
        (
            "stability_margin",
            "1 - the largest Floquet multiplier modulus",
        ),
    ] {
        if let Some(x) = t.numbers(name) {
            let attrs = vec![text("long_name", long), text("units", "1")];
            vars.push(Var::new(name, all, Data::F64(x), attrs));
        }
    }
    let part = |s: &str| -> Option<Vec<Vec<f64>>> {
        (1..=DIM)
            .map(|k| t.numbers(&format!("multiplier_{k}_{s}")))
            .collect()
    };
    let (Some(re), Some(im)) = (part("re"), part("im")) else {
        return (vars, None);
    };
    let mut dims: Vec<&str> = all.to_vec();
    dims.push(MULTIPLIER_DIM);
    let inner = |cols: &[Vec<f64>]| -> Vec<f64> {
        (0..cols[0].len())
            .flat_map(|r| cols.iter().map(move |c| c[r]))
            .collect()
    };
    let m = [
        ("multiplier_re", &re, "real"),
        ("multiplier_im", &im, "imaginary"),
    ]
    .into_iter()
    .map(|(name, cols, what)| {
        let long = format!("{what} part of the Floquet multipliers, largest modulus first");
        let attrs = vec![text("long_name", &long), text("units", "1")];
        Var::new(name, &dims, Data::F64(inner(cols)), attrs)
    })
    .collect();
    (vars, Some(m))
}

/// The orbit metrics (NaN where a point diverged) and `rub` as CF flags (-1: diverged).
fn metric_vars(t: &Columns, all: &[&str]) -> Vec<Var> {
    let mut vars = Vec::new();
    for (k, name) in METRIC_NAMES.iter().enumerate() {
        if let Some(x) = t.numbers(name) {
            let attrs = vec![
                text("long_name", METRIC_HELP[k]),
                text("units", METRIC_UNITS[k]),
            ];
            vars.push(Var::new(name, all, Data::F64(x), attrs));
        }
    }
    if let Some(rub) = t.get("rub") {
        let code = |r: &String| {
            RUB_FLAGS
                .iter()
                .position(|f| f == r)
                .map_or(-1, |i| i as i8)
        };
        let meanings = format!(
            "diverged {}",
            RUB_FLAGS.map(|f| f.replace(' ', "_")).join(" ")
        );
        vars.push(Var::new(
            "rub",
            all,
            Data::I8(rub.iter().map(code).collect()),
            vec![
                text("long_name", "how the journal meets the catcher bearing"),
                ("flag_values".into(), Attr::I8s(vec![-1, 0, 1, 2, 3, 4])),
                text("flag_meanings", &meanings),
            ],
        ));
    }
    vars
}

/// A point set's parameters are coordinates over `point`, not data: CF's `coordinates`
/// attribute on every other variable says so (xarray decodes it into `ds.coords`).
fn mark_coordinates(plan: &Plan, vars: &mut [Var]) {
    let Some(ps) = &plan.points else {
        return;
    };
    let names: Vec<&str> = ps.param_indices().iter().map(|&i| PARAM_NAMES[i]).collect();
    for v in vars
        .iter_mut()
        .filter(|v| !names.contains(&v.name.as_str()))
    {
        v.attrs.push(text("coordinates", names.join(" ")));
    }
}

/// The dataset's dimensions, outermost first.
fn dimensions(plan: &Plan) -> Vec<(String, usize)> {
    let mut d: Vec<(String, usize)> = match &plan.points {
        Some(ps) => vec![("point".into(), ps.rows.len())],
        None => plan
            .axes
            .iter()
            .rev()
            .map(|a| (a.name.clone(), a.count as usize))
            .collect(),
    };
    if plan.directions() == 2 {
        d.push(("direction".into(), 2));
    }
    d
}

fn coordinates(plan: &Plan, dims: &[(String, usize)], t: &Columns) -> Vec<Var> {
    let role = |n: &str| -> String {
        match n {
            "omega" => "forcing (spin) frequency over the natural frequency".into(),
            "mu" => "friction coefficient of the auxiliary bearing".into(),
            "k" => "stiffness of the auxiliary bearing".into(),
            "p" => "proportional gain of the magnetic bearing".into(),
            "d" => "derivative gain of the magnetic bearing".into(),
            other => other.into(),
        }
    };
    let mut vars: Vec<Var> = match &plan.points {
        None => plan
            .axes
            .iter()
            .map(|a| {
                let vals = (0..a.count).map(|i| a.value(i)).collect();
                Var::new(
                    &a.name,
                    &[a.name.as_str()],
                    Data::F64(vals),
                    vec![text("long_name", role(&a.name))],
                )
            })
            .collect(),
        Some(ps) => ps
            .param_indices()
            .iter()
            .map(|&i| PARAM_NAMES[i])
            .map(|n| {
                let vals = t.numbers(n).expect("listed parameter column");
                Var::new(
                    n,
                    &["point"],
                    Data::F64(vals),
                    vec![text("long_name", role(n))],
                )
            })
            .collect(),
    };
    if dims.iter().any(|(n, _)| n == "direction") {
        vars.push(Var::new(
            "direction",
            &["direction"],
            Data::I8(vec![0, 1]),
            vec![
                ("flag_values".into(), Attr::I8s(vec![0, 1])),
                text("flag_meanings", "forward backward"),
            ],
        ));
    }
    vars
}

fn global_attributes(plan: &Plan, dir: &Path) -> anyhow::Result<Vec<(String, Attr)>> {
    let mut a = vec![
        text("Conventions", "CF-1.8"),
        text("title", format!("rotorsweep scan {}", dir.display())),
        text(
            "source",
            format!(
                "rotorsweep {} ({})",
                env!("CARGO_PKG_VERSION"),
                crate::meta::git_revision()
            ),
        ),
        text("history", format!("rotorsweep export {}", dir.display())),
    ];
    let varied = plan.varied_params();
    for (i, n) in PARAM_NAMES.iter().enumerate() {
        if !varied.iter().any(|v| v == n) {
            a.push((n.to_string(), Attr::F64(plan.params.get(i))));
        }
    }
    a.push(text("rotorsweep_plan", serde_json::to_string(plan)?));
    Ok(a)
}

/// Write `dir`'s scan as the NetCDF-4 file `out` (through `.partial`, fsync'd, renamed).
#[cfg(feature = "netcdf")]
pub fn export_netcdf(dir: &Path, out: &Path) -> anyhow::Result<Dataset> {
    let ds = dataset(dir)?;
    let partial = PathBuf::from(format!("{}.partial", out.display()));
    crate::outputs::refuse_link_or_dir(&partial)?;
    let _ = std::fs::remove_file(&partial);
    {
        let mut f = netcdf::create(&partial)?;
        for (name, len) in &ds.dims {
            f.add_dimension(name, *len)?;
        }
        for v in &ds.vars {
            let dims: Vec<&str> = v.dims.iter().map(String::as_str).collect();
            let mut nv = match &v.data {
                Data::F64(x) => {
                    let mut nv = f.add_variable::<f64>(&v.name, &dims)?;
                    nv.set_fill_value(f64::NAN)?;
                    nv.put_values(x, ..)?;
                    nv
                }
                Data::I32(x) => {
                    let mut nv = f.add_variable::<i32>(&v.name, &dims)?;
                    nv.put_values(x, ..)?;
                    nv
                }
                Data::I8(x) => {
                    let mut nv = f.add_variable::<i8>(&v.name, &dims)?;
                    nv.put_values(x, ..)?;
                    nv
                }
            };
            for (k, a) in &v.attrs {
                match a {
                    Attr::Text(s) => nv.put_attribute(k, s.as_str())?,
                    Attr::F64(x) => nv.put_attribute(k, *x)?,
                    Attr::I8s(x) => nv.put_attribute(k, x.clone())?,
                };
            }
        }
        for (k, a) in &ds.attrs {
            match a {
                Attr::Text(s) => f.add_attribute(k, s.as_str())?,
                Attr::F64(x) => f.add_attribute(k, *x)?,
                Attr::I8s(x) => f.add_attribute(k, x.clone())?,
            };
        }
    }
    std::fs::File::open(&partial)?.sync_all()?;
    std::fs::rename(&partial, out)?;
    Ok(ds)
}

/// Without the `netcdf` feature: say how to get it.
#[cfg(not(feature = "netcdf"))]
pub fn export_netcdf(_dir: &Path, _out: &Path) -> anyhow::Result<Dataset> {
    Err(crate::InputError::new(
        "--format netcdf: this build has no NetCDF support; build with `cargo build --release --features netcdf` \
         (needs the system libnetcdf: apt-get install libnetcdf-dev), or use --format zarr",
    )
    .into())
}

/// An attribute as JSON (Zarr keeps attributes as JSON).
fn json(a: &Attr) -> serde_json::Value {
    match a {
        Attr::Text(s) => serde_json::Value::String(s.clone()),
        Attr::F64(x) => serde_json::json!(x),
        Attr::I8s(x) => serde_json::json!(x),
    }
}

fn json_map(attrs: &[(String, Attr)]) -> serde_json::Map<String, serde_json::Value> {
    attrs.iter().map(|(k, a)| (k.clone(), json(a))).collect()
}

/// Write `dir`'s scan as the Zarr (v3) store `out`, one uncompressed chunk per array, each
/// array's `dimension_names` set (what `xarray.open_zarr` reads its dimensions from), the
/// metadata consolidated in the root group: into `out.partial`, every file fsync'd, then
/// renamed.
pub fn export_zarr(dir: &Path, out: &Path) -> anyhow::Result<Dataset> {
    use std::sync::Arc;
    use zarrs::array::{data_type, ArrayBuilder};
    let ds = dataset(dir)?;
    let partial = PathBuf::from(format!("{}.partial", out.display()));
    match std::fs::symlink_metadata(&partial) {
        // A stale store of a killed export: ours by its name; remove_dir_all never follows
        // links inside it.
        Ok(m) if m.is_dir() => std::fs::remove_dir_all(&partial)?,
        Ok(_) => crate::outputs::refuse_link_or_dir(&partial)
            .map_err(anyhow::Error::from)
            .and_then(|()| Ok(std::fs::remove_file(&partial)?))?,
        Err(_) => {}
    }
    std::fs::create_dir(&partial)?;
    let store = Arc::new(zarrs::filesystem::FilesystemStore::new(&partial)?);
    let mut g = zarrs::group::GroupBuilder::new().build(store.clone(), "/")?;
    *g.attributes_mut() = json_map(&ds.attrs);
    g.store_metadata()?;
    for v in &ds.vars {
        let shape: Vec<u64> = v
            .dims
            .iter()
            .map(|d| {
                ds.dims
                    .iter()
                    .find(|(n, _)| n == d)
                    .expect("a dataset dimension")
                    .1 as u64
            })
            .collect();
        let origin = vec![0u64; shape.len()];
        let mut b = match &v.data {
            Data::F64(_) => {
                ArrayBuilder::new(shape.clone(), shape.clone(), data_type::float64(), f64::NAN)
            }
            Data::I32(_) => {
                ArrayBuilder::new(shape.clone(), shape.clone(), data_type::int32(), 0i32)
            }
            Data::I8(_) => ArrayBuilder::new(shape.clone(), shape.clone(), data_type::int8(), 0i8),
        };
        b.dimension_names(Some(v.dims.clone()));
        *b.attributes_mut() = json_map(&v.attrs);
        let a = b.build(store.clone(), &format!("/{}", v.name))?;
        // Our attributes only, no writer's private ones.
        let opts = zarrs::array::ArrayMetadataOptions::default().with_include_zarrs_metadata(false);
        a.store_metadata_opt(&opts)?;
        match &v.data {
            Data::F64(x) => a.store_chunk(&origin, x.as_slice())?,
            Data::I32(x) => a.store_chunk(&origin, x.as_slice())?,
            Data::I8(x) => a.store_chunk(&origin, x.as_slice())?,
        }
    }
    // Consolidated, as xarray.open_zarr reads a store without a warning: the root group
    // holds every array's metadata.
    let node = zarrs::node::Node::open(&store, "/")?;
    let metadata = node.consolidate_metadata().expect("the root is a group");
    use zarrs::metadata_ext::group::consolidated_metadata as cm;
    g.set_consolidated_metadata(Some(cm::ConsolidatedMetadata {
        metadata,
        kind: cm::ConsolidatedMetadataKind::Inline,
    }));
    g.store_metadata()?;
    sync_tree(&partial)?;
    // check_out let only a store of ours stand here.
    if std::fs::symlink_metadata(out).is_ok_and(|m| m.is_dir()) && crate::outputs::is_our_zarr(out)
    {
        std::fs::remove_dir_all(out)?;
    }
    std::fs::rename(&partial, out)?;
    Ok(ds)
}

/// fsync every file under `dir`.
fn sync_tree(dir: &Path) -> anyhow::Result<()> {
    for e in std::fs::read_dir(dir)? {
        let p = e?.path();
        if p.is_dir() {
            sync_tree(&p)?;
        } else {
            std::fs::File::open(&p)?.sync_all()?;
        }
    }
    Ok(())
}

/// `hits.parquet` from a finished `hits.mcap` ([`crate::sink::parquet::HitsWriter`]: one row
/// per section hit); the file is read mapped, every CRC checked, and must be complete.
pub fn write_hits(plan: &Plan, mcap: &Path, out: &Path) -> anyhow::Result<u64> {
    let bytes = crate::jobs::info::read_file(mcap)?;
    let mut w = crate::sink::parquet::HitsWriter::create(out)?;
    let mut failed: Option<anyhow::Error> = None;
    let scan = crate::jobs::hits::read_batches(
        &bytes,
        |b| {
            for (run, s) in b.hits() {
                if let Err(e) = w.push(run, plan.run_point(run), b.period, s) {
                    failed = Some(e);
                    anyhow::bail!("writing hits.parquet");
                }
            }
            Ok(())
        },
        |_, _| Ok(()),
    );
    if let Some(e) = failed {
        return Err(e);
    }
    if let Some(e) = &scan.error {
        anyhow::bail!("{}: {e}; see `rotorsweep info`", mcap.display());
    }
    anyhow::ensure!(
        scan.complete,
        "{}: not a finished hits file; see `rotorsweep info`",
        mcap.display()
    );
    w.finish()
}
