//! `rotorsweep export DIR --format netcdf`: a finished scan as a gridded dataset that
//! `xarray.open_dataset("DIR/scan.nc")` opens in one line.
//!
//! - Dimensions are the grid's axes, slowest first (the last axis outermost, as the point
//!   index runs first-axis fastest), with `direction` innermost for `--continuation both`;
//!   a point list or sample has one dimension `point`, with each varied parameter as a
//!   coordinate variable over it.
//! - Coordinates: the axis values, with CF `long_name` and the parameter's role.
//! - Variables: `period` (int32: p periodic, 0 non-synchronous, -1 diverged), `class` (int8
//!   with CF `flag_values` / `flag_meanings`), `lyapunov` (1/tau, NaN fill) and `attractors`
//!   where the scan has them, and the last section hit `xd yd xj yj`.
//! - Global attributes: `Conventions = CF-1.8`, `title`, `source`, `history`, every fixed
//!   parameter (`mu = 0.2`) and the whole plan as JSON (`rotorsweep_plan`).
//!
//! The `netcdf` crate over the system libnetcdf (Debian: `libnetcdf-dev`), NetCDF-4 format.
//! Why NetCDF and this crate, and not Zarr: `docs/export.md`. Written to `scan.nc.partial`,
//! fsync'd and renamed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::model::PARAM_NAMES;
use crate::plan::Plan;

/// One `summary.csv`, column by column.
struct Columns {
    names: Vec<String>,
    cols: Vec<Vec<String>>,
}

impl Columns {
    fn read(path: &Path) -> anyhow::Result<Self> {
        let mut r =
            csv::Reader::from_path(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let names: Vec<String> = r.headers()?.iter().map(String::from).collect();
        let mut cols = vec![Vec::new(); names.len()];
        for rec in r.records() {
            for (c, v) in cols.iter_mut().zip(rec?.iter()) {
                c.push(v.to_string());
            }
        }
        Ok(Columns { names, cols })
    }

    fn get(&self, name: &str) -> Option<&[String]> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.cols[i].as_slice())
    }

    fn numbers(&self, name: &str) -> Option<Vec<f64>> {
        self.get(name)
            .map(|c| c.iter().map(|v| v.parse().unwrap_or(f64::NAN)).collect())
    }
}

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

/// What was exported.
#[derive(Debug, Clone)]
pub struct Exported {
    pub path: PathBuf,
    pub dims: Vec<(String, usize)>,
    pub variables: Vec<String>,
}

/// Write `dir`'s scan as `out` (NetCDF-4).
pub fn export_netcdf(dir: &Path, out: &Path) -> anyhow::Result<Exported> {
    let plan = crate::sink::plot::read_plan(dir)?;
    let t = Columns::read(&dir.join(crate::outputs::SUMMARY))?;
    let rows = t.cols[0].len() as u64;
    anyhow::ensure!(
        rows == plan.n_rows(),
        "{}: {rows} rows, the plan has {} (an unfinished scan cannot be exported)",
        dir.display(),
        plan.n_rows()
    );
    let dims = dimensions(&plan);
    let partial = PathBuf::from(format!("{}.partial", out.display()));
    let _ = std::fs::remove_file(&partial);
    let mut variables = Vec::new();
    {
        let mut f = netcdf::create(&partial)?;
        for (name, len) in &dims {
            f.add_dimension(name, *len)?;
        }
        let dim_names: Vec<&str> = dims.iter().map(|(n, _)| n.as_str()).collect();
        coordinates(&mut f, &plan, &dims, &t)?;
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
        let mut v = f.add_variable::<i32>("period", &dim_names)?;
        v.put_values(&period, ..)?;
        v.put_attribute("long_name", "period of the Poincare section sequence (p >= 1 period-p, 0 non-synchronous, -1 diverged)")?;
        variables.push("period".to_string());
        let codes: Vec<i8> = (0..rows as usize)
            .map(|i| class_code(&status[i], class.map(|c| c[i].as_str())))
            .collect();
        let mut v = f.add_variable::<i8>("class", &dim_names)?;
        v.put_values(&codes, ..)?;
        v.put_attribute("long_name", "dynamical class")?;
        v.put_attribute("flag_values", vec![0i8, 1, 2, 3, 4])?;
        v.put_attribute("flag_meanings", FLAG_MEANINGS)?;
        variables.push("class".to_string());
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
            let Some(x) = t.numbers(name) else { continue };
            let mut v = f.add_variable::<f64>(name, &dim_names)?;
            v.set_fill_value(f64::NAN)?;
            v.put_values(&x, ..)?;
            v.put_attribute("long_name", long)?;
            v.put_attribute("units", units)?;
            variables.push(name.to_string());
        }
        global_attributes(&mut f, &plan, dir)?;
    }
    std::fs::File::open(&partial)?.sync_all()?;
    std::fs::rename(&partial, out)?;
    Ok(Exported {
        path: out.to_path_buf(),
        dims,
        variables,
    })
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

