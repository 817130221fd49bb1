//! The ops of the FlowNetS decoder on lavapipe: the transposed convolution
//! (forward, input and weight gradients), channel concatenation, the crop,
//! and the weighted endpoint error, each against the f64 reference on odd
//! shapes (not multiples of any tile), and each reference backward against
//! central finite differences.

use crate::tolerance::{assert_close, f32_sum_rounding, Relative};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use uvo::gpu::Gpu;
use uvo::graph::{Graph, PlanOptions};
use uvo::ops::conv_transpose2d::{self, ConvTranspose2dShape};
use uvo::ops::epe_loss::{WeightedEpe, EPE_EPS};
use uvo::reference::conv2d::{leaky_relu, leaky_relu_grad};
use uvo::reference::conv_transpose2d as rct;
use uvo::reference::epe as repe;
use uvo::reference::finite_diff::{assert_grad_close, numeric_grad};
use uvo::reference::layout;

fn random(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    // Rounded to f32 so that the GPU and the reference see the same inputs.
    (0..n)
        .map(|_| rng.random_range(-1.0f32..1.0) as f64)
        .collect()
}

fn f32s(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&a| a as f32).collect()
}

fn ct(
    batch: usize,
    ci: usize,
    h: usize,
    w: usize,
    co: usize,
    kernel: usize,
    stride: usize,
    padding: usize,
) -> ConvTranspose2dShape {
    ConvTranspose2dShape {
        batch,
        in_channels: ci,
        in_h: h,
        in_w: w,
        out_channels: co,
        kernel,
        stride,
        padding,
    }
}

/// FlowNetS's deconv (k 4, s 2, p 1) at odd sizes and channel counts, its
/// 2 -> 2 flow upsampling, and other kernels / strides / paddings.
fn odd_shapes() -> Vec<ConvTranspose2dShape> {
    vec![
        ct(1, 5, 3, 7, 3, 4, 2, 1),
        ct(3, 13, 5, 2, 7, 4, 2, 1),
        ct(2, 2, 1, 4, 2, 4, 2, 1),
        ct(1, 3, 4, 5, 9, 3, 1, 1),
        ct(2, 7, 3, 3, 5, 5, 3, 2),
        ct(1, 6, 2, 5, 11, 4, 2, 0),
        ct(2, 19, 2, 3, 3, 2, 2, 0),
    ]
}

#[test]
fn conv_transpose_kernels_match_the_reference_on_odd_shapes() {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for s in odd_shapes() {
        s.validate().unwrap();
        let x = random(&mut rng, s.input_len());
        let w = random(&mut rng, s.weight_len());
        let b = random(&mut rng, s.out_channels);
        let dz = random(&mut rng, s.output_len());
        let (bx, bw, bb, bdz) = (
            gpu.upload_f32("x", &f32s(&x)),
            gpu.upload_f32("w", &f32s(&w)),
            gpu.upload_f32("b", &f32s(&b)),
            gpu.upload_f32("dz", &f32s(&dz)),
        );
        // Taps per output: at most ceil(k / s)^2 per input channel.
        let fwd_terms = s.in_channels * s.kernel.div_ceil(s.stride).pow(2) + 1;
        for (bias, leaky) in [(false, false), (true, false), (true, true), (false, true)] {
            let by = gpu.upload_f32("y", &vec![7.0; s.output_len()]);
            let d =
                conv_transpose2d::forward(&gpu, &s, &bx, &bw, bias.then_some(&bb), &by, leaky, 0.1)
                    .unwrap();
            gpu.run(&d).unwrap();
            let want = rct::forward(&s, &x, &w, if bias { &b } else { &[] }, leaky);
            assert_close(
                &format!("forward {s:?} bias={bias} leaky={leaky}"),
                &gpu.read_f32(&by, s.output_len()).unwrap(),
                &want,
                f32_sum_rounding(fwd_terms),
                Relative::Largest { floor: 1.0 },
            );
        }
        let (want_dx, want_dw, want_db) = rct::backward(&s, &x, &w, &dz);
        let bdx = gpu.upload_f32("dx", &vec![7.0; s.input_len()]);
        gpu.run(&conv_transpose2d::backward_input(&gpu, &s, &bdz, &bw, &bdx).unwrap())
            .unwrap();
        assert_close(
            &format!("dx {s:?}"),
            &gpu.read_f32(&bdx, s.input_len()).unwrap(),
            &want_dx,
            f32_sum_rounding(s.out_channels * s.kernel * s.kernel),
            Relative::Largest { floor: 1.0 },
        );
        let bdw = gpu.upload_f32("dw", &vec![7.0; s.weight_len()]);
        let bdb = gpu.upload_f32("db", &vec![7.0; s.out_channels]);
        gpu.run(&conv_transpose2d::backward_weight(&gpu, &s, &bx, &bdz, &bdw, Some(&bdb)).unwrap())
            .unwrap();
        let terms = s.batch * s.in_h * s.in_w;
        assert_close(
            &format!("dw {s:?}"),
            &gpu.read_f32(&bdw, s.weight_len()).unwrap(),
            &want_dw,
            f32_sum_rounding(terms),
            Relative::Largest { floor: 1.0 },
        );
        assert_close(
            &format!("db {s:?}"),
            &gpu.read_f32(&bdb, s.out_channels).unwrap(),
            &want_db,
            f32_sum_rounding(s.batch * s.out_h() * s.out_w()),
            Relative::Largest { floor: 1.0 },
        );
    }
}

