//! `uvo train`: headless batch training (library: `uvo::train`).

use uvo::gpu::Gpu;
use uvo::train::{train, TrainOptions};

/// `opts` is the command line itself: `TrainOptions` declares the flags.
pub fn run(opts: TrainOptions) -> anyhow::Result<()> {
    // Options are checked before the adapter opens: a typo fails at once.
    opts.validate()?;
    let mut inputs = vec![("--data", opts.data.as_path())];
    inputs.extend(
        opts.init_encoder
            .iter()
            .map(|p| ("--init-encoder", p.as_path())),
    );
    inputs.extend(
        opts.init_model
            .iter()
            .map(|p| ("--init-model", p.as_path())),
    );
    let _claim = super::outputs::claim(&[super::outputs::folder("--out", &opts.out)], &inputs)?;
    let gpu = Gpu::new()?;
    let out = train(&gpu, &opts)?;
    let first = out.losses.first().map(|l| l.1);
    let last = out.losses.last().map(|l| l.1);
    println!(
        "{} at step {}/{} ({} applied, {} skipped) in {:.1} s, {:.2} frames/s; loss {} -> {}",
        if out.interrupted {
            "stopped"
        } else {
            "finished"
        },
        out.step,
        out.total_steps,
        out.applied,
        out.skipped,
        out.seconds,
        out.frames_per_second,
        first.map_or("-".into(), |l| format!("{l:.4}")),
        last.map_or("-".into(), |l| format!("{l:.4}")),
    );
    if let Some(v) = &out.last_validation {
        match (v.t_rel_pct, v.r_deg_per_100m) {
            (Some(t), Some(r)) => {
                let ratios = match (v.t_ratio, v.r_ratio) {
                    (Some(a), Some(b)) => format!("; {a:.2}x / {b:.2}x the mean-motion baseline's"),
                    _ => String::new(),
                };
                let forward = v.step_correlation[2].map_or(String::new(), |c| {
                    format!("; forward-step correlation {c:.2}")
                });
                let yaw =
                    v.step_gain[4].map_or(String::new(), |g| format!(", yaw-step gain {g:.2}"));
                println!(
                    "validation: t_rel {t:.2} %, r_rel {r:.2} deg/100 m ({} segments){ratios}{forward}{yaw}",
                    v.segments
                )
            }
            _ => println!(
                "validation: no 100 m segment; mean step translation error {:.4} m",
                v.step_translation_error_m
            ),
        }
    }
    println!("run folder: {}", out.run_dir.display());
    if let Some(signal) = uvo::train::interrupt::signal().filter(|_| out.interrupted) {
        return Err(super::exit::ExitError::interrupted(
            signal,
            format!(
                "checkpoint written at step {}; continue with --resume",
                out.step
            ),
        ));
    }
    Ok(())
}
