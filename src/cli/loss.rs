//! `uvo loss`: one evaluation of a training loss and its gradient by the GPU
//! kernels training uses, from and to safetensors (for interop checks).

use anyhow::{bail, Result};
use clap::Args;
use std::path::PathBuf;
use uvo::gpu::Gpu;
use uvo::graph::LossEvaluator;
use uvo::loss_file::{read_loss_inputs, write_loss_outputs};
use uvo::ops::uvo_loss::{LossConfig, LossKind, UvoLoss};

#[derive(Args, Debug)]
pub struct LossArgs {
    /// uvo | nll | mse | mse-composed
    #[arg(long)]
    pub loss: String,
    /// Longest composed window W (windows of length 2..=W).
    #[arg(long, default_value_t = 5)]
    pub window: usize,
    /// safetensors with `outputs` [B, L, 12] and `gt_rel` [B, L, 4, 4] (float32).
    #[arg(long)]
    pub input: PathBuf,
    /// safetensors to write: `loss`, `l_inc`, `l_comp` [1] and `grad_outputs` [B, L, 12].
    #[arg(long)]
    pub output: PathBuf,
}

pub fn run(args: LossArgs) -> Result<()> {
    let _claim = super::outputs::claim(
        &[super::outputs::file("--output", &args.output)],
        &[("--input", &args.input)],
    )?;
    let Some(kind) = LossKind::parse(&args.loss) else {
        bail!(
            "--loss must be one of uvo, nll, mse, mse-composed, not {:?}",
            args.loss
        );
    };
    let inputs = read_loss_inputs(&args.input)?;
    let op = UvoLoss::new(
        LossConfig::new(kind, args.window),
        inputs.batch,
        inputs.steps,
    )?;
    let gpu = std::sync::Arc::new(Gpu::new()?);
    let r = LossEvaluator::new(&gpu, op)?.run(&inputs.outputs, &inputs.gt_rel)?;
    write_loss_outputs(
        &args.output,
        inputs.batch,
        inputs.steps,
        r.loss,
        r.l_inc,
        r.l_comp,
        &r.grad,
    )?;
    eprintln!(
        "uvo loss: {} B={} L={} W={}: loss {} (l_inc {}, l_comp {}), non-PD windows {} (failed {})",
        kind.name(),
        inputs.batch,
        inputs.steps,
        args.window,
        r.loss,
        r.l_inc,
        r.l_comp,
        r.nonpd,
        r.failed
    );
    Ok(())
}
