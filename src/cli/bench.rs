use uvo::bench::steps::{self, SizeOverrides};
use uvo::bench::{self, Options, Progress};
use uvo::gpu::Gpu;

#[derive(clap::Args)]
pub struct BenchArgs {
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// A short smoke run: fewer, smaller kernel shapes and replays, and each
    /// network at batch 1 x 2 pairs, timed once.
    #[arg(long)]
    pub quick: bool,
    /// Networks to time (training step and inference per frame pair), comma
    /// separated: presets (tiny, small, paper, micro) or network config TOML files.
    /// `paper` is very slow on a software adapter (lavapipe: about 5 minutes
    /// at its default batch 2 x 5 pairs, 3 repetitions; tiny: about 20 s).
    #[arg(long, value_delimiter = ',', default_value = "tiny")]
    pub presets: Vec<String>,
    /// Time no network (empty "steps").
    #[arg(long, conflicts_with_all = ["presets", "batch", "steps", "reps"])]
    pub no_steps: bool,
    /// Time only the networks (empty "kernels"; the FMA probe still runs).
    #[arg(long, conflicts_with = "no_steps")]
    pub no_kernels: bool,
    /// Sequences per batch for every network (default: 8; paper 2; --quick 1).
    #[arg(long)]
    pub batch: Option<usize>,
    /// Frame pairs per sequence for every network (default: 5; --quick 2).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Timed repetitions per network, after one warm-up (default: 3; --quick 1).
    #[arg(long)]
    pub reps: Option<usize>,
    /// Profile a training step dispatch by dispatch instead: the first of
    /// --presets at --batch (default 8) x --steps pairs (default 8), over
    /// --reps steps (default 5) after a warm-up. With --stream: the
    /// streaming step of `Odometry` (batch 1, one pair) over --reps steps
    /// (default 20).
    #[arg(long, conflicts_with_all = ["no_steps", "no_kernels", "quick"])]
    pub profile: bool,
    /// Also stream frames one at a time through `Odometry` (batch 1, the
    /// LSTM state carried) for each of --presets, and report the per-frame
    /// latency (median, 99th percentile, start-up, first frame).
    #[arg(long, conflicts_with_all = ["no_steps"])]
    pub stream: bool,
    /// With --stream: frames timed per network (default 200; --quick 10).
    #[arg(long, requires = "stream")]
    pub frames: Option<usize>,
    /// With --profile: also write the Chrome trace-event JSON (Perfetto, chrome://tracing) here.
    #[arg(long, requires = "profile")]
    pub trace: Option<std::path::PathBuf>,
}

pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    if args.profile {
        return profile(&args);
    }
    let networks = if args.no_steps {
        Vec::new()
    } else {
        steps::cases(
            &args.presets,
            SizeOverrides {
                batch: args.batch,
                steps: args.steps,
                reps: args.reps,
            },
            args.quick,
        )?
    };
    let stream = if args.stream {
        let frames = args.frames.unwrap_or(if args.quick { 10 } else { 200 });
        if frames == 0 {
            anyhow::bail!("--frames must be at least 1");
        }
        networks
            .iter()
            .map(|c| uvo::bench::stream::StreamCase {
                preset: c.preset.clone(),
                config: c.config.clone(),
                frames,
            })
            .collect()
    } else {
        Vec::new()
    };
    let opts = Options {
        quick: args.quick,
        kernels: !args.no_kernels,
        steps: networks,
        stream,
    };
    let gpu = Gpu::new()?;
    let json = args.json;
    let report = bench::run(&gpu, &opts, |p| {
        if !json {
            progress_line(p);
        }
    })?;
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.to_text());
    }
    Ok(())
}

/// Progress on stderr, so that stdout holds only the table (or the JSON).
pub fn progress_line(p: Progress) {
    match p {
        Progress::Kernel(f) => eprintln!(
            "  {:<18} {:>10.3} ms {:>8.2} GFLOP/s  {}",
            f.name, f.median_ms, f.gflops, f.shape
        ),
        Progress::StepStart(c) => eprintln!(
            "  timing network {} (batch {} x {} pairs, {} repetitions after a warm-up) ...",
            c.preset, c.size.batch, c.size.steps, c.size.reps
        ),
        Progress::Step(f) => eprintln!(
            "  {:<18} train {:.2} ms/pair, infer {:.2} ms/pair",
            f.preset, f.train_ms_per_pair, f.infer_ms_per_pair
        ),
        Progress::StreamStart(c) => eprintln!(
            "  streaming network {} ({} frames through Odometry::step) ...",
            c.preset, c.frames
        ),
        Progress::Stream(f) => eprintln!(
            "  {:<18} stream median {:.2} ms/frame, p99 {:.2}",
            f.preset, f.median_ms, f.p99_ms
        ),
    }
}

fn profile(args: &BenchArgs) -> anyhow::Result<()> {
    let outputs: Vec<_> = args
        .trace
        .iter()
        .map(|p| super::outputs::file("--trace", p))
        .collect();
    let _claim = super::outputs::claim(&outputs, &[])?;
    let o = uvo::bench::profile::ProfileOptions {
        preset: args
            .presets
            .first()
            .cloned()
            .unwrap_or_else(|| "tiny".into()),
        batch: args.batch.unwrap_or(8),
        seq_len: args.steps.unwrap_or(8),
        steps: args.reps.unwrap_or(5),
    };
    let gpu = Gpu::new()?;
    let p = if args.stream {
        if args.batch.is_some() || args.steps.is_some() || args.frames.is_some() {
            anyhow::bail!("--profile --stream profiles one frame pair at batch 1 over --reps steps: --batch, --steps and --frames do not apply");
        }
        let o = uvo::bench::profile::ProfileOptions {
            steps: args.reps.unwrap_or(20),
            ..o
        };
        uvo::bench::profile::profile_stream(&gpu, &o)?
    } else {
        uvo::bench::profile::profile_training(&gpu, &o)?
    };
    if let Some(path) = &args.trace {
        uvo::files::write_atomic(path, p.trace_json()?.as_bytes())?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&p)?);
    } else {
        print!("{}", p.to_text(0.005));
    }
    Ok(())
}
