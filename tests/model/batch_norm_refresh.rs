//! The batch-norm refresh (`uvo train --bn-refresh-batches`, `uvo
//! refresh-bn`) against the f64 reference: each layer's running mean and
//! variance become the average over the batches of the batch mean and the
//! unbiased batch variance of the given weights, nothing else changes, and
//! the network holds what it held before.

use crate::model_network::{random_images, recipe_parameters};
use crate::tolerance::{assert_close, Relative};
use uvo::gpu::Gpu;
use uvo::model::network::{Network, NetworkOptions};
use uvo::reference::network as reference;
use uvo::train::batch_norm_refresh::BatchNormRefresh;

#[test]
fn refreshed_statistics_are_the_batches_mean_statistics_of_the_given_weights() {
    let gpu = Gpu::shared().unwrap();
    let params = recipe_parameters(7);
    let held = recipe_parameters(8);
    let cfg = params.config.clone();
    let (batch, steps) = (3, 2);
    let batches: Vec<Vec<f32>> = (0..3)
        .map(|k| random_images(&cfg, batch, steps, 31 + k))
        .collect();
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
    net.set_parameters(&held).unwrap();
    let refresh = BatchNormRefresh::from_batches(batches.clone()).unwrap();
    let out = refresh.refreshed(&net, params.clone()).unwrap();
    assert_eq!(
        net.parameters().unwrap(),
        held,
        "the network holds what it held"
    );
    assert_eq!(out.names, params.names);
    assert_eq!(out.tensors, params.tensors, "weights are not touched");
    assert_eq!(out.buffer_names, params.buffer_names);

    let layers = uvo::model::config::CONV_LAYERS.len();
    let (mut mean, mut var): (Vec<Vec<f64>>, Vec<Vec<f64>>) =
        (vec![vec![]; layers], vec![vec![]; layers]);
    for images in &batches {
        let img64: Vec<f64> = images.iter().map(|&v| v as f64).collect();
        let (_, cache) = reference::forward(&params, &img64, batch, steps);
        for (l, (m, v, n)) in cache.batch_statistics().into_iter().enumerate() {
            let unbias = n as f64 / (n - 1) as f64;
            mean[l].resize(m.len(), 0.0);
            var[l].resize(m.len(), 0.0);
            for c in 0..m.len() {
                mean[l][c] += m[c] / batches.len() as f64;
                var[l][c] += v[c] * unbias / batches.len() as f64;
            }
        }
    }
    let mut moved = false;
    for (l, (layer, _, _)) in uvo::model::config::CONV_LAYERS.iter().enumerate() {
        for (suffix, want) in [("running_mean", &mean[l]), ("running_var", &var[l])] {
            let name = format!("encoder.{layer}.bn.{suffix}");
            let got = &out.buffer(&name).unwrap().data;
            assert_close(&name, got, want, 1e-4, Relative::Largest { floor: 1e-6 });
            moved |= got != &params.buffer(&name).unwrap().data;
        }
    }
    assert!(moved, "the refresh must replace the running statistics");
    for name in ["head.target_mean", "head.target_std"] {
        assert_eq!(out.buffer(name), params.buffer(name), "{name}");
    }
}

#[test]
fn a_refresh_needs_a_batch_and_a_training_network() {
    assert!(BatchNormRefresh::from_batches(vec![]).is_err());
    let gpu = Gpu::shared().unwrap();
    let params = recipe_parameters(7);
    let cfg = params.config.clone();
    let inference = Network::new(&gpu, &cfg, 1, 2, NetworkOptions::default()).unwrap();
    inference.set_parameters(&params).unwrap();
    let refresh = BatchNormRefresh::from_batches(vec![random_images(&cfg, 1, 2, 3)]).unwrap();
    let err = refresh.refreshed(&inference, params).unwrap_err();
    assert!(format!("{err:#}").contains("training network"), "{err:#}");
}
