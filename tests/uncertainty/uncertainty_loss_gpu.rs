//! The loss kernels against the f64 reference (`reference::losses`) on
//! random batches with shapes that are not multiples of anything, forward
//! (loss, parts, non-PD counts) and backward (gradient w.r.t. the outputs),
//! for all four losses; determinism; the graph-op contract.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use uvo::gpu::Gpu;
use uvo::graph::check::check_op;
use uvo::graph::LossEvaluator;
use uvo::graph::Op;
use uvo::ops::uvo_loss::{self, LossConfig, LossKind, UvoLoss};
use uvo::reference::losses;

fn f32s(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

#[test]
fn loss_shaders_validate_with_naga() {
    for (name, src) in [
        ("uvo_loss (terms)", uvo_loss::TERMS_SHADER),
        ("uvo_loss_grad", uvo_loss::GRAD_SHADER),
        ("uvo_loss_scalars", uvo_loss::SCALARS_SHADER),
    ] {
        let module = naga::front::wgsl::parse_str(src)
            .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::all(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
    }
}

/// The Rust side assembles each shader in the order its `// requires:` line
/// names (the order `tests/engine/shaders_validate.rs` validates).
#[test]
fn assembled_shaders_follow_their_requires_lines() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    for (file, assembled) in [
        ("uvo_loss.wgsl", uvo_loss::TERMS_SHADER),
        ("uvo_loss_grad.wgsl", uvo_loss::GRAD_SHADER),
        ("uvo_loss_scalars.wgsl", uvo_loss::SCALARS_SHADER),
        ("se3_kernels.wgsl", uvo::ops::se3::ACCUMULATE_SHADER),
        ("se3_exp_log.wgsl", uvo::ops::se3::EXP_LOG_SHADER),
    ] {
        let own = std::fs::read_to_string(dir.join(file)).unwrap();
        let mut want = String::new();
        if let Some(list) = own
            .lines()
            .next()
            .and_then(|l| l.strip_prefix("// requires:"))
        {
            for dep in list.split_whitespace() {
                want += &std::fs::read_to_string(dir.join(dep)).unwrap();
            }
        }
        want += &own;
        assert!(
            want == assembled,
            "{file}: the Rust concat! order differs from its requires line"
        );
    }
}

/// Runs kernel and reference on the same (f32-rounded) inputs; returns the
/// relative errors of the loss and the gradient.
fn compare(
    gpu: &std::sync::Arc<Gpu>,
    cfg: LossConfig,
    batch: usize,
    steps: usize,
    seed: u64,
) -> (f64, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (out, gt) = losses::random_inputs(&mut rng, batch, steps);
    let (out32, gt32) = (f32s(&out), f32s(&gt));
    // The reference sees exactly the f32 values the kernel sees.
    let out64: Vec<f64> = out32.iter().map(|&x| x as f64).collect();
    let gt64: Vec<f64> = gt32.iter().map(|&x| x as f64).collect();
    let want = losses::loss(&cfg, &out64, &gt64, batch, steps);
    let plan = LossEvaluator::new(gpu, UvoLoss::new(cfg, batch, steps).unwrap()).unwrap();
    let got = plan.run(&out32, &gt32).unwrap();
    let scale = want
        .loss
        .abs()
        .max(want.l_inc.abs())
        .max(want.l_comp.abs())
        .max(1.0);
    let loss_err = [
        (got.loss, want.loss),
        (got.l_inc, want.l_inc),
        (got.l_comp, want.l_comp),
    ]
    .iter()
    .map(|&(g, w)| (g as f64 - w).abs() / scale)
    .fold(0.0, f64::max);
    let gscale = want.grad.iter().fold(0.0f64, |a, g| a.max(g.abs()));
    let grad_err = got
        .grad
        .iter()
        .zip(&want.grad)
        .map(|(&g, &w)| (g as f64 - w).abs())
        .fold(0.0, f64::max)
        / gscale;
    assert_eq!(
        (got.nonpd, got.failed),
        (want.nonpd, want.failed),
        "{} non-PD counts",
        cfg.kind.name()
    );
    (loss_err, grad_err)
}

#[test]
fn gpu_loss_and_gradient_match_the_f64_reference() {
    let gpu = Gpu::shared().expect("a GPU adapter");
    let mut seed = 20;
    for kind in [
        LossKind::Mse,
        LossKind::Nll,
        LossKind::MseComposed,
        LossKind::Uvo,
    ] {
        for (batch, steps, window) in [(3, 7, 5), (2, 5, 3), (1, 1, 5), (2, 3, 8)] {
            seed += 1;
            let (le, ge) = compare(&gpu, LossConfig::new(kind, window), batch, steps, seed);
            println!("{:>12} B={batch} L={steps} W={window}: loss rel err {le:.2e}, grad max err / max|grad| {ge:.2e}", kind.name());
            assert!(le < 1e-5, "{} loss error {le:.3e}", kind.name());
            assert!(ge < 1e-4, "{} gradient error {ge:.3e}", kind.name());
        }
    }
}

/// Six different per-axis weights (spreads 0.01..0.35, weights 8..10 000)
/// reach the kernel as they reach the reference. The random errors are of
/// order 0.1 on every axis, so tiny spreads would only measure f32's
/// rounding of `log`, not the weighting.
#[test]
fn gpu_standardised_squared_losses_match_the_f64_reference() {
    let gpu = Gpu::shared().expect("a GPU adapter");
    let std = [0.05, 0.04, 0.35, 0.01, 0.03, 0.02];
    for (kind, seed) in [(LossKind::Mse, 41), (LossKind::MseComposed, 42)] {
        let cfg = LossConfig::standardised(kind, 4, &std);
        let (le, ge) = compare(&gpu, cfg, 3, 7, seed);
        println!(
            "{:>12} standardised: loss rel err {le:.2e}, grad max err / max|grad| {ge:.2e}",
            kind.name()
        );
        assert!(
            le < 1e-5,
            "{} standardised loss error {le:.3e}",
            kind.name()
        );
        assert!(
            ge < 1e-4,
            "{} standardised gradient error {ge:.3e}",
            kind.name()
        );
    }
}

#[test]
fn gpu_counts_and_survives_non_pd_windows_like_the_reference() {
    let gpu = Gpu::shared().expect("a GPU adapter");
    let mut rng = ChaCha8Rng::seed_from_u64(30);
    let (batch, steps) = (4, 3);
    let (mut out, gt) = losses::random_inputs(&mut rng, batch, steps);
    for st in 0..batch * steps {
        for c in 9..12 {
            out[st * 12 + c] = rng.random_range(1.0..3.0);
        }
    }
    let cfg = LossConfig::new(LossKind::Uvo, 3);
    let out64: Vec<f64> = f32s(&out).iter().map(|&x| x as f64).collect();
    let gt64: Vec<f64> = f32s(&gt).iter().map(|&x| x as f64).collect();
    let want = losses::loss(&cfg, &out64, &gt64, batch, steps);
    assert!(want.nonpd > 0, "input must produce non-PD windows");
    let plan = LossEvaluator::new(&gpu, UvoLoss::new(cfg, batch, steps).unwrap()).unwrap();
    let got = plan.run(&f32s(&out), &f32s(&gt)).unwrap();
    assert_eq!(got.nonpd, want.nonpd);
    assert_eq!(got.failed, want.failed);
    assert!(got.grad.iter().all(|g| g.is_finite()));
    assert_eq!(got.loss.is_nan(), want.failed > 0);
}

#[test]
fn gpu_loss_is_deterministic() {
    let gpu = Gpu::shared().expect("a GPU adapter");
    let mut rng = ChaCha8Rng::seed_from_u64(40);
    let (batch, steps) = (5, 9);
    let (out, gt) = losses::random_inputs(&mut rng, batch, steps);
    let plan = LossEvaluator::new(
        &gpu,
        UvoLoss::new(LossConfig::new(LossKind::Uvo, 5), batch, steps).unwrap(),
    )
    .unwrap();
    let a = plan.run(&f32s(&out), &f32s(&gt)).unwrap();
    let b = plan.run(&f32s(&out), &f32s(&gt)).unwrap();
    assert_eq!(a.loss.to_bits(), b.loss.to_bits());
    assert!(a
        .grad
        .iter()
        .zip(&b.grad)
        .all(|(x, y)| x.to_bits() == y.to_bits()));
}

#[test]
fn as_a_graph_op_it_passes_the_graph_check_for_all_kinds() {
    // check_op runs the op inside a compiled plan and differentiates
    // sum((loss + r0)^2) + sum((stats + r)^2): the gradient through both
    // outputs is compared with finite differences of the f64 reference.
    let gpu = Gpu::shared().expect("a GPU adapter");
    let mut rng = ChaCha8Rng::seed_from_u64(50);
    let (batch, steps) = (2, 4);
    for kind in [
        LossKind::Mse,
        LossKind::Nll,
        LossKind::MseComposed,
        LossKind::Uvo,
    ] {
        let (out, gt) = losses::random_inputs(&mut rng, batch, steps);
        let cfg = LossConfig::new(kind, 3);
        let op = UvoLoss::new(cfg, batch, steps).unwrap();
        assert!(op
            .output_shapes(&[vec![batch, steps, 11], vec![batch, steps, 4, 4]])
            .is_err());
        assert!(op.differentiable_input(0) && !op.differentiable_input(1));
        let reference = move |v: &[Vec<f64>]| {
            let r = losses::loss(&cfg, &v[0], &v[1], batch, steps);
            vec![
                vec![r.loss],
                vec![r.l_inc, r.l_comp, r.nonpd as f64, r.failed as f64],
            ]
        };
        check_op(
            &gpu,
            op,
            &[
                (vec![batch, steps, 12], out),
                (vec![batch, steps, 4, 4], gt),
            ],
            reference,
            1e-4,
        )
        .unwrap_or_else(|e| panic!("{}: {e:#}", kind.name()));
    }
}

#[test]
fn bad_loss_shapes_are_refused() {
    assert!(UvoLoss::new(LossConfig::new(LossKind::Uvo, 9), 1, 10).is_err());
    assert!(UvoLoss::new(LossConfig::new(LossKind::Uvo, 1), 1, 10).is_err());
    assert!(UvoLoss::new(LossConfig::new(LossKind::Mse, 1), 1, 10).is_ok());
    assert!(UvoLoss::new(LossConfig::new(LossKind::Nll, 5), 0, 10).is_err());
}
