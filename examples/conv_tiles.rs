//! Times the conv2d kernels of one network's encoder at several register
//! tiles, side by side in one run, to choose `conv2d::default_tiles`:
//!
//!   cargo run --release --example conv_tiles -- [PRESET] [PAIRS] [ROUNDS]
//!
//! PRESET (default `small`) names the network, PAIRS (default 64, a
//! training step's batch 8 x 8) the frame pairs per convolution, ROUNDS
//! (default 3) how often the whole list is timed; the candidates alternate
//! within each round, so load drifts hit them alike. Each figure is the
//! median of the rounds' medians of 5 replays (one submit and wait each, the
//! packing dispatches included). `rule` marks the tile the rules pick.

use anyhow::Result;
use uvo::bench::cases::encoder;
use uvo::gpu::{Dispatch, Gpu};
use uvo::model::config::NetworkConfig;
use uvo::ops::conv2d::{default_tiles, max_tm4, max_tn, Kernel, Tiles};
use uvo::ops::conv2d_tune::{time_ms, Scratch};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// The rule's tile and register tiles around it (same workgroup).
fn tiles(rule: Tiles, kernel: Kernel) -> Vec<Tiles> {
    let mut out = vec![rule];
    let shapes: &[(u32, u32)] = match kernel {
        Kernel::Forward | Kernel::BackwardData => &[(2, 8), (4, 4), (4, 8), (2, 4), (3, 4)],
        Kernel::BackwardWeight => &[(2, 4), (4, 1), (4, 2), (2, 2), (4, 4)],
    };
    for &(tm4, tn) in shapes {
        let t = Tiles { tm4, tn, ..rule };
        if tm4 <= max_tm4(kernel) && tn <= max_tn(kernel) && !out.contains(&t) {
            out.push(t);
        }
    }
    out
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let preset = args.first().map_or("small", |s| s.as_str());
    let pairs: usize = args.get(1).map_or(Ok(64), |s| s.parse())?;
    let rounds: usize = args.get(2).map_or(Ok(3), |s| s.parse())?;
    let config = NetworkConfig::preset(preset)?;
    let gpu = Gpu::new()?;
    eprintln!(
        "{preset} encoder at {pairs} frame pairs on {}",
        gpu.info.name
    );
    println!("layer\tkernel\twg\ttm4\ttn\tmedian_ms\tvs_rule");
    for case in encoder(&config, preset, pairs) {
        let s = case.shape;
        let scratch = Scratch::new(&gpu, &s);
        let bound = scratch.bound();
        for kernel in [
            Kernel::Forward,
            Kernel::BackwardData,
            Kernel::BackwardWeight,
        ] {
            let list = tiles(default_tiles(&gpu, &s, kernel), kernel);
            let recorded: Vec<Vec<Dispatch>> = list
                .iter()
                .map(|t| bound.record(&gpu, &s, kernel, t))
                .collect::<Result<_>>()?;
            let mut times = vec![Vec::new(); list.len()];
            for _ in 0..rounds {
                for (i, d) in recorded.iter().enumerate() {
                    times[i].push(time_ms(&gpu, d, 5)?);
                }
            }
            let medians: Vec<f64> = times.into_iter().map(median).collect();
            for (i, t) in list.iter().enumerate() {
                println!(
                    "{}\t{kernel:?}\t{}\t{}\t{}\t{:.2}\t{:.2}{}",
                    case.label,
                    t.wg,
                    t.tm4,
                    t.tn,
                    medians[i],
                    medians[i] / medians[0],
                    if i == 0 { "\trule" } else { "" }
                );
            }
        }
    }
    Ok(())
}
