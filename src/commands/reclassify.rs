//! `rotorsweep reclassify FILE --out DIR`: a new summary from recorded hits, no integration.

use std::fmt::Write;

use rotorsweep::outputs::SUMMARY;

use crate::cli::ReclassifyArgs;

pub fn run(a: ReclassifyArgs, out: &mut String) -> anyhow::Result<()> {
    let counts =
        rotorsweep::jobs::reclassify::reclassify(&a.file, a.tol, a.max_period, &a.out, a.force)?;
    writeln!(out, "classes:  {counts}")?;
    writeln!(out, "summary:  {}", a.out.join(SUMMARY).display())?;
    Ok(())
}
