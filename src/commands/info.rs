//! `rotorsweep info FILE [--recover OUT]`: the integrity report of a hits file, and salvage
//! of its complete chunks.

use std::fmt::Write;

use crate::cli::InfoArgs;

pub fn run(a: InfoArgs, out: &mut String) -> anyhow::Result<()> {
    let (info, bytes) = rotorsweep::jobs::info::file_info(&a.file)?;
    write!(out, "{info}")?;
    if let Some(to) = &a.recover {
        let kept = rotorsweep::jobs::info::recover_into(&a.file, &bytes, to, a.force)?;
        writeln!(
            out,
            "recovered:   {kept} hit messages from complete chunks into {}",
            to.display()
        )?;
        return Ok(());
    }
    if let Some(e) = &info.scan.error {
        anyhow::bail!(
            "{}: {e}; run `rotorsweep info {} --recover OUT.mcap` to salvage the complete chunks",
            a.file.display(),
            a.file.display()
        );
    }
    if !info.complete() {
        anyhow::bail!(
            "{}: holds {} of {} points (a part of a scan)",
            a.file.display(),
            info.points,
            info.expected_points().map_or("?".into(), |n| n.to_string())
        );
    }
    Ok(())
}
