//! Adapter choice: `UVO_ADAPTER=<substring>` overrides; otherwise discrete >
//! integrated > virtual > software (CPU) > other.

use anyhow::{bail, Result};

/// The message for a machine with no usable adapter: it says how to get one.
pub const NO_ADAPTER_HELP: &str = "no GPU adapter found (Vulkan, Metal or DX12).\n\
On Linux without a GPU, install the Vulkan software driver (Mesa lavapipe):\n    \
sudo apt-get install -y mesa-vulkan-drivers libvulkan1\n\
then run again; `uvo info` shows the adapter that will be used.\n\
With a driver installed where the loader does not look, point it at the driver's manifest with\n    \
VK_ICD_FILENAMES=/usr/share/vulkan/icd.d/lvp_icd.x86_64.json (for example);\n\
with several adapters, UVO_ADAPTER=NAME picks one by (part of) its name.";

fn rank(t: wgpu::DeviceType) -> u32 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    }
}

/// Picks one adapter from the list, by (part of) its name when one is wanted
/// (`UVO_ADAPTER`).
pub fn choose(adapters: Vec<wgpu::Adapter>, wanted: Option<&str>) -> Result<wgpu::Adapter> {
    let compute_capable: Vec<wgpu::Adapter> = adapters
        .into_iter()
        .filter(|a| {
            a.get_downlevel_capabilities()
                .flags
                .contains(wgpu::DownlevelFlags::COMPUTE_SHADERS)
        })
        .collect();
    if compute_capable.is_empty() {
        // A driver that cannot map its memory under `ulimit -v` is not
        // found at all: the limit, not a missing driver, is then the cause.
        if let Some(limit) = crate::host_memory::address_space_limit() {
            bail!(
                "no GPU adapter could be opened under the address-space limit (ulimit -v) of {}: \
                 GPU drivers (lavapipe included) map more than that; raise the limit \
                 (ulimit -v unlimited) and run again.\n{NO_ADAPTER_HELP}",
                crate::host_memory::format_bytes(limit as f64)
            );
        }
        bail!("{NO_ADAPTER_HELP}");
    }
    if let Some(w) = wanted.filter(|w| !w.is_empty()) {
        let lw = w.to_lowercase();
        let names: Vec<String> = compute_capable.iter().map(|a| a.get_info().name).collect();
        return compute_capable
            .into_iter()
            .find(|a| a.get_info().name.to_lowercase().contains(&lw))
            .ok_or_else(|| {
                anyhow::anyhow!(
                    "adapter {w:?} (UVO_ADAPTER, or the name asked for) matches no adapter; available: {}",
                    names.join(", ")
                )
            });
    }
    let mut v = compute_capable;
    v.sort_by_key(|a| {
        let i = a.get_info();
        // Prefer Vulkan/Metal/DX12 over GL for the same device type.
        let backend = if i.backend == wgpu::Backend::Gl { 1 } else { 0 };
        (rank(i.device_type), backend)
    });
    Ok(v.into_iter().next().expect("non-empty"))
}
