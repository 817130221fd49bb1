//! The adapter's measured FMA ceiling (GFLOP/s), from a short probe kernel
//! run in the same process as the kernels it is compared with.

use super::timer;
use crate::gpu::kernel::grid_1d;
use crate::gpu::{Gpu, KernelSpec};
use anyhow::Result;

const PROBE_WGSL: &str = uvo_engine::shaders::FMA_PROBE.source;
/// FMAs per loop iteration of the probe (2 vec4 chains x 4 steps).
const FMAS_PER_ITERATION: f64 = 32.0;
const WG: u32 = 64;

crate::kernel_params! {
    /// `shaders/fma_probe.wgsl`
    struct ProbeParams { iterations: u32, grid_x: u32, m: f32, c: f32 }
}

pub struct Ceiling {
    pub gflops: f64,
    pub median_ms: f64,
    pub clock: timer::Clock,
}

/// Invocations and loop length sized so one probe runs for a few
/// milliseconds: a CPU adapter has a few SIMD lanes, a GPU many thousands.
/// Short on purpose: on a shared CPU a long dispatch is time-sliced with
/// other processes (measured on the 2-core build machine: a 0.4 s probe
/// reached 17 GFLOP/s, a 5 ms one 40), and the ceiling should be the
/// adapter's best, not its share of a busy machine.
fn probe_size(gpu: &Gpu) -> (u32, u32) {
    match gpu.info.device_type {
        wgpu::DeviceType::Cpu => (128, 512),
        _ => (16384, 4096),
    }
}

pub fn measure(gpu: &Gpu, replays: usize) -> Result<Ceiling> {
    let (workgroups, iterations) = probe_size(gpu);
    let grid = grid_1d(workgroups, gpu.limits.max_compute_workgroups_per_dimension);
    let sink = gpu.storage_buffer("uvo.bench.fma_sink", (workgroups * WG * 4) as u64);
    let spec = KernelSpec::new("fma_probe", PROBE_WGSL, "fma_probe").with("WG", WG as f64);
    let d = gpu.dispatch(
        &spec,
        &ProbeParams {
            iterations,
            grid_x: grid[0],
            m: 0.999,
            c: 0.001,
        },
        &[&sink],
        grid,
    )?;
    let t = timer::time(gpu, &[d], 2, replays)?;
    let flops = 2.0 * FMAS_PER_ITERATION * iterations as f64 * (workgroups * WG) as f64;
    let median_ms = t.median_ms();
    Ok(Ceiling {
        gflops: flops / (median_ms * 1e6),
        median_ms,
        clock: t.clock,
    })
}
