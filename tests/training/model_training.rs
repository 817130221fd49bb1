//! Training the micro network end to end on the GPU: the `uvo` loss
//! (`ops::uvo_loss`) with Adam overfits a few fixed sequences, and a
//! checkpoint round trip continues exactly like not saving.

use nalgebra::Vector6;
use rand::{Rng, SeedableRng};
use uvo::gpu::Gpu;
use uvo::lie::se3;
use uvo::model::network::{Network, NetworkOptions};
use uvo::model::{Checkpoint, NetworkConfig, Parameters};
use uvo::ops::optim::OptimizerSettings;
use uvo::ops::uvo_loss::{LossConfig, LossKind};

struct Data {
    images: Vec<f32>,
    gt_rel: Vec<f32>,
    xi_gt: Vec<f64>,
}

/// Random images and random relative motions (up to ~1 m, ~3 degrees).
/// Each frame's channels get their own brightness offset: global average
/// pooling would otherwise average i.i.d. noise images to one feature vector.
fn data(cfg: &NetworkConfig, batch: usize, steps: usize, seed: u64) -> Data {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let plane = cfg.image_height * cfg.image_width;
    let mut images = Vec::new();
    for _ in 0..batch * (steps + 1) * 3 {
        let offset: f32 = rng.random_range(-1.0..1.0);
        images.extend((0..plane).map(|_| offset + rng.random_range(-0.3..0.3)));
    }
    let (mut gt_rel, mut xi_gt) = (Vec::new(), Vec::new());
    for _ in 0..batch * steps {
        let xi = Vector6::from_fn(|i, _| {
            if i < 3 {
                rng.random_range(-1.0..1.0)
            } else {
                rng.random_range(-0.05..0.05)
            }
        });
        let pose = se3::exp(&xi);
        for r in 0..4 {
            for c in 0..4 {
                let v = match (r, c) {
                    (3, 3) => 1.0,
                    (3, _) => 0.0,
                    (_, 3) => pose.t[r],
                    _ => pose.r[(r, c)],
                };
                gt_rel.push(v as f32);
            }
        }
        xi_gt.extend(xi.iter());
    }
    Data {
        images,
        gt_rel,
        xi_gt,
    }
}

fn training_network(
    gpu: &std::sync::Arc<Gpu>,
    cfg: &NetworkConfig,
    batch: usize,
    steps: usize,
    lr: f32,
) -> Network {
    let loss = LossConfig::new(LossKind::Uvo, 3);
    Network::new(
        gpu,
        cfg,
        batch,
        steps,
        NetworkOptions {
            backward: true,
            dropout: false,
            loss: Some(loss),
            optimizer: Some(OptimizerSettings::adam(lr)),
            carry_state: false,
        },
    )
    .unwrap()
}

/// PyTorch's default init shrinks the signal about 2.4x per LeakyReLU conv
/// (nine of them here); scale the conv weights to the He bound for
/// LeakyReLU(0.1), as FlowNet-style codebases initialise, so that random
/// images give features that tell the sequences apart; zero conv biases
/// (as FlowNetS starts) so the features follow the images, not the biases.
fn signal_preserving_init(cfg: &NetworkConfig, seed: u64) -> Parameters {
    let mut p = Parameters::init(cfg, seed).unwrap();
    // He bound for LeakyReLU(0.1), times 1.5 because on the micro preset's
    // tiny maps (down to 1x1) zero padding swallows a third of the taps per layer.
    let gain = (6.0f32 / (1.0 + 0.1 * 0.1)).sqrt() * 1.5;
    for (name, t) in p.names.iter().zip(p.tensors.iter_mut()) {
        if name.starts_with("encoder.") && name.ends_with(".weight") {
            t.data.iter_mut().for_each(|v| *v *= gain);
        }
        if name.starts_with("encoder.") && name.ends_with(".bias") {
            t.data.iter_mut().for_each(|v| *v = 0.0);
        }
    }
    p
}

/// RMS of the predicted motion minus the true one, over every step.
fn motion_rms(outputs: &[f32], xi_gt: &[f64]) -> f64 {
    let mut s = 0.0;
    for (k, gt) in xi_gt.chunks(6).enumerate() {
        for i in 0..6 {
            s += (outputs[k * 12 + i] as f64 - gt[i]).powi(2);
        }
    }
    (s / xi_gt.len() as f64).sqrt()
}

struct Fit {
    loss0: f32,
    loss: f32,
    rms0: f64,
    rms: f64,
    steps: usize,
}

