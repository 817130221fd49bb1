//! The whole network (micro preset) on the GPU against the f64 reference:
//! outputs and the gradient of every parameter.

use rand::{Rng, SeedableRng};
use uvo::gpu::Gpu;
use uvo::model::network::{Network, NetworkOptions};
use uvo::model::{NetworkConfig, Parameters};
use uvo::reference::network as reference;

fn close(got: &[f32], want: &[f64], tol: f64, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let scale = want.iter().fold(0f64, |m, v| m.max(v.abs())).max(1e-6);
    let worst = got.iter().zip(want).map(|(&g, &w)| (g as f64 - w).abs()).fold(0f64, f64::max);
    eprintln!("{what}: max error {worst:.2e}, scale {scale:.2e}");
    assert!(worst <= tol * scale, "{what}: max error {worst:e} vs scale {scale:e}");
}

#[test]
fn micro_network_forward_and_backward_match_reference() {
    let gpu = Gpu::shared().unwrap();
    let cfg = NetworkConfig::micro();
    let (batch, steps) = (2, 3);
    let params = Parameters::init(&cfg, 3).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let n_img = batch * (steps + 1) * 3 * cfg.image_height * cfg.image_width;
    let images: Vec<f32> = (0..n_img).map(|_| rng.random_range(-1.0..1.0)).collect();
    let grad_out: Vec<f32> = (0..batch * steps * 12).map(|_| rng.random_range(-1.0..1.0)).collect();

    let net = Network::new(&gpu, &cfg, batch, steps, NetworkOptions { backward: true, dropout: false }).unwrap();
    net.set_parameters(&params).unwrap();
    net.write_images(&images).unwrap();
    net.forward().unwrap();
    net.write_grad_outputs(&grad_out).unwrap();
    net.backward().unwrap();
    let outputs = net.outputs().unwrap();
    let grads = net.gradients().unwrap();

    let img64: Vec<f64> = images.iter().map(|&v| v as f64).collect();
    let (want, cache) = reference::forward(&params, &img64, batch, steps);
    let want_grads = reference::backward(&params, &cache, &grad_out.iter().map(|&v| v as f64).collect::<Vec<_>>());
    close(&outputs, &want, 1e-4, "outputs");
    for ((name, g), w) in grads.names.iter().zip(&grads.tensors).zip(&want_grads) {
        close(&g.data, w, 2e-3, name);
    }
    // Parameters read back unchanged.
    assert_eq!(net.parameters().unwrap(), params);
}
