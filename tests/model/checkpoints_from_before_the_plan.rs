//! Checkpoints written before the network ran on `graph::Plan` load and give
//! the outputs, losses and updates the old executor gave: the bundled model
//! at inference and for one training step (fresh Adam), and a micro network
//! saved with its Adam state after two steps, continued for a third.
//! `tests/data/pre_plan_outputs.json` holds what the old engine computed
//! (its commit is named in the file).

use crate::tolerance::{assert_close_f32, Relative};
use serde_json::Value;
use std::path::Path;
use uvo::gpu::Gpu;
use uvo::model::network::{Network, NetworkOptions};
use uvo::model::{Checkpoint, NetworkConfig, Parameters};
use uvo::ops::optim::OptimizerSettings;
use uvo::ops::uvo_loss::{LossConfig, LossKind};

const BATCH: usize = 2;
const STEPS: usize = 3;

fn fixture() -> Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/pre_plan_outputs.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn floats(v: &Value) -> Vec<f32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

/// The fixture's images: `0.8 sin(0.37 x + 0.23 y + 1.1 c + 0.7 t + 0.5 b + 0.05 x y / W)`.
fn images(cfg: &NetworkConfig) -> Vec<f32> {
    let (h, w) = (cfg.image_height, cfg.image_width);
    let mut v = Vec::new();
    for b in 0..BATCH {
        for t in 0..=STEPS {
            for c in 0..3 {
                for y in 0..h {
                    for x in 0..w {
                        let s = (0.37 * x as f32
                            + 0.23 * y as f32
                            + 1.1 * c as f32
                            + 0.7 * t as f32
                            + 0.5 * b as f32
                            + 0.05 * (x * y) as f32 / w as f32)
                            .sin();
                        v.push(0.8 * s);
                    }
                }
            }
        }
    }
    v
}

/// Identity rotations, `t = (0.01, -0.02, 0.6 + 0.05 i)` for step `i` of the batch.
fn targets() -> Vec<f32> {
    let mut gt = Vec::new();
    for i in 0..BATCH * STEPS {
        let z = 0.6 + 0.05 * i as f32;
        gt.extend([
            1.0, 0.0, 0.0, 0.01, 0.0, 1.0, 0.0, -0.02, 0.0, 0.0, 1.0, z, 0.0, 0.0, 0.0, 1.0,
        ]);
    }
    gt
}

fn tensor<'a>(p: &'a Parameters, name: &str) -> &'a [f32] {
    &p.tensors[p.names.iter().position(|n| n == name).unwrap()].data
}

fn training_network(cfg: &NetworkConfig) -> Network {
    Network::new(
        &Gpu::shared().unwrap(),
        cfg,
        BATCH,
        STEPS,
        NetworkOptions {
            backward: true,
            loss: Some(LossConfig::new(LossKind::Uvo, 3)),
            optimizer: Some(OptimizerSettings {
                clip_norm: 5.0,
                ..OptimizerSettings::adam(1e-4)
            }),
            ..Default::default()
        },
    )
    .unwrap()
}

#[test]
fn the_model_bundled_before_gives_the_outputs_and_the_update_it_gave_before() {
    let gpu = Gpu::shared().unwrap();
    let f = fixture();
    // The model bundled when the fixture was written (the bundled model since
    // is another: models/README.md), kept with the run that made it.
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("runs/uvo-small-tune-g3/best.safetensors");
    let ck = Checkpoint::load(&path).unwrap();
    let cfg = ck.params.config.clone();

    let inference = Network::new(&gpu, &cfg, BATCH, STEPS, NetworkOptions::default()).unwrap();
    inference.set_parameters(&ck.params).unwrap();
    inference.write_images(&images(&cfg)).unwrap();
    inference.forward().unwrap();
    assert_close_f32(
        "inference outputs",
        &inference.outputs().unwrap(),
        &floats(&f["infer_outputs"]),
        1e-5,
        Relative::Each,
    );

    let train = training_network(&cfg);
    train.load_checkpoint(&ck).unwrap();
    train.write_images(&images(&cfg)).unwrap();
    train.write_targets(&targets()).unwrap();
    let step = train.train_step().unwrap();
    let t = &f["train"];
    assert!(!step.skipped);
    assert_close_f32(
        "loss",
        &[step.loss],
        &[t["loss_value"].as_f64().unwrap() as f32],
        1e-5,
        Relative::Each,
    );
    assert_close_f32(
        "loss parts",
        &[step.l_inc, step.l_comp],
        &floats(&t["stats"])[..2],
        1e-5,
        Relative::Each,
    );
    assert_close_f32(
        "training outputs",
        &train.outputs().unwrap(),
        &floats(&t["outputs"]),
        1e-5,
        Relative::Each,
    );
    let after = train.parameters().unwrap();
    assert_close_f32(
        "fc2 after one step",
        tensor(&after, "head.fc2.weight"),
        &floats(&t["fc2_weight_after"]),
        1e-6,
        Relative::Each,
    );
    assert_close_f32(
        "conv1 after one step",
        &tensor(&after, "encoder.conv1.weight")[..64],
        &floats(&t["conv1_weight_after_first64"]),
        1e-6,
        Relative::Each,
    );
    assert_eq!(
        train.optimizer().unwrap().step_count(&gpu).unwrap(),
        t["optimizer_step_after"].as_u64().unwrap()
    );
}

#[test]
fn a_checkpoint_with_adam_state_continues_as_it_did_before() {
    let gpu = Gpu::shared().unwrap();
    let f = fixture();
    let m = &f["micro"];
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/micro_adam_step2.safetensors");
    let ck = Checkpoint::load(&path).unwrap();
    assert_eq!(ck.optimizer.as_ref().map(|o| o.step), Some(2));
    let cfg = NetworkConfig::micro();
    let net = training_network(&cfg);
    net.load_checkpoint(&ck).unwrap();
    net.write_images(&images(&cfg)).unwrap();
    net.write_targets(&targets()).unwrap();
    let step = net.train_step().unwrap();
    assert_close_f32(
        "loss of the third step",
        &[step.loss],
        &[m["loss_of_third_step"].as_f64().unwrap() as f32],
        1e-5,
        Relative::Each,
    );
    let after = net.parameters().unwrap();
    assert_close_f32(
        "fc2 after the third step",
        tensor(&after, "head.fc2.weight"),
        &floats(&m["fc2_weight_after"]),
        1e-6,
        Relative::Each,
    );
    assert_close_f32(
        "conv1 after the third step",
        &tensor(&after, "encoder.conv1.weight")[..64],
        &floats(&m["conv1_weight_after_first64"]),
        1e-6,
        Relative::Each,
    );
    assert_eq!(
        net.optimizer().unwrap().step_count(&gpu).unwrap(),
        m["step_after"].as_u64().unwrap()
    );
}
