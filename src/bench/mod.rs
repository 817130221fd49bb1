//! Benchmarks on the current adapter (`uvo bench`, `cargo bench`): per
//! kernel the median time of recorded dispatches, GFLOP/s, and the ratio to
//! the adapter's FMA ceiling measured in the same process; per network
//! (`steps`) the training-step and inference time per frame pair.

pub mod cases;
pub mod ceiling;
pub mod profile;
pub mod report;
pub mod steps;
pub mod stream;
pub mod timer;

use crate::gpu::info::device_type_name;
use crate::gpu::{Dispatch, Gpu};
use crate::ops::conv2d::Kernel;
use crate::ops::conv2d_tune;
use anyhow::{Context as _, Result};
use report::{AdapterSummary, KernelFigure, Report, StepFigure};
use std::sync::Arc;

#[derive(Clone, Debug)]
pub struct Options {
    /// Fewer, smaller shapes and replays: a smoke run, not a measurement.
    pub quick: bool,
    /// Time the kernel cases (false: only the FMA probe and the networks).
    pub kernels: bool,
    /// The networks to time, in order (empty: no `"steps"`).
    pub steps: Vec<steps::StepCase>,
    /// The networks to stream frame by frame (empty: no `"stream"`).
    pub stream: Vec<stream::StreamCase>,
}

impl Options {
    /// Every kernel case and the `tiny` network at its default size.
    pub fn standard(quick: bool) -> Result<Self> {
        Ok(Options {
            quick,
            kernels: true,
            steps: steps::cases(&["tiny".to_string()], Default::default(), quick)?,
            stream: Vec::new(),
        })
    }
}

/// What `run` reports as it goes.
pub enum Progress<'a> {
    Kernel(&'a KernelFigure),
    /// A network is about to be timed (this can take minutes).
    StepStart(&'a steps::StepCase),
    Step(&'a StepFigure),
    /// A network is about to be streamed.
    StreamStart(&'a stream::StreamCase),
    Stream(&'a stream::StreamFigure),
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
    Ok(KernelFigure {
        name: name.to_string(),
        shape,
        median_ms,
        gflops,
        ratio_to_ceiling: gflops / ceiling_gflops,
        replays,
    })
}

/// The whole benchmark: every case's kernels, then the ceiling, then the
/// networks. `progress` hears about each figure as it is measured.
///
/// The FMA probe runs before the first case and again after every case, and
/// the ceiling is the best it reached: on a shared machine the share of the
/// CPU (for lavapipe) drifts, and the highest probe is the conservative
/// denominator (it can only lower the ratios).
pub fn run(gpu: &Arc<Gpu>, opts: &Options, mut progress: impl FnMut(Progress)) -> Result<Report> {
    let probe_replays = if opts.quick { 3 } else { 7 };
    let mut ceiling = ceiling::measure(gpu, probe_replays)?;
    let mut kernels = Vec::new();
    if opts.kernels {
        ceiling = time_kernels(
            gpu,
            opts.quick,
            probe_replays,
            ceiling,
            &mut kernels,
            &mut progress,
        )?;
    }
    for k in &mut kernels {
        k.ratio_to_ceiling = k.gflops / ceiling.gflops;
    }
    let mut step_figures = Vec::with_capacity(opts.steps.len());
    for case in &opts.steps {
        progress(Progress::StepStart(case));
        let f = steps::measure(gpu, case)?;
        progress(Progress::Step(&f));
        step_figures.push(f);
    }
    let mut stream_figures = Vec::with_capacity(opts.stream.len());
    for case in &opts.stream {
        progress(Progress::StreamStart(case));
        let f = stream::measure(gpu, case)?;
        progress(Progress::Stream(&f));
        stream_figures.push(f);
    }
    Ok(Report {
        adapter: AdapterSummary {
            name: gpu.info.name.clone(),
            backend: gpu.info.backend.to_str().to_string(),
            device_type: device_type_name(gpu.info.device_type).to_string(),
        },
        timing: ceiling.clock.name().to_string(),
        conv_tiles: match conv2d_tune::Mode::from_env(gpu)? {
            conv2d_tune::Mode::Rules => "rules",
            conv2d_tune::Mode::Tune { .. } => "autotune",
        }
        .to_string(),
        conv_operands: match crate::ops::conv2d_operands::Store::default_for(gpu) {
            crate::ops::conv2d_operands::Store::Buffers => "buffers",
            crate::ops::conv2d_operands::Store::Textures => "textures",
        }
        .to_string(),
        ceiling_gflops: ceiling.gflops,
        kernels,
        steps: step_figures,
        stream: stream_figures,
    })
}

/// Every conv2d case's three kernels and the GEMM, into `kernels` (ratios
/// not yet set); returns the best of `ceiling` and the FMA probes taken
/// after each case.
fn time_kernels(
    gpu: &Gpu,
    quick: bool,
    probe_replays: usize,
    mut ceiling: ceiling::Ceiling,
    kernels: &mut Vec<KernelFigure>,
    progress: &mut impl FnMut(Progress),
) -> Result<ceiling::Ceiling> {
    for (i, case) in cases::conv_cases(quick).iter().enumerate() {
        let s = &case.shape;
        let bufs = cases::ConvBuffers::new(gpu, s, 1000 + i as u64);
        for k in [
            Kernel::Forward,
            Kernel::BackwardData,
            Kernel::BackwardWeight,
        ] {
            let d = bufs
                .record(gpu, s, k)
                .with_context(|| format!("recording {} {}", cases::kernel_name(k), case.label))?;
            let shape = format!("{} ({})", cases::describe(s), case.label);
            let f = measure(
                gpu,
                cases::kernel_name(k),
                shape,
                s.flops_forward(),
                &d,
                f64::NAN,
                quick,
            )?;
            progress(Progress::Kernel(&f));
            kernels.push(f);
        }
        ceiling = best(ceiling, ceiling::measure(gpu, probe_replays)?);
    }
    let g = cases::GemmCase::square(gpu, cases::gemm_side(quick), 7);
    let d = g.record(gpu).context("recording gemm")?;
    let f = measure(
        gpu,
        "gemm",
        g.describe(),
        g.shape.flops(),
        &d,
        f64::NAN,
        quick,
    )?;
    progress(Progress::Kernel(&f));
    kernels.push(f);
    Ok(best(ceiling, ceiling::measure(gpu, probe_replays)?))
}

fn best(a: ceiling::Ceiling, b: ceiling::Ceiling) -> ceiling::Ceiling {
    if b.gflops > a.gflops {
        b
    } else {
        a
    }
}
