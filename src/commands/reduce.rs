//! `rotorsweep reduce DIR --over omega,k --stat fraction:P1 --out DIR2`: a statistic of a
//! finished scan over some of its axes.

use std::fmt::Write;

use rotorsweep::jobs::reduce::{reduce, Request};
use rotorsweep::outputs::REDUCED;

use crate::cli::ReduceArgs;

pub fn run(a: ReduceArgs, out: &mut String) -> anyhow::Result<()> {
    let look = a.figure.look()?;
    let req = Request {
        over: &a.over,
        stat: &a.stat,
        bins: a.bins,
        force: a.force,
        look: &look,
        scope: a.scope.scope(),
    };
    let r = reduce(&a.dir, &req, &a.out)?;
    writeln!(
        out,
        "reduced:  {} rows over {} into {} cells of {}",
        r.rows,
        r.over.join(", "),
        r.cells,
        if r.kept.is_empty() {
            "(nothing)".to_string()
        } else {
            r.kept.join(" x ")
        }
    )?;
    writeln!(out, "stat:     {}", r.stat)?;
    if let Some(p) = &r.partial {
        writeln!(out, "view:     {p}")?;
    }
    writeln!(out, "table:    {}", a.out.join(REDUCED).display())?;
    if let Some(m) = &r.map {
        writeln!(out, "map:      {}", a.out.join(m).display())?;
    }
    Ok(())
}
