use anyhow::{bail, Context};
use std::path::PathBuf;
use uvo::data::synth::{self, SynthConfig};
use uvo::gpu::Gpu;

#[derive(clap::Args)]
pub struct SynthArgs {
    /// Output root (KITTI odometry layout: sequences/NN/..., poses/NN.txt, synth.json).
    #[arg(long)]
    pub out: PathBuf,
    /// Number of sequences (00, 01, ...).
    #[arg(long, default_value_t = 1)]
    pub sequences: usize,
    /// Frames per sequence (default 500; with --trajectory, all its poses).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Image size WIDTHxHEIGHT.
    #[arg(long, default_value = "416x128")]
    pub size: String,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Drive the poses of this KITTI pose file instead of the driving model.
    #[arg(long)]
    pub trajectory: Option<PathBuf>,
    /// Routes revisit earlier places (block loops); revisits go to sequences/NN/loops.txt.
    #[arg(long)]
    pub loops: bool,
    /// Supersampling: SxS rays per pixel (1-4).
    #[arg(long, default_value_t = 1)]
    pub samples: u32,
    /// Number of the first sequence written.
    #[arg(long, default_value_t = 0)]
    pub first_sequence: usize,
    /// Also write the ground-truth optical flow of every frame pair
    /// (sequences/NN/flow/IIIIII.png: frame i-1 to frame i, KITTI flow_occ 16-bit PNG).
    #[arg(long)]
    pub flow: bool,
    /// Replace the contents of a non-empty --out (refused without it). The new
    /// world replaces the old one only once it is complete.
    #[arg(long)]
    pub overwrite: bool,
}

pub fn parse_size(text: &str) -> anyhow::Result<(u32, u32)> {
    let Some((w, h)) = text.split_once(['x', 'X']) else {
        bail!("--size {text:?}: expected WIDTHxHEIGHT, e.g. 416x128");
    };
    let w: u32 = w
        .trim()
        .parse()
        .with_context(|| format!("--size {text:?}: width is not a number"))?;
    let h: u32 = h
        .trim()
        .parse()
        .with_context(|| format!("--size {text:?}: height is not a number"))?;
    Ok((w, h))
}

pub fn run(args: SynthArgs) -> anyhow::Result<()> {
    let inputs: Vec<(&str, &std::path::Path)> = args
        .trajectory
        .iter()
        .map(|p| ("--trajectory", p.as_path()))
        .collect();
    let _claim = super::outputs::claim(&[super::outputs::folder("--out", &args.out)], &inputs)?;
    let (width, height) = parse_size(&args.size)?;
    let mut cfg = SynthConfig::new(&args.out);
    cfg.sequences = args.sequences;
    cfg.frames = args.frames;
    cfg.width = width;
    cfg.height = height;
    cfg.seed = args.seed;
    cfg.trajectory = args.trajectory;
    cfg.loops = args.loops;
    cfg.samples = args.samples;
    cfg.first_sequence = args.first_sequence;
    cfg.flow = args.flow;
    cfg.overwrite = args.overwrite;
    synth::check_options(&cfg)?;
    let gpu = Gpu::new()?;
    let expected = match (&cfg.trajectory, cfg.frames) {
        (_, Some(f)) => f * cfg.sequences,
        (None, None) => synth::DEFAULT_FRAMES * cfg.sequences,
        // Only for the progress bar: generate() reads (and checks) the file itself.
        (Some(p), None) => {
            std::fs::read_to_string(p)
                .map(|t| t.lines().filter(|l| !l.trim().is_empty()).count())
                .unwrap_or(0)
                * cfg.sequences
        }
    };
    let bar = indicatif::ProgressBar::new(expected as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} frames  {per_sec}  ETA {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let start = std::time::Instant::now();
    let summary = synth::generate(&gpu, &cfg, |n| bar.set_position(n as u64))?;
    bar.finish_and_clear();
    let wall = start.elapsed().as_secs_f64();
    println!(
        "uvo synth: {} frames in {} sequence(s) [{}] at {}x{} on {}: {:.1} s ({:.2} frames/s; render+write {:.2} frames/s) -> {}",
        summary.frames,
        summary.sequences.len(),
        summary.sequences.join(", "),
        width,
        height,
        gpu.info.name,
        wall,
        summary.frames as f64 / wall,
        summary.frames as f64 / summary.render_seconds.max(1e-9),
        args.out.display()
    );
    if let Some(share) = summary.flow_valid_share {
        println!(
            "uvo synth: flow of {} frame pairs, {:.1} % of the vectors valid, {:.2} s computing them from the depth maps",
            summary.flow_pairs,
            100.0 * share,
            summary.flow_seconds
        );
    }
    Ok(())
}
