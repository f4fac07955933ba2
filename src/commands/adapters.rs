//! `rotorsweep adapters`: the wgpu adapters this machine offers.

pub fn run() -> anyhow::Result<()> {
    let list = rotorsweep::engine::gpu::list_adapters();
    if list.is_empty() {
        println!("no wgpu adapters found (for the software adapter: apt-get install mesa-vulkan-drivers libvulkan1)");
    }
    for (i, a) in list.iter().enumerate() {
        println!("{i}: {}  driver: {}", a.label(), a.driver);
    }
    Ok(())
}
