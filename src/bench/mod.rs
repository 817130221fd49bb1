//! Benchmarks of the kernels on the current adapter (`uvo bench`,
//! `cargo bench`): median time of recorded dispatches, GFLOP/s, and the
//! ratio to the adapter's FMA ceiling measured in the same process.

pub mod cases;
pub mod ceiling;
pub mod report;
pub mod timer;

use crate::gpu::info::device_type_name;
use crate::gpu::{Dispatch, Gpu};
use crate::ops::conv2d::Kernel;
use anyhow::{Context as _, Result};
use report::{AdapterSummary, KernelFigure, Report};

#[derive(Clone, Copy, Debug)]
pub struct Options {
    /// Fewer, smaller shapes and replays: a smoke run, not a measurement.
    pub quick: bool,
}

/// Timed replays for a kernel whose one run took `first_ms`: about a second
/// of timing in total, at least 5 replays.
fn replays_for(first_ms: f64, quick: bool) -> usize {
    if quick {
        return 3;
    }
    ((1000.0 / first_ms.max(1e-3)) as usize).clamp(5, 50)
}

/// Times one recorded kernel and turns the median into a figure.
pub fn measure(
    gpu: &Gpu,
    name: &str,
    shape: String,
    flops: f64,
    dispatches: &[Dispatch],
    ceiling_gflops: f64,
    quick: bool,
) -> Result<KernelFigure> {
    let probe = timer::time(gpu, dispatches, 1, 1)?;
    let replays = replays_for(probe.median_ms(), quick);
    let t = timer::time(gpu, dispatches, 1, replays)?;
    let median_ms = t.median_ms();
    let gflops = flops / (median_ms * 1e6);
    Ok(KernelFigure { name: name.to_string(), shape, median_ms, gflops, ratio_to_ceiling: gflops / ceiling_gflops, replays })
}

/// The whole benchmark: ceiling, then every case's kernels. `progress`
/// hears about each figure as it is measured.
pub fn run(gpu: &Gpu, opts: Options, mut progress: impl FnMut(&KernelFigure)) -> Result<Report> {
    let ceiling = ceiling::measure(gpu, if opts.quick { 3 } else { 15 })?;
    let mut kernels = Vec::new();
    for (i, case) in cases::conv_cases(opts.quick).iter().enumerate() {
        let s = &case.shape;
        let bufs = cases::ConvBuffers::new(gpu, s, 1000 + i as u64);
        for k in [Kernel::Forward, Kernel::BackwardData, Kernel::BackwardWeight] {
            let d = bufs.record(gpu, s, k).with_context(|| format!("recording {} {}", cases::kernel_name(k), case.label))?;
            let shape = format!("{} ({})", cases::describe(s), case.label);
            let f = measure(gpu, cases::kernel_name(k), shape, s.flops_forward(), &d, ceiling.gflops, opts.quick)?;
            progress(&f);
            kernels.push(f);
        }
    }
    Ok(Report {
        adapter: AdapterSummary {
            name: gpu.info.name.clone(),
            backend: gpu.info.backend.to_str().to_string(),
            device_type: device_type_name(gpu.info.device_type).to_string(),
        },
        timing: ceiling.clock.name().to_string(),
        ceiling_gflops: ceiling.gflops,
        kernels,
        steps: Vec::new(),
    })
}
