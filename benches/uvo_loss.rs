//! Time of one forward + backward of the training losses on the GPU (the
//! plan's dispatches, one submit, waited), and of the f64 reference on the
//! CPU for scale. `cargo bench --bench uvo_loss` (UVO_ADAPTER picks the
//! adapter). Prints one JSON line per case.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::time::Instant;
use uvo::gpu::Gpu;
use uvo::graph::LossEvaluator;
use uvo::ops::uvo_loss::{LossConfig, LossKind, UvoLoss};
use uvo::reference::losses;

fn main() -> anyhow::Result<()> {
    let gpu = Gpu::shared()?;
    let cases = [
        (LossKind::Uvo, 16, 32, 5),
        (LossKind::Uvo, 4, 8, 5),
        (LossKind::Nll, 16, 32, 5),
        (LossKind::MseComposed, 16, 32, 5),
    ];
    for (kind, batch, steps, window) in cases {
        let cfg = LossConfig::new(kind, window);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (out, gt) = losses::random_inputs(&mut rng, batch, steps);
        let (o32, g32): (Vec<f32>, Vec<f32>) = (
            out.iter().map(|&v| v as f32).collect(),
            gt.iter().map(|&v| v as f32).collect(),
        );
        let plan = LossEvaluator::new(&gpu, UvoLoss::new(cfg, batch, steps)?)?;
        plan.run(&o32, &g32)?; // compiles pipelines, uploads
        let iters = 20;
        let t = Instant::now();
        for _ in 0..iters {
            gpu.run(plan.plan().dispatches())?;
        }
        let gpu_ms = t.elapsed().as_secs_f64() * 1e3 / iters as f64;
        let t = Instant::now();
        let cpu_iters = 3;
        for _ in 0..cpu_iters {
            std::hint::black_box(losses::loss(&cfg, &out, &gt, batch, steps));
        }
        let cpu_ms = t.elapsed().as_secs_f64() * 1e3 / cpu_iters as f64;
        println!(
            "{{\"bench\":\"uvo_loss\",\"loss\":\"{}\",\"batch\":{batch},\"steps\":{steps},\"window\":{window},\"terms\":{},\"adapter\":{:?},\"gpu_forward_backward_ms\":{gpu_ms:.3},\"cpu_f64_reference_ms\":{cpu_ms:.3}}}",
            kind.name(),
            plan.loss_op.n_terms * batch,
            gpu.info.name
        );
    }
    Ok(())
}