#[test]
fn conv_transpose_output_size_is_pytorchs() {
    // (in - 1) * stride - 2 * padding + kernel: FlowNetS's deconv doubles.
    assert_eq!(
        (
            ct(1, 1, 5, 3, 1, 4, 2, 1).out_h(),
            ct(1, 1, 5, 3, 1, 4, 2, 1).out_w()
        ),
        (10, 6)
    );
    assert_eq!(ct(1, 1, 4, 4, 1, 5, 3, 2).out_h(), 10);
    assert!(
        ct(1, 1, 1, 1, 1, 2, 1, 1).validate().is_err(),
        "an empty output is refused"
    );
}

#[test]
fn conv_transpose_reference_backward_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    for s in [ct(2, 3, 3, 2, 2, 4, 2, 1), ct(1, 2, 2, 3, 3, 3, 2, 1)] {
        let x = random(&mut rng, s.input_len());
        let w = random(&mut rng, s.weight_len());
        let b = random(&mut rng, s.out_channels);
        let r = random(&mut rng, s.output_len());
        // f = sum r * leaky(z): dz = r * leaky'(z).
        let f = |x: &[f64], w: &[f64], b: &[f64]| {
            rct::forward(&s, x, w, b, true)
                .iter()
                .zip(&r)
                .map(|(y, r)| y * r)
                .sum::<f64>()
        };
        let z = rct::forward_linear(&s, &x, &w, &b);
        let dz: Vec<f64> = z
            .iter()
            .zip(&r)
            .map(|(z, r)| r * leaky_relu_grad(*z))
            .collect();
        let (dx, dw, db) = rct::backward(&s, &x, &w, &dz);
        assert_grad_close(&dx, &numeric_grad(&x, |v| f(v, &w, &b)), 1e-6, "dx");
        assert_grad_close(&dw, &numeric_grad(&w, |v| f(&x, v, &b)), 1e-6, "dw");
        assert_grad_close(&db, &numeric_grad(&b, |v| f(&x, &w, v)), 1e-6, "db");
    }
}

/// Relative error of a whole tensor (and elementwise against its scale):
/// for gradients through several f32 kernels.
fn assert_rel(got: &[f32], want: &[f64], tol: f64, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: lengths");
    let norm = want.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-12);
    let err = got
        .iter()
        .zip(want)
        .map(|(g, w)| (*g as f64 - w).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(
        err / norm <= tol,
        "{what}: relative error {:e} > {tol:e}",
        err / norm
    );
    let scale = norm / (want.len() as f64).sqrt();
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (*g as f64 - w).abs() <= tol * (w.abs() + scale),
            "{what}[{i}]: got {g}, want {w}"
        );
    }
}

