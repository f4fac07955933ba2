//! `rotorsweep view DIR`: write DIR/view.html, the interactive page of a finished scan.

use std::fmt::Write;

use rotorsweep::lock::DirLock;
use rotorsweep::sink::figure::Palette;
use rotorsweep::InputError;

use crate::cli::ViewArgs;

pub fn run(a: ViewArgs, out: &mut String) -> anyhow::Result<()> {
    let palette: Palette = match &a.classes {
        Some(c) => c.parse()?,
        None => Palette::default(),
    };
    if !a.dir.is_dir() {
        return Err(InputError::new(format!("view {}: not a directory", a.dir.display())).into());
    }
    let _lock = DirLock::acquire(&a.dir, "view")?;
    let (path, coverage) = rotorsweep::jobs::view::write_view(&a.dir, &palette, a.scope.scope())?;
    let kb = std::fs::metadata(&path)
        .map(|m| m.len() / 1024)
        .unwrap_or(0);
    writeln!(
        out,
        "wrote {} ({kb} KiB; open it in a browser)",
        path.display()
    )?;
    if let Some(label) = coverage.label() {
        writeln!(out, "{label}: the other points are left blank")?;
    }
    Ok(())
}
