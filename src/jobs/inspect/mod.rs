//! `rotorsweep inspect`: one parameter point in detail, the three views the seed uses to tell
//! a long period from chaos: the orbits of journal and disk after the transient (with the
//! auxiliary bearing's clearance circle), the Poincaré map (section hits in the xJ–yJ plane),
//! and the power spectrum of xJ (Hann window, frequency in units of the forcing frequency,
//! log amplitude), drawn by [`figure`] from what [`point`] found. With `--timeseries` the time series goes to
//! `timeseries.csv`. [`cell`] finds a finished scan's cell (`inspect DIR --point N` or
//! `--at omega=..,k=..`) with the state its run started from, so the cell is rerun exactly.
//!
//! Integration is fixed-step RK4 through the one point driver ([`crate::engine::run`]), in
//! the precision of the scan being reproduced (f64 alone), so the section hits are the ones
//! a scan of the same point records.

pub mod cell;
pub mod figure;
pub mod point;

pub use point::{inspect_point, Inspection};

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::model::{self, Params};
use crate::outputs::{INSPECT_PNG, TIMESERIES};
use crate::sink::figure::Look;

/// What `write_outputs` writes besides the figure, and how the figure looks.
pub struct OutputOptions<'a> {
    /// Write `timeseries.csv` too.
    pub timeseries: bool,
    pub look: &'a Look,
    /// Where the point comes from (a scan cell), for the figure's subtitle.
    pub origin: Option<String>,
    /// The exponent above which a non-synchronous point is chaotic (`--chaos-threshold`).
    pub chaos_threshold: f64,
}

/// Write `inspect.png` and `inspect.svg` (and with `timeseries`, `timeseries.csv`) into
/// `out`; returns the files written.
pub fn write_outputs(
    params: &Params,
    ins: &Inspection,
    transient: u32,
    out: &Path,
    o: &OutputOptions,
) -> anyhow::Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    if o.timeseries {
        let path = out.join(TIMESERIES);
        write_timeseries(params, ins, transient, &path)?;
        written.push(path);
    }
    let fig = figure::InspectFigure {
        params,
        ins,
        transient,
        origin: o.origin.as_deref(),
        chaos_threshold: o.chaos_threshold,
    };
    written.extend(crate::sink::figure::save(
        &fig,
        o.look,
        &out.join(INSPECT_PNG),
    )?);
    Ok(written)
}

/// `timeseries.csv`: time and state of every recorded step, written durably.
fn write_timeseries(
    params: &Params,
    ins: &Inspection,
    transient: u32,
    path: &Path,
) -> anyhow::Result<()> {
    let mut w = Vec::with_capacity(ins.series.len() * 160);
    writeln!(w, "tau,{}", model::STATE_NAMES.join(","))?;
    let t0 = transient as f64 * params.period();
    for (i, s) in ins.series.iter().enumerate() {
        write!(w, "{}", t0 + i as f64 * ins.h)?;
        for v in s {
            write!(w, ",{v}")?;
        }
        writeln!(w)?;
    }
    crate::outputs::write_durable(path, &w)
}
