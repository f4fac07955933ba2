//! `rotorsweep merge DIR... --out DIR`: finished shards into one scan directory.

use std::fmt::Write;

use crate::cli::MergeArgs;

pub fn run(a: MergeArgs, out: &mut String) -> anyhow::Result<()> {
    for f in rotorsweep::jobs::merge::merge(&a.dirs, &a.out, a.force)? {
        writeln!(out, "wrote {}", f.display())?;
    }
    Ok(())
}