#[test]
fn conv_transpose_graph_op_gradients_match_the_reference() {
    // loss = sum_squares(conv_transpose(x, w, b)), with and without bias and
    // LeakyReLU: the op's wiring of dz, dx, dw and db through the plan.
    let gpu = Gpu::shared().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let s = ct(2, 5, 3, 4, 3, 4, 2, 1);
    for (bias, leaky) in [(true, true), (false, false), (false, true)] {
        let mut g = Graph::new();
        let x = g.parameter("x", &[s.batch, s.in_channels, s.in_h, s.in_w]);
        let w = g.parameter("w", &[s.in_channels, s.out_channels, s.kernel, s.kernel]);
        let b = bias.then(|| g.parameter("b", &[s.out_channels]));
        let y = g
            .conv_transpose2d(x, w, b, s.stride, s.padding, leaky)
            .unwrap();
        assert_eq!(
            g.shape(y),
            [s.batch, s.out_channels, 2 * s.in_h, 2 * s.in_w]
        );
        let loss = g.sum_squares(y).unwrap();
        let plan = g.compile(&gpu, PlanOptions::gradients(loss)).unwrap();
        let (xv, wv, bv) = (
            random(&mut rng, s.input_len()),
            random(&mut rng, s.weight_len()),
            random(&mut rng, s.out_channels),
        );
        plan.write(x, &f32s(&xv)).unwrap();
        plan.write(w, &f32s(&wv)).unwrap();
        if let Some(b) = b {
            plan.write(b, &f32s(&bv)).unwrap();
        }
        let l = plan.step(&[], &[loss]).unwrap()[0][0];
        let z = rct::forward_linear(&s, &xv, &wv, if bias { &bv } else { &[] });
        let yv: Vec<f64> = z
            .iter()
            .map(|&z| if leaky { leaky_relu(z) } else { z })
            .collect();
        let dz: Vec<f64> = z
            .iter()
            .zip(&yv)
            .map(|(z, y)| 2.0 * y * if leaky { leaky_relu_grad(*z) } else { 1.0 })
            .collect();
        let (dx, dw, db) = rct::backward(&s, &xv, &wv, &dz);
        let what = format!("bias={bias} leaky={leaky}");
        assert_rel(
            &[l],
            &[yv.iter().map(|v| v * v).sum()],
            1e-5,
            &format!("loss {what}"),
        );
        assert_rel(&plan.gradient(x).unwrap(), &dx, 1e-5, &format!("dx {what}"));
        assert_rel(&plan.gradient(w).unwrap(), &dw, 1e-5, &format!("dw {what}"));
        if let Some(b) = b {
            assert_rel(&plan.gradient(b).unwrap(), &db, 1e-5, &format!("db {what}"));
        }
    }
}

#[test]
fn concat_and_crop_match_the_reference_forward_and_backward() {
    // loss = sum_squares(crop(concat(a, b, c))): d a = 2 a inside the window,
    // zero outside; each input gets its own channel range back.
    let gpu = Gpu::shared().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(24);
    let (n, h, w, ch, wh, ww) = (3, 7, 9, [5, 3, 2], 6, 8);
    let mut g = Graph::new();
    let ids: Vec<_> = ch
        .iter()
        .enumerate()
        .map(|(i, &c)| g.parameter(&format!("x{i}"), &[n, c, h, w]))
        .collect();
    let cat = g.concat(&ids).unwrap();
    assert_eq!(g.shape(cat), [n, 10, h, w]);
    let cropped = g.crop(cat, wh, ww).unwrap();
    let loss = g.sum_squares(cropped).unwrap();
    let plan = g
        .compile(&gpu, PlanOptions::gradients(loss).keep(&[cropped]))
        .unwrap();
    let xs: Vec<Vec<f64>> = ch
        .iter()
        .map(|&c| random(&mut rng, n * c * h * w))
        .collect();
    for (id, x) in ids.iter().zip(&xs) {
        plan.write(*id, &f32s(x)).unwrap();
    }
    let got = plan.step(&[], &[cropped]).unwrap();
    let refs: Vec<&[f64]> = xs.iter().map(|v| v.as_slice()).collect();
    let want_cat = layout::concat(n, &ch, h * w, &refs);
    let want = layout::crop(n, 10, h, w, &want_cat, wh, ww);
    // Copies: exact.
    assert_eq!(got[0], f32s(&want));
    let dy: Vec<f64> = want.iter().map(|v| 2.0 * v).collect();
    let dcat = layout::crop_backward(n, 10, h, w, &dy, wh, ww);
    for (i, (id, d)) in ids
        .iter()
        .zip(layout::concat_backward(n, &ch, h * w, &dcat))
        .enumerate()
    {
        assert_eq!(
            plan.gradient(*id).unwrap(),
            f32s(&d),
            "gradient of input {i}"
        );
    }
    assert!(
        g.crop(cat, h + 1, w).is_err(),
        "a window larger than the input is refused"
    );
}

