//! `rotorsweep info FILE [--recover OUT]`: the integrity report of a hits file, and salvage
//! of its complete chunks.

use crate::cli::InfoArgs;

pub fn run(a: InfoArgs) -> anyhow::Result<()> {
    let (info, bytes) = rotorsweep::hitfile::file_info(&a.file)?;
    print!("{info}");
    if let Some(out) = &a.recover {
        let kept = rotorsweep::hitfile::recover_into(&bytes, out)?;
        println!(
            "recovered:   {kept} hit messages from complete chunks into {}",
            out.display()
        );
        return Ok(());
    }
    if let Some(e) = &info.scan.error {
        anyhow::bail!(
            "{}: {e}; run `rotorsweep info {} --recover OUT.mcap` to salvage the complete chunks",
            a.file.display(),
            a.file.display()
        );
    }
    Ok(())
}
