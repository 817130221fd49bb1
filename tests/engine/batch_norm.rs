//! Batch-norm and target-destandardisation kernels against the f64
//! reference (`uvo::reference::batch_norm`) on odd shapes: training
//! forward (output and batch statistics), backward (against the reference
//! and against central finite differences of it), PyTorch's running update,
//! and folding (a folded conv equals conv + inference batch norm).

use crate::tolerance::{assert_close, Relative};
use uvo::gpu::Gpu;
use uvo::ops::batch_norm::{self, BatchNormShape};
use uvo::ops::conv2d::{self, Conv2dShape};
use uvo::reference::batch_norm::{self as reference, BnShape};
use uvo::reference::conv2d as ref_conv;
use uvo::reference::finite_diff::{numeric_grad, rand_vec};

fn f32s(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

/// Random values rounded to f32, so the reference sees the GPU's inputs.
fn rounded(n: usize, seed: u64, scale: f64, offset: f64) -> Vec<f64> {
    rand_vec(n, seed)
        .iter()
        .map(|&x| (scale * x + offset) as f32 as f64)
        .collect()
}

struct Case {
    s: BatchNormShape,
    x: Vec<f64>,
    gamma: Vec<f64>,
    beta: Vec<f64>,
    dy: Vec<f64>,
}

fn case(batch: usize, channels: usize, h: usize, w: usize, seed: u64) -> Case {
    let s = BatchNormShape {
        batch,
        channels,
        plane: h * w,
    };
    // An offset and spread per tensor, as conv outputs have.
    Case {
        s,
        x: rounded(s.len(), seed, 3.0, 0.7),
        gamma: rounded(channels, seed + 1, 0.5, 1.0),
        beta: rounded(channels, seed + 2, 0.5, 0.0),
        dy: rounded(s.len(), seed + 3, 1.0, 0.0),
    }
}

fn ref_shape(s: BatchNormShape) -> BnShape {
    BnShape {
        batch: s.batch,
        channels: s.channels,
        plane: s.plane,
    }
}

/// GPU forward and backward of one case: (y, stats, dx, dgamma, dbeta).
fn run_gpu(c: &Case, leaky: bool) -> (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>) {
    let gpu = Gpu::shared().unwrap();
    let s = &c.s;
    let x = gpu.upload_f32("x", &f32s(&c.x));
    let gamma = gpu.upload_f32("gamma", &f32s(&c.gamma));
    let beta = gpu.upload_f32("beta", &f32s(&c.beta));
    let dy = gpu.upload_f32("dy", &f32s(&c.dy));
    let [stats, gsum] = [0, 1].map(|_| gpu.storage_buffer("stats", (2 * s.channels * 4) as u64));
    let [dgamma, dbeta] = [0, 1].map(|_| gpu.storage_buffer("dg", (s.channels * 4) as u64));
    let [y, dx] = [0, 1].map(|_| gpu.storage_buffer("y", (s.len() * 4) as u64));
    let mut d = batch_norm::forward(&gpu, s, leaky, &x, &gamma, &beta, &stats, &y).unwrap();
    d.extend(
        batch_norm::backward(
            &gpu,
            s,
            leaky,
            &x,
            &y,
            &dy,
            &gamma,
            &stats,
            &gsum,
            &dgamma,
            &dbeta,
            Some(&dx),
        )
        .unwrap(),
    );
    gpu.run(&d).unwrap();
    let read = |b: &wgpu::Buffer, n: usize| gpu.read_f32(b, n).unwrap();
    (
        read(&y, s.len()),
        read(&stats, 2 * s.channels),
        read(&dx, s.len()),
        read(&dgamma, s.channels),
        read(&dbeta, s.channels),
    )
}

#[test]
fn forward_and_backward_match_the_reference_on_odd_shapes() {
    for (batch, channels, h, w) in [(3, 5, 7, 9), (4, 13, 33, 37), (1, 2, 1, 3)] {
        let c = case(batch, channels, h, w, 10 + batch as u64);
        for leaky in [false, true] {
            let what = format!("N{batch} C{channels} {h}x{w} leaky={leaky}");
            let (y, stats, dx, dgamma, dbeta) = run_gpu(&c, leaky);
            let f = reference::forward(ref_shape(c.s), &c.x, &c.gamma, &c.beta, leaky);
            let g = reference::backward(ref_shape(c.s), &c.x, &c.gamma, &f, &c.dy, leaky);
            assert_close(
                &format!("{what} y"),
                &y,
                &f.y,
                1e-5,
                Relative::Largest { floor: 1.0 },
            );
            assert_close(
                &format!("{what} mean"),
                &stats[..channels],
                &f.mean,
                1e-6,
                Relative::Largest { floor: 1.0 },
            );
            assert_close(
                &format!("{what} var"),
                &stats[channels..],
                &f.var,
                1e-5,
                Relative::Largest { floor: 1.0 },
            );
            let n = c.s.count() as f64;
            assert_close(
                &format!("{what} dgamma"),
                &dgamma,
                &g.gamma,
                1e-5 * n.sqrt(),
                Relative::Largest { floor: 1.0 },
            );
            assert_close(
                &format!("{what} dbeta"),
                &dbeta,
                &g.beta,
                1e-5 * n.sqrt(),
                Relative::Largest { floor: 1.0 },
            );
            assert_close(
                &format!("{what} dx"),
                &dx,
                &g.x,
                1e-4,
                Relative::Largest { floor: 1.0 },
            );
        }
    }
}

#[test]
fn gpu_backward_matches_finite_differences_of_the_reference() {
    let c = case(3, 5, 7, 9, 40);
    let rs = ref_shape(c.s);
    let (_, _, dx, dgamma, dbeta) = run_gpu(&c, true);
    let loss = |x: &[f64], g: &[f64], b: &[f64]| {
        reference::forward(rs, x, g, b, true)
            .y
            .iter()
            .zip(&c.dy)
            .map(|(a, b)| a * b)
            .sum::<f64>()
    };
    assert_close(
        "dx vs finite differences",
        &dx,
        &numeric_grad(&c.x, |v| loss(v, &c.gamma, &c.beta)),
        1e-4,
        Relative::Largest { floor: 1.0 },
    );
    assert_close(
        "dgamma vs finite differences",
        &dgamma,
        &numeric_grad(&c.gamma, |v| loss(&c.x, v, &c.beta)),
        1e-4,
        Relative::Largest { floor: 1.0 },
    );
    assert_close(
        "dbeta vs finite differences",
        &dbeta,
        &numeric_grad(&c.beta, |v| loss(&c.x, &c.gamma, v)),
        1e-4,
        Relative::Largest { floor: 1.0 },
    );
}

#[test]
fn running_update_matches_pytorchs_rule() {
    let gpu = Gpu::shared().unwrap();
    let c = case(3, 5, 7, 9, 50);
    let s = c.s;
    let x = gpu.upload_f32("x", &f32s(&c.x));
    let gamma = gpu.upload_f32("gamma", &f32s(&c.gamma));
    let beta = gpu.upload_f32("beta", &f32s(&c.beta));
    let stats = gpu.storage_buffer("stats", (2 * s.channels * 4) as u64);
    let y = gpu.storage_buffer("y", (s.len() * 4) as u64);
    let (mut rm, mut rv) = (rounded(5, 51, 0.3, 0.0), rounded(5, 52, 0.3, 1.0));
    let mut start = f32s(&rm);
    start.extend(f32s(&rv));
    let running = gpu.upload_f32("running", &start);
    let mut d = batch_norm::forward(&gpu, &s, true, &x, &gamma, &beta, &stats, &y).unwrap();
    let mut scalars = vec![0.0f32; uvo::ops::optim::SCALARS];
    let optimizer = gpu.upload_f32("optimizer scalars", &scalars);
    let update = batch_norm::running_update(&gpu, &s, &stats, &running, &optimizer).unwrap();
    // Two steps on the same batch: the update compounds.
    d.push(update.clone());
    d.push(update.clone());
    gpu.run(&d).unwrap();
    let f = reference::forward(ref_shape(s), &c.x, &c.gamma, &c.beta, true);
    for _ in 0..2 {
        reference::update_running(s.count(), &f.mean, &f.var, &mut rm, &mut rv);
    }
    let got = gpu.read_f32(&running, 10).unwrap();
    assert_close(
        "running mean",
        &got[..5],
        &rm,
        1e-6,
        Relative::Largest { floor: 1.0 },
    );
    assert_close(
        "running var",
        &got[5..],
        &rv,
        1e-5,
        Relative::Largest { floor: 1.0 },
    );
    // A step the optimizer skipped (a non-finite gradient) leaves them as they were.
    scalars[uvo::ops::optim::SCALAR_SKIPPED] = 1.0;
    gpu.queue
        .write_buffer(&optimizer, 0, bytemuck::cast_slice(&scalars));
    gpu.run(&[update]).unwrap();
    assert_eq!(gpu.read_f32(&running, 10).unwrap(), got, "skipped step");
    // One value per channel has no unbiased variance: refused, not NaN.
    let one = BatchNormShape {
        batch: 1,
        channels: 5,
        plane: 1,
    };
    let err = batch_norm::running_update(&gpu, &one, &stats, &running, &optimizer)
        .err()
        .expect("refused");
    assert!(format!("{err:#}").contains("at least 2 values"), "{err:#}");
}

#[test]
fn folded_conv_equals_conv_then_inference_batch_norm() {
    let gpu = Gpu::shared().unwrap();
    let s = Conv2dShape {
        batch: 3,
        in_channels: 4,
        in_h: 11,
        in_w: 13,
        out_channels: 7,
        kernel_h: 3,
        kernel_w: 3,
        stride: 2,
        padding: 1,
    };
    let x = rounded(s.input_len(), 60, 1.0, 0.0);
    let w = rounded(s.weight_len(), 61, 0.3, 0.0);
    let co = s.out_channels;
    let (gamma, beta) = (rounded(co, 62, 0.5, 1.0), rounded(co, 63, 0.5, 0.0));
    let (rm, rv) = (rounded(co, 64, 0.5, 0.2), rounded(co, 65, 0.4, 0.6));
    let (wf, bf) = reference::fold(&w, &gamma, &beta, &rm, &rv);
    let out = gpu.storage_buffer("y", (s.output_len() * 4) as u64);
    let d = conv2d::forward(
        &gpu,
        &s,
        &gpu.upload_f32("x", &f32s(&x)),
        &gpu.upload_f32("w", &f32s(&wf)),
        &gpu.upload_f32("b", &f32s(&bf)),
        &out,
        true,
        &conv2d::Launch::TUNED,
    )
    .unwrap();
    gpu.run(&d).unwrap();
    let got = gpu.read_f32(&out, s.output_len()).unwrap();
    let z = ref_conv::forward_linear(&s, &x, &w, &vec![0.0; co]);
    let bs = BnShape {
        batch: s.batch,
        channels: co,
        plane: s.out_h() * s.out_w(),
    };
    let want: Vec<f64> = reference::inference(bs, &z, &gamma, &beta, &rm, &rv)
        .iter()
        .map(|&v| ref_conv::leaky_relu(v))
        .collect();
    assert_close(
        "folded conv",
        &got,
        &want,
        1e-5,
        Relative::Largest { floor: 1.0 },
    );
}

#[test]
fn destandardise_forward_and_backward_match_the_reference() {
    let gpu = Gpu::shared().unwrap();
    let rows = 37;
    let raw = rounded(rows * 12, 70, 1.0, 0.0);
    let mean = rounded(6, 71, 0.5, 0.0);
    let std: Vec<f64> = rounded(6, 72, 0.4, 0.6);
    let grad = rounded(rows * 12, 73, 1.0, 0.0);
    let [out, draw] = [0, 1].map(|_| gpu.storage_buffer("o", (rows * 48) as u64));
    let (bm, bs) = (
        gpu.upload_f32("m", &f32s(&mean)),
        gpu.upload_f32("s", &f32s(&std)),
    );
    let d = vec![
        batch_norm::destandardise(
            &gpu,
            rows,
            &gpu.upload_f32("raw", &f32s(&raw)),
            &bm,
            &bs,
            &out,
        )
        .unwrap(),
        batch_norm::destandardise_backward(
            &gpu,
            rows,
            &gpu.upload_f32("g", &f32s(&grad)),
            &bs,
            &draw,
        )
        .unwrap(),
    ];
    gpu.run(&d).unwrap();
    assert_close(
        "destandardise",
        &gpu.read_f32(&out, rows * 12).unwrap(),
        &reference::destandardise(&raw, &mean, &std),
        1e-6,
        Relative::Largest { floor: 1.0 },
    );
    let num = numeric_grad(&raw, |r| {
        reference::destandardise(r, &mean, &std)
            .iter()
            .zip(&grad)
            .map(|(a, b)| a * b)
            .sum()
    });
    assert_close(
        "destandardise backward vs finite differences",
        &gpu.read_f32(&draw, rows * 12).unwrap(),
        &num,
        1e-6,
        Relative::Largest { floor: 1.0 },
    );
}
