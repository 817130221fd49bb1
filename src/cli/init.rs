use std::path::PathBuf;
use uvo::model::{flownets, Checkpoint, NetworkConfig, Parameters};

#[derive(clap::Args)]
pub struct InitArgs {
    /// A preset (paper, tiny, small, micro) or a network config TOML file.
    #[arg(long)]
    pub preset: String,
    /// Seed of the initialisation (same seed, same checkpoint).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Load the nine encoder convolutions from a FlowNetS safetensors file
    /// (see tools/convert_flownets.py for the expected names).
    #[arg(long)]
    pub init_encoder: Option<PathBuf>,
    /// Checkpoint to write (safetensors).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(args: InitArgs) -> anyhow::Result<()> {
    let mut inputs = vec![("--preset", std::path::Path::new(&args.preset))];
    inputs.extend(
        args.init_encoder
            .iter()
            .map(|p| ("--init-encoder", p.as_path())),
    );
    let _claim = super::outputs::claim(&[super::outputs::file("--out", &args.out)], &inputs)?;
    let cfg = NetworkConfig::from_preset_or_file(&args.preset)?;
    let mut params = Parameters::init(&cfg, args.seed)?;
    if let Some(path) = &args.init_encoder {
        let n = flownets::load_encoder(&mut params, path)?;
        eprintln!("loaded {n} encoder tensors from {}", path.display());
    }
    Checkpoint::new(params.clone()).save(&args.out)?;
    println!(
        "wrote {} ({} parameters, {} tensors)",
        args.out.display(),
        params.count(),
        params.names.len()
    );
    Ok(())
}
