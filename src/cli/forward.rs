use std::path::PathBuf;

#[derive(clap::Args)]
pub struct ForwardArgs {
    /// Network checkpoint (safetensors).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// safetensors with `images` [B, T+1, 3, H, W] (float32, normalised) and,
    /// with --grad, `grad_outputs` [B, T, 12].
    #[arg(long)]
    pub input: PathBuf,
    /// safetensors to write: `outputs` [B, T, 12] (LSTM state from zero).
    #[arg(long)]
    pub output: PathBuf,
    /// Also write the gradient of sum(outputs * grad_outputs) for every
    /// parameter, under the parameter's name.
    #[arg(long)]
    pub grad: bool,
}

pub fn run(args: ForwardArgs) -> anyhow::Result<()> {
    let _claim = super::outputs::claim(
        &[super::outputs::file("--output", &args.output)],
        &[("--checkpoint", &args.checkpoint), ("--input", &args.input)],
    )?;
    uvo::model::forward_file::run(&args.checkpoint, &args.input, &args.output, args.grad)?;
    println!("wrote {}", args.output.display());
    Ok(())
}
