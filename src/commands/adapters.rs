//! `rotorsweep adapters`: the wgpu adapters this machine offers.

use std::fmt::Write;

pub fn run(out: &mut String) -> anyhow::Result<()> {
    let list = rotorsweep::engine::gpu::list_adapters();
    if list.is_empty() {
        writeln!(out, "no wgpu adapters found (for the software adapter: apt-get install mesa-vulkan-drivers libvulkan1)")?;
    }
    for (i, a) in list.iter().enumerate() {
        writeln!(out, "{i}: {}  driver: {}", a.label(), a.driver)?;
    }
    Ok(())
}
