//! The whole network (micro preset) on the GPU against the f64 reference:
//! outputs and the gradient of every parameter.

use crate::tolerance::{assert_close, Relative};
use rand::{Rng, SeedableRng};
use uvo::gpu::Gpu;
use uvo::model::network::{Network, NetworkOptions};
use uvo::model::{NetworkConfig, Parameters};
use uvo::reference::network as reference;

#[test]
fn micro_network_forward_and_backward_match_reference() {
    let gpu = Gpu::shared().unwrap();
    let cfg = NetworkConfig::micro();
    let (batch, steps) = (2, 3);
    let params = Parameters::init(&cfg, 3).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let n_img = batch * (steps + 1) * 3 * cfg.image_height * cfg.image_width;
    let images: Vec<f32> = (0..n_img).map(|_| rng.random_range(-1.0..1.0)).collect();
    let grad_out: Vec<f32> = (0..batch * steps * 12)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();

    let net = Network::new(
        &gpu,
        &cfg,
        batch,
        steps,
        NetworkOptions {
            backward: true,
            ..Default::default()
        },
    )
    .unwrap();
    net.set_parameters(&params).unwrap();
    net.write_images(&images).unwrap();
    net.forward().unwrap();
    net.write_grad_outputs(&grad_out).unwrap();
    net.backward().unwrap();
    let outputs = net.outputs().unwrap();
    let grads = net.gradients().unwrap();

    let img64: Vec<f64> = images.iter().map(|&v| v as f64).collect();
    let (want, cache) = reference::forward(&params, &img64, batch, steps);
    let want_grads = reference::backward(
        &params,
        &cache,
        &grad_out.iter().map(|&v| v as f64).collect::<Vec<_>>(),
    );
    assert_close(
        "outputs",
        &outputs,
        &want,
        1e-4,
        Relative::Largest { floor: 1e-6 },
    );
    for ((name, g), w) in grads.names.iter().zip(&grads.tensors).zip(&want_grads) {
        assert_close(name, &g.data, w, 2e-3, Relative::Largest { floor: 1e-6 });
    }
    // Parameters read back unchanged.
    assert_eq!(net.parameters().unwrap(), params);
}

#[test]
fn mc_dropout_at_inference_follows_the_seed() {
    let gpu = Gpu::shared().unwrap();
    let mut cfg = NetworkConfig::micro();
    cfg.dropout = 0.3;
    let (batch, steps) = (1, 2);
    let params = Parameters::init(&cfg, 3).unwrap();
    let n_img = batch * (steps + 1) * 3 * cfg.image_height * cfg.image_width;
    let images: Vec<f32> = (0..n_img)
        .map(|i| ((i * 13) % 17) as f32 / 8.0 - 1.0)
        .collect();
    let run = |dropout: bool, seed: u32| {
        let net = Network::new(
            &gpu,
            &cfg,
            batch,
            steps,
            NetworkOptions {
                dropout,
                ..Default::default()
            },
        )
        .unwrap();
        net.set_parameters(&params).unwrap();
        net.write_images(&images).unwrap();
        net.set_dropout_seed(seed).unwrap();
        net.forward().unwrap();
        net.outputs().unwrap()
    };
    let plain = run(false, 0);
    let a = run(true, 1);
    assert_eq!(run(true, 1), a, "same seed, same sample");
    let b = run(true, 2);
    assert_ne!(a, b, "another seed, another sample");
    assert_ne!(a, plain, "dropout changes the outputs");
    assert_eq!(
        run(false, 7),
        plain,
        "without dropout the seed is irrelevant"
    );
}

#[test]
fn network_shaders_validate_with_naga() {
    for (name, src) in uvo::model::layers::shader_sources() {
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

/// micro with both recipe options, and buffers away from their initial values
/// (running statistics and target statistics that change the numbers).
pub(crate) fn recipe_parameters(seed: u64) -> Parameters {
    let cfg = NetworkConfig {
        batch_norm: true,
        standardised_targets: true,
        ..NetworkConfig::micro()
    };
    let mut p = Parameters::init(&cfg, seed).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed + 100);
    for (name, t) in p
        .names
        .iter()
        .zip(p.tensors.iter_mut())
        .chain(p.buffer_names.iter().zip(p.buffers.iter_mut()))
    {
        if name.contains(".bn.") || name.starts_with("head.target") {
            let positive = name.ends_with("running_var")
                || name.ends_with("target_std")
                || name.ends_with("bn.weight");
            t.data.iter_mut().for_each(|v| {
                *v = if positive {
                    rng.random_range(0.5..1.5)
                } else {
                    rng.random_range(-0.3..0.3)
                }
            });
        }
    }
    p
}

pub(crate) fn random_images(
    cfg: &NetworkConfig,
    batch: usize,
    steps: usize,
    seed: u64,
) -> Vec<f32> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..batch * (steps + 1) * 3 * cfg.image_height * cfg.image_width)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect()
}