/// Adam on `kind` until `done` holds (checked every 10 steps) or `max_steps`.
fn overfit(kind: LossKind, lr: f32, max_steps: usize, done: impl Fn(&Fit) -> bool) -> Fit {
    let gpu = Gpu::shared().unwrap();
    let cfg = NetworkConfig::micro();
    let (batch, steps) = (2, 3);
    let d = data(&cfg, batch, steps, 21);
    let net = Network::new(
        &gpu,
        &cfg,
        batch,
        steps,
        NetworkOptions {
            backward: true,
            dropout: false,
            loss: Some(LossConfig::new(kind, 3)),
            optimizer: Some(OptimizerSettings::adam(lr)),
            carry_state: false,
        },
    )
    .unwrap();
    net.set_parameters(&signal_preserving_init(&cfg, 1))
        .unwrap();
    net.write_images(&d.images).unwrap();
    net.write_targets(&d.gt_rel).unwrap();
    net.forward().unwrap();
    let (loss0, _) = net.loss().unwrap();
    let rms0 = motion_rms(&net.outputs().unwrap(), &d.xi_gt);
    let mut fit = Fit {
        loss0,
        loss: loss0,
        rms0,
        rms: rms0,
        steps: 0,
    };
    for step in 1..=max_steps {
        net.train_step().unwrap();
        if step % 10 == 0 {
            net.forward().unwrap();
            let (loss, stats) = net.loss().unwrap();
            assert!(
                loss.is_finite() && stats[3] == 0.0,
                "step {step}: loss {loss}, stats {stats:?}"
            );
            fit = Fit {
                loss,
                rms: motion_rms(&net.outputs().unwrap(), &d.xi_gt),
                steps: step,
                ..fit
            };
            if done(&fit) {
                break;
            }
        }
    }
    eprintln!(
        "{kind:?}: loss {:.3} -> {:.3}, motion RMS {:.4} -> {:.4} after {} Adam steps",
        fit.loss0, fit.loss, fit.rms0, fit.rms, fit.steps
    );
    fit
}

/// The criterion: the uvo loss falls 10x within a few hundred steps.
/// (It may go negative: log|Sigma| is unbounded below as variances shrink.)
/// The NLL fits the variances first and the means slowly (the PyTorch twin
/// of the network behaves the same), so the motion residual is only
/// required to fall clearly, not 10x.
#[test]
fn uvo_loss_with_adam_falls_tenfold_on_fixed_sequences() {
    let fit = overfit(LossKind::Uvo, 3e-3, 300, |f| {
        f.loss < f.loss0 / 10.0 && f.rms < f.rms0 / 1.25
    });
    assert!(
        fit.loss0 > 1.0,
        "the initial loss {} must be clearly positive for a 10x fall to mean something",
        fit.loss0
    );
    assert!(
        fit.loss < fit.loss0 / 10.0,
        "uvo loss fell only from {} to {} in {} steps",
        fit.loss0,
        fit.loss,
        fit.steps
    );
    assert!(
        fit.rms < fit.rms0 / 1.25,
        "motion RMS fell only from {} to {} in {} steps",
        fit.rms0,
        fit.rms,
        fit.steps
    );
}

#[test]
fn save_load_continue_equals_not_saving() {
    let gpu = Gpu::shared().unwrap();
    let cfg = NetworkConfig::micro();
    let (batch, steps) = (2, 3);
    let d = data(&cfg, batch, steps, 5);
    let init = Parameters::init(&cfg, 2).unwrap();
    let start = |net: &Network| {
        net.write_images(&d.images).unwrap();
        net.write_targets(&d.gt_rel).unwrap();
    };
    let a = training_network(&gpu, &cfg, batch, steps, 1e-3);
    a.set_parameters(&init).unwrap();
    start(&a);
    for _ in 0..3 {
        a.train_step().unwrap();
    }
    let path = std::env::temp_dir().join(format!(
        "uvo-model-training-{}.safetensors",
        std::process::id()
    ));
    a.checkpoint().unwrap().save(&path).unwrap();
    a.train_step().unwrap();
    let continued = a.parameters().unwrap();

    let b = training_network(&gpu, &cfg, batch, steps, 1e-3);
    let ck = Checkpoint::load(&path).unwrap();
    assert_eq!(ck.optimizer.as_ref().unwrap().step, 3);
    b.load_checkpoint(&ck).unwrap();
    start(&b);
    b.train_step().unwrap();
    let resumed = b.parameters().unwrap();
    assert_eq!(b.optimizer().unwrap().step_count(&gpu).unwrap(), 4);
    assert_ne!(resumed, init, "training moved the parameters");
    assert_eq!(
        resumed, continued,
        "resumed step differs from the uninterrupted one"
    );
    std::fs::remove_file(&path).ok();
}
