//! The flow network (encoder + FlowNetS decoder + multi-scale EPE): the
//! decoder's shapes at every preset, and on `micro` the GPU's loss, per-scale
//! EPEs and predictions against the f64 reference, and its gradients of
//! every parameter tensor against central finite differences of that
//! reference.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use uvo::gpu::Gpu;
use uvo::model::flow_decoder::{deconv_widths, flow_sizes, predict_inputs};
use uvo::model::flow_network::{init_flow_parameters, FlowBatchData, FlowGraph, FlowNet};
use uvo::model::NetworkConfig;
use uvo::reference::flow_network;

#[test]
fn decoder_shapes_follow_flownets_at_every_preset() {
    // (preset, flow2 = conv2's size (h, w), deconv widths)
    let expect = [
        ("micro", (6, 10), [10, 5, 4, 3]),
        ("small", (8, 26), [128, 64, 32, 16]),
        ("tiny", (16, 52), [128, 64, 32, 16]),
        ("paper", (32, 104), [512, 256, 128, 64]),
    ];
    for (name, flow2, deconv) in expect {
        let cfg = NetworkConfig::preset(name).unwrap();
        assert_eq!(deconv_widths(&cfg), deconv, "{name}");
        let g = FlowGraph::build(&cfg, 2).unwrap();
        let sizes = flow_sizes(&cfg);
        assert_eq!(sizes[4], flow2, "{name}: flow2 at 1/4 of the input");
        assert_eq!(
            sizes[0],
            cfg.conv_output_sizes()[8],
            "{name}: flow6 at conv6"
        );
        for (s, &(h, w)) in sizes.iter().enumerate() {
            assert_eq!(g.graph.shape(g.flows[s]), [2, 2, h, w], "{name} scale {s}");
        }
        assert_eq!(g.graph.shape(g.loss), [1]);
    }
    // FlowNetS's own decoder at the paper's widths (predict_flow inputs 1024, 1026, 770, 386, 194).
    assert_eq!(
        predict_inputs(&NetworkConfig::paper()),
        [1024, 1026, 770, 386, 194]
    );
    let p = init_flow_parameters(&NetworkConfig::paper(), 0).unwrap();
    assert_eq!(
        p.get("decoder.deconv5.weight").unwrap().shape,
        vec![1024, 512, 4, 4]
    );
    assert_eq!(
        p.get("decoder.deconv2.weight").unwrap().shape,
        vec![386, 64, 4, 4]
    );
    assert_eq!(
        p.get("decoder.upsampled_flow3_to_2.weight").unwrap().shape,
        vec![2, 2, 4, 4]
    );
    assert_eq!(
        p.get("decoder.predict_flow2.weight").unwrap().shape,
        vec![2, 194, 3, 3]
    );
    assert!(
        p.get("decoder.upsampled_flow6_to_5.bias").is_none(),
        "flow upsampling has no bias"
    );
}

fn rand_f32(rng: &mut ChaCha8Rng, n: usize, scale: f32) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-scale..scale)).collect()
}

fn f64s(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| x as f64).collect()
}

#[test]
fn micro_gradients_match_finite_differences_of_the_f64_reference() {
    let gpu = Gpu::shared().unwrap();
    let cfg = NetworkConfig::micro();
    let n = 2;
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let mut params = init_flow_parameters(&cfg, 5).unwrap();
    // Biases of PyTorch's init are small; larger ones put activations on both
    // sides of the LeakyReLU kink, so both slopes are checked.
    for (name, t) in params.names.iter().zip(params.tensors.iter_mut()) {
        if name.ends_with(".bias") {
            t.data.iter_mut().for_each(|v| *v *= 3.0);
        }
    }
    let (h, w) = (cfg.image_height, cfg.image_width);
    let pairs = rand_f32(&mut rng, n * 6 * h * w, 0.5);
    let sizes = flow_sizes(&cfg);
    let mut targets = Vec::new();
    let mut weights = Vec::new();
    for &(sh, sw) in &sizes {
        targets.push(rand_f32(&mut rng, n * 2 * sh * sw, 0.3));
        // Every fifth cell invalid, the others weighted to a mean.
        let valid: Vec<bool> = (0..n * sh * sw).map(|i| i % 5 != 2).collect();
        let count = valid.iter().filter(|&&v| v).count() as f32;
        weights.push(
            valid
                .iter()
                .map(|&v| if v { 1.0 / count } else { 0.0 })
                .collect::<Vec<f32>>(),
        );
    }
    let net = FlowNet::new(&gpu, &cfg, n, true, None).unwrap();
    net.set_parameters(&params).unwrap();
    let data = FlowBatchData {
        pairs: &pairs,
        targets: std::array::from_fn(|s| targets[s].as_slice()),
        weights: std::array::from_fn(|s| weights[s].as_slice()),
    };
    net.write_batch(&data).unwrap();
    net.forward().unwrap();
    net.backward().unwrap();
    let (loss, epe) = net.loss().unwrap();

    let (pairs64, t64, w64) = (
        f64s(&pairs),
        targets.iter().map(|t| f64s(t)).collect::<Vec<_>>(),
        weights.iter().map(|w| f64s(w)).collect::<Vec<_>>(),
    );
    let reference = |p: &uvo::model::Parameters| flow_network::forward(p, n, &pairs64, &t64, &w64);
    let want = reference(&params);
    // f32 through eleven convolutions and four transposed ones.
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-12);
    assert!(
        rel(loss as f64, want.loss) < 1e-4,
        "loss: gpu {loss} vs reference {}",
        want.loss
    );
    for s in 0..5 {
        assert!(
            rel(epe[s] as f64, want.epe[s]) < 1e-4,
            "EPE of scale {s}: gpu {} vs reference {}",
            epe[s],
            want.epe[s]
        );
        let got = net.flow(s).unwrap();
        let scale = want.flows[s].iter().fold(0f64, |m, v| m.max(v.abs()));
        for (i, (g, r)) in got.iter().zip(&want.flows[s]).enumerate() {
            assert!(
                (*g as f64 - r).abs() <= 1e-4 * scale,
                "flow of scale {s}[{i}]: gpu {g} vs reference {r}"
            );
        }
    }

    // One entry of every tensor (spread over the tensor) by central differences.
    let grads = net.gradients().unwrap();
    let step = 1e-4;
    for (ti, name) in params.names.iter().enumerate() {
        let g = &grads.tensors[ti].data;
        let rms = (g.iter().map(|v| (*v as f64).powi(2)).sum::<f64>() / g.len() as f64).sqrt();
        let i = (ti * 7919 + 13) % g.len();
        let mut p = params.clone();
        let x0 = p.tensors[ti].data[i] as f64;
        p.tensors[ti].data[i] = (x0 + step) as f32;
        let up = reference(&p).loss;
        p.tensors[ti].data[i] = (x0 - step) as f32;
        let down = reference(&p).loss;
        // The perturbed values as f32 actually hold them.
        let h = p.tensors[ti].data[i] as f64;
        let span = (x0 + step) as f32 as f64 - h;
        let fd = (up - down) / span;
        let got = g[i] as f64;
        assert!(
            (got - fd).abs() <= 2e-3 * (fd.abs() + rms),
            "d loss / d {name}[{i}]: gpu {got} vs finite differences {fd} (tensor rms {rms:e})"
        );
    }
}