#[test]
fn micro_with_batch_norm_and_standardised_targets_matches_reference_in_training() {
    let gpu = Gpu::shared().unwrap();
    let params = recipe_parameters(5);
    let cfg = params.config.clone();
    let (batch, steps) = (2, 3);
    let images = random_images(&cfg, batch, steps, 19);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(20);
    let grad_out: Vec<f32> = (0..batch * steps * 12)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();

    // With an optimizer: the backward's submit also updates the parameters
    // and, as PyTorch does, the running statistics from this batch.
    let net = Network::new(
        &gpu,
        &cfg,
        batch,
        steps,
        NetworkOptions {
            backward: true,
            optimizer: Some(uvo::ops::optim::OptimizerSettings::adam(1e-3)),
            ..Default::default()
        },
    )
    .unwrap();
    assert!(!net.is_folded());
    net.set_parameters(&params).unwrap();
    assert_eq!(
        net.parameters().unwrap(),
        params,
        "parameters and buffers read back unchanged"
    );
    net.write_images(&images).unwrap();
    net.forward().unwrap();
    net.write_grad_outputs(&grad_out).unwrap();
    net.backward().unwrap();
    let outputs = net.outputs().unwrap();
    let grads = net.gradients().unwrap();
    assert!(
        grads.names.iter().any(|n| n == "encoder.conv3.bn.weight")
            && !grads.names.iter().any(|n| n == "encoder.conv3.bias")
    );

    let img64: Vec<f64> = images.iter().map(|&v| v as f64).collect();
    let g64: Vec<f64> = grad_out.iter().map(|&v| v as f64).collect();
    let (want, cache) = reference::forward(&params, &img64, batch, steps);
    let want_grads = reference::backward(&params, &cache, &g64);
    assert_close(
        "outputs",
        &outputs,
        &want,
        1e-4,
        Relative::Largest { floor: 1e-6 },
    );
    for ((name, g), w) in grads.names.iter().zip(&grads.tensors).zip(&want_grads) {
        assert_close(name, &g.data, w, 2e-3, Relative::Largest { floor: 1e-6 });
    }

    // The step's update moved the running statistics from this batch, as PyTorch does.
    let after = net.parameters().unwrap();
    assert_eq!(after.batches_tracked, 1);
    for ((mean, var, count), (layer, _, _)) in cache
        .batch_statistics()
        .into_iter()
        .zip(uvo::model::config::CONV_LAYERS)
    {
        let buf = |n: &str| {
            params
                .buffer(&format!("encoder.{layer}.bn.{n}"))
                .unwrap()
                .data
                .iter()
                .map(|&v| v as f64)
                .collect::<Vec<f64>>()
        };
        let (mut rm, mut rv) = (buf("running_mean"), buf("running_var"));
        uvo::reference::batch_norm::update_running(count, &mean, &var, &mut rm, &mut rv);
        assert_close(
            &format!("{layer} running mean"),
            &after
                .buffer(&format!("encoder.{layer}.bn.running_mean"))
                .unwrap()
                .data,
            &rm,
            1e-4,
            Relative::Largest { floor: 1e-6 },
        );
        assert_close(
            &format!("{layer} running var"),
            &after
                .buffer(&format!("encoder.{layer}.bn.running_var"))
                .unwrap()
                .data,
            &rv,
            1e-4,
            Relative::Largest { floor: 1e-6 },
        );
    }
    // Adam moved the trained parameters but left the target statistics alone.
    assert_ne!(
        after.get("encoder.conv1.bn.weight"),
        params.get("encoder.conv1.bn.weight")
    );
    assert_eq!(
        after.buffer("head.target_std"),
        params.buffer("head.target_std")
    );
    assert_eq!(
        after.buffer("head.target_mean"),
        params.buffer("head.target_mean")
    );
}

#[test]
fn whole_network_gradient_with_batch_norm_matches_finite_differences() {
    let params = recipe_parameters(6);
    let cfg = params.config.clone();
    let (batch, steps) = (2, 2);
    let img64: Vec<f64> = random_images(&cfg, batch, steps, 21)
        .iter()
        .map(|&v| v as f64)
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(22);
    let g64: Vec<f64> = (0..batch * steps * 12)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let objective = |p: &Parameters| {
        reference::forward(p, &img64, batch, steps)
            .0
            .iter()
            .zip(&g64)
            .map(|(a, b)| a * b)
            .sum::<f64>()
    };
    let (_, cache) = reference::forward(&params, &img64, batch, steps);
    let analytic = reference::backward(&params, &cache, &g64);
    // A few entries of every kind of parameter, through batch norm and the output layer.
    let h = 1e-4;
    for (name, picks) in [
        ("encoder.conv1.weight", vec![0, 77, 290]),
        ("encoder.conv1.bn.weight", vec![0, 4]),
        ("encoder.conv3_1.bn.bias", vec![2, 6]),
        ("encoder.conv6.weight", vec![5, 400]),
        ("encoder.conv6.bn.weight", vec![3]),
        ("lstm.weight_ih_l0", vec![11]),
        ("head.fc2.weight", vec![3, 80]),
        ("head.fc2.bias", vec![1, 9]),
    ] {
        let i = params.names.iter().position(|n| n == name).unwrap();
        for k in picks {
            let at = |d: f32| {
                let mut p = params.clone();
                p.tensors[i].data[k] += d;
                objective(&p)
            };
            // The step is taken in f32 parameters: divide by the step actually taken.
            let x = params.tensors[i].data[k];
            let (up, down) = ((x + h) - x, x - (x - h));
            let numeric = (at(h) - at(-h)) / (up + down) as f64;
            let got = analytic[i][k];
            assert!(
                (got - numeric).abs() <= 1e-4 * numeric.abs().max(1.0),
                "{name}[{k}]: analytic {got}, finite differences {numeric}"
            );
        }
    }
}

