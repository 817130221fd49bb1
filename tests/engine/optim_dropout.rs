//! The dropout op: drop rate, inverted scaling, seed determinism, backward
//! through the saved mask.

use uvo::gpu::Gpu;
use uvo::graph::{BackwardCtx, ForwardCtx, Op};
use uvo::ops::dropout::{shader_sources, Dropout};
use uvo::tensor::Tensor;

#[test]
fn dropout_shaders_validate_with_naga() {
    for (name, src) in shader_sources() {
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
fn dropout_drops_at_rate_scales_survivors_and_follows_the_seed() {
    let gpu = Gpu::shared().unwrap();
    let n = 20011;
    let p = 0.3f32;
    let xs: Vec<f32> = (0..n).map(|i| 1.0 + (i % 7) as f32).collect();
    let x = Tensor::upload(&gpu, "x", &[n], &xs).unwrap();
    let seed = Tensor::upload(&gpu, "seed", &[1], &[5.0]).unwrap();
    let y = Tensor::zeros(&gpu, "y", &[n]);
    let mask = Tensor::zeros(&gpu, "mask", &[n]);
    let dy = Tensor::upload(&gpu, "dy", &[n], &vec![2.0; n]).unwrap();
    let dx = Tensor::zeros(&gpu, "dx", &[n]);
    let op = Dropout::new(p).unwrap();
    let (iv, ov, sv) = ([x.view(), seed.view()], [y.view()], [mask.view()]);
    let fwd = op
        .forward(&ForwardCtx {
            gpu: &gpu,
            inputs: &iv,
            outputs: &ov,
            saved: &sv,
            scratch: &[],
            kept: &Default::default(),
        })
        .unwrap();
    let gin = [Some(dx.view()), None];
    let bwd = op
        .backward(&BackwardCtx {
            gpu: &gpu,
            inputs: &iv,
            outputs: &ov,
            saved: &sv,
            scratch: &[],
            kept: &Default::default(),
            grad_outputs: &[dy.view()],
            grad_inputs: &gin,
        })
        .unwrap();
    gpu.run(&fwd).unwrap();
    gpu.run(&bwd).unwrap();
    let first = y.download(&gpu).unwrap();
    let grads = dx.download(&gpu).unwrap();
    let dropped = first.iter().filter(|&&v| v == 0.0).count() as f64 / n as f64;
    // 4.5 standard deviations of a binomial share at this n.
    assert!(
        (dropped - p as f64).abs() < 4.5 * (0.3 * 0.7 / n as f64).sqrt(),
        "dropped share {dropped}"
    );
    for i in 0..n {
        let kept = first[i] != 0.0;
        let want = if kept { xs[i] / (1.0 - p) } else { 0.0 };
        assert!((first[i] - want).abs() < 1e-5, "y[{i}]");
        assert_eq!(
            grads[i],
            if kept { 2.0 / (1.0 - p) } else { 0.0 },
            "dx[{i}]"
        );
    }
    gpu.run(&fwd).unwrap();
    assert_eq!(y.download(&gpu).unwrap(), first, "same seed, same mask");
    seed.write(&gpu, &[6.0]).unwrap();
    gpu.run(&fwd).unwrap();
    let other = y.download(&gpu).unwrap();
    let differ = other
        .iter()
        .zip(&first)
        .filter(|(a, b)| (**a == 0.0) != (**b == 0.0))
        .count();
    assert!(
        differ > n / 5,
        "a new seed draws a new mask ({differ} of {n} differ)"
    );
    assert!(Dropout::new(1.0).is_err());
}
