//! Optimizer kernels against the f64 reference over several steps (with
//! clipping, weight decay and the schedule active), and state save/restore.

use rand::{Rng, SeedableRng};
use uvo::gpu::Gpu;
use uvo::ops::optim::{
    Method, Optimizer, OptimizerSettings, Schedule, SCALAR_GRAD_NORM, SCALAR_LR, SCALAR_SKIPPED,
    SCALAR_STEP,
};
use uvo::reference::optim::{scheduled_lr, ReferenceOptimizer};
use uvo::tensor::Tensor;

// The last spans two workgroups of the update kernels (256 invocations x 8 elements).
const SHAPES: [&[usize]; 3] = [&[37, 29], &[7], &[3, 5, 171]];

fn random(rng: &mut impl Rng, n: usize) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

fn f32s(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

/// Runs `steps` updates on the GPU and the reference with fresh gradients each step.
fn compare(settings: OptimizerSettings, steps: usize, seed: u64) {
    compare_with_bad_steps(settings, steps, seed, &[])
}

/// Like `compare`, with the gradient of the steps in `bad` poisoned (a NaN
/// in one tensor, an infinity in another): those steps must change nothing.
fn compare_with_bad_steps(settings: OptimizerSettings, steps: usize, seed: u64, bad: &[usize]) {
    let gpu = Gpu::shared().unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let sizes: Vec<usize> = SHAPES.iter().map(|s| s.iter().product()).collect();
    let mut ref_params: Vec<Vec<f64>> = sizes.iter().map(|&n| random(&mut rng, n)).collect();
    let params: Vec<Tensor> = SHAPES
        .iter()
        .zip(&ref_params)
        .map(|(s, p)| Tensor::upload(&gpu, "p", s, &f32s(p)).unwrap())
        .collect();
    let grads: Vec<Tensor> = SHAPES.iter().map(|s| Tensor::zeros(&gpu, "g", s)).collect();
    let opt = Optimizer::new(
        &gpu,
        settings,
        &params.iter().map(|t| t.view()).collect::<Vec<_>>(),
        &grads.iter().map(|t| t.view()).collect::<Vec<_>>(),
    )
    .unwrap();
    let mut reference = ReferenceOptimizer::new(settings, &sizes);
    let mut applied = 0;
    for step in 1..=steps {
        let mut g: Vec<Vec<f64>> = sizes
            .iter()
            .map(|&n| random(&mut rng, n).iter().map(|v| v * 0.3).collect())
            .collect();
        let poisoned = bad.contains(&step);
        if poisoned {
            g[0][5] = f64::NAN;
            g[2][17] = f64::INFINITY;
        } else {
            applied += 1;
        }
        for (t, v) in grads.iter().zip(&g) {
            t.write(&gpu, &f32s(v)).unwrap();
        }
        opt.step(&gpu).unwrap();
        // The reference sees the same f32-rounded gradients.
        let g32: Vec<Vec<f64>> = g
            .iter()
            .map(|v| v.iter().map(|&x| x as f32 as f64).collect())
            .collect();
        let norm = reference.step(&mut ref_params, &g32);
        let sc = opt.scalars(&gpu).unwrap();
        assert_eq!(
            sc[SCALAR_STEP] as usize, applied,
            "step counter at step {step}"
        );
        assert_eq!(
            sc[SCALAR_SKIPPED] != 0.0,
            poisoned,
            "skip flag at step {step}"
        );
        if poisoned {
            assert!(!sc[SCALAR_GRAD_NORM].is_finite(), "norm of a poisoned step");
            continue;
        }
        let step = applied;
        assert!(
            (sc[SCALAR_LR] as f64 - scheduled_lr(&settings, step as u64)).abs()
                < 1e-6 * settings.lr as f64 + 1e-9,
            "lr at step {step}"
        );
        assert!(
            (sc[SCALAR_GRAD_NORM] as f64 - norm).abs() < 1e-5 * norm,
            "norm at step {step}: {} vs {norm}",
            sc[SCALAR_GRAD_NORM]
        );
    }
    for (i, (t, want)) in params.iter().zip(&ref_params).enumerate() {
        let got = t.download(&gpu).unwrap();
        for (j, (&g, &w)) in got.iter().zip(want).enumerate() {
            assert!(
                (g as f64 - w).abs() < 2e-5,
                "param {i}[{j}]: gpu {g} vs reference {w}"
            );
        }
    }
}

fn scheduled(mut s: OptimizerSettings) -> OptimizerSettings {
    s.schedule = Schedule {
        warmup_steps: 3,
        total_steps: 9,
        final_fraction: 0.1,
    };
    s
}

#[test]
fn optimizer_shaders_validate_with_naga() {
    for (name, src) in Optimizer::shader_sources() {
        let module = naga::front::wgsl::parse_str(src)
            .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::all(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name}: {e:?}"));
    }
}

#[test]
fn adam_with_l2_decay_clipping_and_schedule_matches_reference() {
    let mut s = scheduled(OptimizerSettings::adam(0.05));
    s.weight_decay = 0.01;
    s.clip_norm = 5.0; // the random gradients have norm ~9: clipping is active
    compare(s, 11, 1);
}

#[test]
fn adamw_without_clipping_matches_reference() {
    let mut s = OptimizerSettings::adam(0.02);
    s.weight_decay = 0.1;
    s.decoupled_weight_decay = true;
    compare(s, 6, 2);
}

#[test]
fn non_finite_gradients_skip_the_step_and_leave_the_state_as_it_was() {
    let s = scheduled(OptimizerSettings {
        clip_norm: 2.0,
        ..OptimizerSettings::adam(3e-3)
    });
    compare_with_bad_steps(s, 6, 31, &[2, 5]);
    compare_with_bad_steps(OptimizerSettings::sgd(0.05, 0.9), 4, 32, &[1]);
}

#[test]
fn sgd_momentum_matches_reference() {
    let mut s = scheduled(OptimizerSettings::sgd(0.1, 0.9));
    s.weight_decay = 0.001;
    s.clip_norm = 4.0;
    compare(s, 8, 3);
}

#[test]
fn restored_state_continues_exactly_like_no_interruption() {
    let gpu = Gpu::shared().unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    let settings = scheduled(OptimizerSettings::adam(0.03));
    let init: Vec<Vec<f32>> = SHAPES
        .iter()
        .map(|s| f32s(&random(&mut rng, s.iter().product())))
        .collect();
    let grad_seq: Vec<Vec<Vec<f32>>> = (0..5)
        .map(|_| {
            SHAPES
                .iter()
                .map(|s| f32s(&random(&mut rng, s.iter().product())))
                .collect()
        })
        .collect();
    let build = |values: &[Vec<f32>]| {
        let params: Vec<Tensor> = SHAPES
            .iter()
            .zip(values)
            .map(|(s, v)| Tensor::upload(&gpu, "p", s, v).unwrap())
            .collect();
        let grads: Vec<Tensor> = SHAPES.iter().map(|s| Tensor::zeros(&gpu, "g", s)).collect();
        let opt = Optimizer::new(
            &gpu,
            settings,
            &params.iter().map(|t| t.view()).collect::<Vec<_>>(),
            &grads.iter().map(|t| t.view()).collect::<Vec<_>>(),
        )
        .unwrap();
        (params, grads, opt)
    };
    let run = |grads: &[Tensor], opt: &Optimizer, range: std::ops::Range<usize>| {
        for k in range {
            for (t, v) in grads.iter().zip(&grad_seq[k]) {
                t.write(&gpu, v).unwrap();
            }
            opt.step(&gpu).unwrap();
        }
    };
    let (p1, g1, o1) = build(&init);
    run(&g1, &o1, 0..5);
    let (p2, g2, o2) = build(&init);
    run(&g2, &o2, 0..3);
    let state = o2.state(&gpu).unwrap();
    assert_eq!(state.step, 3);
    let values: Vec<Vec<f32>> = p2.iter().map(|t| t.download(&gpu).unwrap()).collect();
    let (p3, g3, o3) = build(&values);
    o3.load_state(&gpu, &state).unwrap();
    run(&g3, &o3, 3..5);
    for (a, b) in p1.iter().zip(&p3) {
        assert_eq!(a.download(&gpu).unwrap(), b.download(&gpu).unwrap());
    }
    assert_eq!(o3.step_count(&gpu).unwrap(), 5);
    // Another method's state is refused.
    let sgd = Optimizer::new(
        &gpu,
        OptimizerSettings::sgd(0.1, 0.5),
        &p3.iter().map(|t| t.view()).collect::<Vec<_>>(),
        &g3.iter().map(|t| t.view()).collect::<Vec<_>>(),
    )
    .unwrap();
    let err = format!("{:#}", sgd.load_state(&gpu, &state).unwrap_err());
    assert!(err.contains("momentum"), "{err}");
}

#[test]
fn settings_are_validated() {
    let mut s = OptimizerSettings::adam(0.1);
    s.method = Method::Adam {
        beta1: 1.0,
        beta2: 0.999,
        eps: 1e-8,
    };
    assert!(format!("{:#}", s.validate().unwrap_err()).contains("beta1"));
    let mut s = OptimizerSettings::sgd(0.1, 0.9);
    s.lr = f32::NAN;
    assert!(format!("{:#}", s.validate().unwrap_err()).contains("lr"));
}