#[test]
fn inference_network_folds_running_and_target_statistics() {
    let gpu = Gpu::shared().unwrap();
    let params = recipe_parameters(7);
    let cfg = params.config.clone();
    let (batch, steps) = (1, 3);
    let images = random_images(&cfg, batch, steps, 23);
    let net = Network::new(&gpu, &cfg, batch, steps, NetworkOptions::default()).unwrap();
    assert!(net.is_folded());
    net.set_parameters(&params).unwrap();
    net.write_images(&images).unwrap();
    net.forward().unwrap();
    let img64: Vec<f64> = images.iter().map(|&v| v as f64).collect();
    // The reference runs batch norm with the running statistics, unfolded.
    let want = reference::forward_inference(&params, &img64, batch, steps);
    assert_close(
        "folded inference outputs",
        &net.outputs().unwrap(),
        &want,
        1e-4,
        Relative::Largest { floor: 1e-6 },
    );
    // Without the options the inference network is the one it always was.
    let plain = Parameters::init(&NetworkConfig::micro(), 7).unwrap();
    let pnet = Network::new(&gpu, &plain.config, batch, steps, NetworkOptions::default()).unwrap();
    assert!(!pnet.is_folded());
    pnet.set_parameters(&plain).unwrap();
    assert_eq!(pnet.parameters().unwrap(), plain);
}

/// An inference plan packs its weights once after they are written, not
/// every step: the packs leave the step, and new parameters written later
/// give the outputs of a network made with them (the packs run again).
#[test]
fn inference_packs_weights_once_and_again_after_new_parameters() {
    let gpu = Gpu::shared().unwrap();
    let cfg = NetworkConfig::micro();
    let (batch, steps) = (2, 3);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(31);
    let n_img = batch * (steps + 1) * 3 * cfg.image_height * cfg.image_width;
    let images: Vec<f32> = (0..n_img).map(|_| rng.random_range(-1.0..1.0)).collect();
    let (first, second) = (
        Parameters::init(&cfg, 4).unwrap(),
        Parameters::init(&cfg, 5).unwrap(),
    );
    let outputs_of = |net: &Network, params: &Parameters| {
        net.set_parameters(params).unwrap();
        net.write_images(&images).unwrap();
        net.forward().unwrap();
        net.outputs().unwrap()
    };
    for options in [
        NetworkOptions::default(),
        NetworkOptions {
            carry_state: true,
            ..Default::default()
        },
    ] {
        let net = Network::new(&gpu, &cfg, batch, steps, options).unwrap();
        let plan = &net.compiled().plan;
        let (prepare, _) = plan.prepare_dispatches();
        let labels: Vec<&str> = prepare.iter().map(|d| d.label).collect();
        assert_eq!(
            labels.iter().filter(|l| **l == "pack_weight").count(),
            cfg.conv_widths.len(),
            "one weight pack per convolution leaves the step: {labels:?}"
        );
        assert!(
            plan.dispatches().iter().all(|d| d.label != "pack_weight"),
            "no weight pack left in the step"
        );
        let a = outputs_of(&net, &first);
        if options.carry_state {
            // The state the first forward carried over, back to zeros.
            let zeros = vec![0.0; batch * cfg.lstm_hidden];
            for layer in 0..cfg.lstm_layers {
                net.write_initial_state(layer, &zeros, &zeros).unwrap();
            }
        }
        let b = outputs_of(&net, &second);
        let fresh = Network::new(&gpu, &cfg, batch, steps, options).unwrap();
        let b_fresh = outputs_of(&fresh, &second);
        assert_eq!(
            b, b_fresh,
            "outputs after new parameters are those of a network made with them"
        );
        assert_ne!(a, b);
        // And back: the first parameters again give the first outputs.
        if !options.carry_state {
            assert_eq!(outputs_of(&net, &first), a);
        }
    }
    // A training plan updates its parameters every step: nothing leaves it.
    let training = Network::training(
        &gpu,
        &cfg,
        batch,
        steps,
        uvo::ops::uvo_loss::LossConfig::new(uvo::ops::uvo_loss::LossKind::Uvo, 2),
        uvo::ops::optim::OptimizerSettings::adam(1e-3),
    )
    .unwrap();
    assert!(training.compiled().plan.prepare_dispatches().0.is_empty());
}
