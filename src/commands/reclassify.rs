//! `rotorsweep reclassify FILE --out DIR`: a new summary from recorded hits, no integration.

use rotorsweep::outputs::SUMMARY;

use crate::cli::ReclassifyArgs;

pub fn run(a: ReclassifyArgs) -> anyhow::Result<()> {
    let counts = rotorsweep::hitfile::reclassify(&a.file, a.tol, a.max_period, &a.out, a.force)?;
    println!("classes:  {counts}");
    println!("summary:  {}", a.out.join(SUMMARY).display());
    Ok(())
}
