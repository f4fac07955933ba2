//! `rotorsweep merge DIR... --out DIR`: finished shards into one scan directory.

use crate::cli::MergeArgs;

pub fn run(a: MergeArgs) -> anyhow::Result<()> {
    for f in rotorsweep::merge::merge(&a.dirs, &a.out, a.force)? {
        println!("wrote {}", f.display());
    }
    Ok(())
}