#[test]
fn weighted_epe_matches_the_reference_and_is_finite_at_zero_error() {
    let gpu = Gpu::shared().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(25);
    let (n, h, w) = (3, 5, 7);
    let plane = h * w;
    let mut g = Graph::new();
    let pred = g.parameter("pred", &[n, 2, h, w]);
    let target = g.input("target", &[n, 2, h, w]);
    let weight = g.input("weight", &[n, 1, h, w]);
    let loss = g
        .apply1(WeightedEpe::default(), &[pred, target, weight])
        .unwrap();
    let plan = g.compile(&gpu, PlanOptions::gradients(loss)).unwrap();
    let p = random(&mut rng, n * 2 * plane);
    let mut t = random(&mut rng, n * 2 * plane);
    // Pixel 0 of every item predicted exactly; every third pixel invalid.
    for b in 0..n {
        t[2 * b * plane] = p[2 * b * plane];
        t[(2 * b + 1) * plane] = p[(2 * b + 1) * plane];
    }
    let valid: Vec<bool> = (0..n * plane).map(|i| i % 3 != 1).collect();
    let count = valid.iter().filter(|&&v| v).count() as f64;
    let wt: Vec<f64> = valid
        .iter()
        .map(|&v| if v { (1.0 / count) as f32 as f64 } else { 0.0 })
        .collect();
    // Garbage targets where invalid must not matter.
    let mut t_gpu = f32s(&t);
    for (i, &v) in valid.iter().enumerate() {
        if !v {
            let (b, k) = (i / plane, i % plane);
            t_gpu[2 * b * plane + k] = f32::NAN;
        }
    }
    plan.write(pred, &f32s(&p)).unwrap();
    let l = plan
        .step(&[(target, &t_gpu), (weight, &f32s(&wt))], &[loss])
        .unwrap()[0][0];
    let eps = EPE_EPS as f64;
    let want = repe::weighted_epe(n, plane, &p, &t, &wt, eps);
    assert_rel(&[l], &[want], 1e-5, "loss");
    let grad = plan.gradient(pred).unwrap();
    assert!(grad.iter().all(|v| v.is_finite()), "gradient not finite");
    assert_rel(
        &grad,
        &repe::weighted_epe_backward(n, plane, &p, &t, &wt, eps, 1.0),
        1e-5,
        "d pred",
    );
    assert_eq!(grad[0], 0.0, "zero error gives a zero gradient");
}

#[test]
fn weighted_epe_reference_backward_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(26);
    let (n, plane) = (2, 6);
    let p = random(&mut rng, n * 2 * plane);
    let t = random(&mut rng, n * 2 * plane);
    let wt: Vec<f64> = (0..n * plane)
        .map(|i| {
            if i % 4 == 0 {
                0.0
            } else {
                0.3 + i as f64 * 0.01
            }
        })
        .collect();
    let eps = EPE_EPS as f64;
    let got = repe::weighted_epe_backward(n, plane, &p, &t, &wt, eps, 1.7);
    let want = numeric_grad(&p, |v| 1.7 * repe::weighted_epe(n, plane, v, &t, &wt, eps));
    assert_grad_close(&got, &want, 1e-6, "d pred");
}