fn coordinates(
    f: &mut netcdf::FileMut,
    plan: &Plan,
    dims: &[(String, usize)],
    t: &Columns,
) -> anyhow::Result<()> {
    let role: BTreeMap<&str, &str> = [
        (
            "omega",
            "forcing (spin) frequency over the natural frequency",
        ),
        ("mu", "friction coefficient of the auxiliary bearing"),
        ("k", "stiffness of the auxiliary bearing"),
        ("p", "proportional gain of the magnetic bearing"),
        ("d", "derivative gain of the magnetic bearing"),
    ]
    .into_iter()
    .collect();
    match &plan.points {
        None => {
            for a in &plan.axes {
                let vals: Vec<f64> = (0..a.count).map(|i| a.value(i)).collect();
                let mut v = f.add_variable::<f64>(&a.name, &[a.name.as_str()])?;
                v.put_values(&vals, ..)?;
                v.put_attribute(
                    "long_name",
                    *role.get(a.name.as_str()).unwrap_or(&a.name.as_str()),
                )?;
            }
        }
        Some(ps) => {
            for name in ps.param_indices().iter().map(|&i| PARAM_NAMES[i]) {
                let vals = t.numbers(name).expect("listed parameter column");
                let mut v = f.add_variable::<f64>(name, &["point"])?;
                v.put_values(&vals, ..)?;
                v.put_attribute("long_name", *role.get(name).unwrap_or(&name))?;
            }
        }
    }
    if dims.iter().any(|(n, _)| n == "direction") {
        let mut v = f.add_variable::<i8>("direction", &["direction"])?;
        v.put_values(&[0i8, 1], ..)?;
        v.put_attribute("flag_values", vec![0i8, 1])?;
        v.put_attribute("flag_meanings", "forward backward")?;
    }
    Ok(())
}

fn global_attributes(f: &mut netcdf::FileMut, plan: &Plan, dir: &Path) -> anyhow::Result<()> {
    f.add_attribute("Conventions", "CF-1.8")?;
    f.add_attribute("title", format!("rotorsweep scan {}", dir.display()))?;
    f.add_attribute(
        "source",
        format!(
            "rotorsweep {} ({})",
            env!("CARGO_PKG_VERSION"),
            crate::meta::git_revision()
        ),
    )?;
    f.add_attribute(
        "history",
        format!("rotorsweep export {} --format netcdf", dir.display()),
    )?;
    let varied: Vec<String> = match &plan.points {
        Some(ps) => ps
            .param_indices()
            .iter()
            .map(|&i| PARAM_NAMES[i].to_string())
            .collect(),
        None => plan.axes.iter().map(|a| a.name.clone()).collect(),
    };
    for (i, n) in PARAM_NAMES.iter().enumerate() {
        if !varied.iter().any(|v| v == n) {
            f.add_attribute(n, plan.params.get(i))?;
        }
    }
    f.add_attribute("rotorsweep_plan", serde_json::to_string(plan)?)?;
    Ok(())
}
