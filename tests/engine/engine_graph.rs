//! The tape, autodiff and compiled plans on lavapipe: gradients and SGD
//! steps against the f64 reference, summed gradients of reused tensors,
//! bit-identical replays, and liveness reuse.

use uvo::gpu::Gpu;
use uvo::graph::{Graph, PlanOptions, TensorId};
use uvo::ops::optim::{Optimizer, OptimizerSettings, SCALAR_GRAD_NORM};
use uvo::reference::elementwise as ew;
use uvo::reference::finite_diff::rand_vec;
use uvo::reference::gemm::{linear, linear_backward};
use uvo::reference::optim::ReferenceOptimizer;

fn f32s(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

fn rounded(n: usize, seed: u64, scale: f64) -> Vec<f64> {
    rand_vec(n, seed)
        .iter()
        .map(|&x| (x * scale) as f32 as f64)
        .collect()
}

/// Norm-relative error per tensor, plus an elementwise bound.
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

const B: usize = 5;
const IN: usize = 7;
const HID: usize = 9;
const OUT: usize = 3;

struct Mlp {
    g: Graph,
    x: TensorId,
    t: TensorId,
    params: [TensorId; 4],
    loss: TensorId,
    y: TensorId,
}

/// linear -> tanh -> linear -> MSE.
fn mlp() -> Mlp {
    let mut g = Graph::new();
    let x = g.input("x", &[B, IN]);
    let t = g.input("target", &[B, OUT]);
    let w1 = g.parameter("w1", &[HID, IN]);
    let b1 = g.parameter("b1", &[HID]);
    let w2 = g.parameter("w2", &[OUT, HID]);
    let b2 = g.parameter("b2", &[OUT]);
    let h = g.linear(x, w1, b1).unwrap();
    let a = g.tanh(h).unwrap();
    let y = g.linear(a, w2, b2).unwrap();
    let loss = g.mse(y, t).unwrap();
    Mlp {
        g,
        x,
        t,
        params: [w1, b1, w2, b2],
        loss,
        y,
    }
}

/// The loss of the same network in f64 and its gradient per parameter.
fn reference_gradients(p: &[Vec<f64>; 4], x: &[f64], t: &[f64]) -> (f64, [Vec<f64>; 4]) {
    let h = linear(B, IN, HID, x, &p[0], &p[1]);
    let a = ew::tanh(&h);
    let y = linear(B, HID, OUT, &a, &p[2], &p[3]);
    let n = (B * OUT) as f64;
    let loss = y.iter().zip(t).map(|(y, t)| (y - t).powi(2)).sum::<f64>() / n;
    let dy: Vec<f64> = y.iter().zip(t).map(|(y, t)| 2.0 * (y - t) / n).collect();
    let (da, dw2, db2) = linear_backward(B, HID, OUT, &a, &p[2], &dy);
    let dh = ew::tanh_backward(&a, &da);
    let (_, dw1, db1) = linear_backward(B, IN, HID, x, &p[0], &dh);
    (loss, [dw1, db1, dw2, db2])
}

/// One f64 SGD step of the same network; returns the loss and updates `p`.
fn reference_step(p: &mut [Vec<f64>; 4], x: &[f64], t: &[f64], lr: f64) -> f64 {
    let (loss, grads) = reference_gradients(p, x, t);
    for (param, grad) in p.iter_mut().zip(grads) {
        for (w, g) in param.iter_mut().zip(grad) {
            *w -= lr * g;
        }
    }
    loss
}

fn init_params(seed: u64) -> [Vec<f64>; 4] {
    [
        rounded(HID * IN, seed, 0.6),
        rounded(HID, seed + 1, 0.3),
        rounded(OUT * HID, seed + 2, 0.6),
        rounded(OUT, seed + 3, 0.3),
    ]
}

#[test]
fn mlp_sgd_steps_match_the_f64_reference() {
    let gpu = Gpu::shared().unwrap();
    let m = mlp();
    let lr = 0.2;
    let plan =
        m.g.compile(
            &gpu,
            PlanOptions::training(m.loss, OptimizerSettings::sgd(lr as f32, 0.0)),
        )
        .unwrap();
    let mut p = init_params(100);
    for (id, v) in m.params.iter().zip(&p) {
        plan.write(*id, &f32s(v)).unwrap();
    }
    for step in 0..4 {
        let x = rounded(B * IN, 200 + step, 1.0);
        let t = rounded(B * OUT, 300 + step, 1.0);
        let got = plan
            .step(&[(m.x, &f32s(&x)), (m.t, &f32s(&t))], &[m.loss])
            .unwrap();
        let want = reference_step(&mut p, &x, &t, lr);
        assert_rel(&got[0], &[want], 1e-4, &format!("loss at step {step}"));
        for (i, (id, v)) in m.params.iter().zip(&p).enumerate() {
            assert_rel(
                &plan.read(*id).unwrap(),
                v,
                1e-4,
                &format!("param {i} after step {step}"),
            );
        }
    }
}

/// The plan's optimizer hook sees the whole parameter set: Adam with
/// global-norm clipping (which needs every gradient before any update) and
/// a warm-up schedule, against the f64 reference optimizer.
#[test]
fn mlp_adam_steps_with_clipping_match_the_f64_reference() {
    let gpu = Gpu::shared().unwrap();
    let m = mlp();
    let mut settings = OptimizerSettings::adam(0.05);
    settings.clip_norm = 0.3;
    settings.schedule.warmup_steps = 2;
    let plan =
        m.g.compile(&gpu, PlanOptions::training(m.loss, settings))
            .unwrap();
    let mut p = init_params(110);
    for (id, v) in m.params.iter().zip(&p) {
        plan.write(*id, &f32s(v)).unwrap();
    }
    let sizes: Vec<usize> = p.iter().map(|v| v.len()).collect();
    let mut reference = ReferenceOptimizer::new(settings, &sizes);
    let recorded = plan.optimizer().expect("a training plan has an optimizer");
    assert_eq!(
        recorded.dispatches.len(),
        4 + 1 + 4,
        "norms, scalars, updates"
    );
    let optimizer = recorded
        .get::<Optimizer>()
        .expect("an ops::optim optimizer");
    let mut clipped = 0;
    for step in 0..5 {
        let x = rounded(B * IN, 400 + step, 1.0);
        let t = rounded(B * OUT, 500 + step, 1.0);
        let got = plan
            .step(&[(m.x, &f32s(&x)), (m.t, &f32s(&t))], &[m.loss])
            .unwrap();
        let (want, grads) = reference_gradients(&p, &x, &t);
        let norm = reference.step(&mut p, &grads);
        clipped += (norm > settings.clip_norm as f64) as usize;
        assert_rel(&got[0], &[want], 1e-4, &format!("loss at step {step}"));
        let scalars = optimizer.scalars(&gpu).unwrap();
        assert_rel(
            &[scalars[SCALAR_GRAD_NORM]],
            &[norm],
            1e-4,
            &format!("gradient norm at step {step}"),
        );
        for (i, (id, v)) in m.params.iter().zip(&p).enumerate() {
            assert_rel(
                &plan.read(*id).unwrap(),
                v,
                1e-4,
                &format!("param {i} after step {step}"),
            );
        }
    }
    assert!(clipped >= 2, "the clip was active at only {clipped} steps");
}

#[test]
fn gradients_of_a_tensor_used_twice_are_summed() {
    let gpu = Gpu::shared().unwrap();
    let mut g = Graph::new();
    let (batch, inp, out) = (4, 6, 5);
    let x = g.input("x", &[batch, inp]);
    let w = g.parameter("w", &[out, inp]);
    let b = g.parameter("b", &[out]);
    let a = g.linear(x, w, b).unwrap();
    let t = g.tanh(a).unwrap();
    let both = g.add(t, a).unwrap(); // a used by tanh and by add
    let s1 = g.sum(both).unwrap();
    let s2 = g.sum_squares(a).unwrap(); // and a third time
    let loss = g.add(s1, s2).unwrap();
    let plan = g.compile(&gpu, PlanOptions::gradients(loss)).unwrap();
    let xv = rounded(batch * inp, 1, 1.0);
    let wv = rounded(out * inp, 2, 0.5);
    let bv = rounded(out, 3, 0.5);
    plan.write(w, &f32s(&wv)).unwrap();
    plan.write(b, &f32s(&bv)).unwrap();
    let l = plan.step(&[(x, &f32s(&xv))], &[loss]).unwrap()[0][0];

    let av = linear(batch, inp, out, &xv, &wv, &bv);
    let tv = ew::tanh(&av);
    let want_loss: f64 = tv.iter().zip(&av).map(|(t, a)| t + a + a * a).sum();
    let da: Vec<f64> = tv
        .iter()
        .zip(&av)
        .map(|(t, a)| (1.0 - t * t) + 1.0 + 2.0 * a)
        .collect();
    let (_, dw, db) = linear_backward(batch, inp, out, &xv, &wv, &da);
    assert_rel(&[l], &[want_loss], 1e-5, "loss");
    assert_rel(&plan.gradient(w).unwrap(), &dw, 1e-5, "dW");
    assert_rel(&plan.gradient(b).unwrap(), &db, 1e-5, "db");
}

#[test]
fn one_tensor_in_two_slots_of_one_op_gets_both_gradients() {
    let gpu = Gpu::shared().unwrap();
    let mut g = Graph::new();
    let w = g.parameter("w", &[5]);
    let twice = g.add(w, w).unwrap();
    let loss = g.sum_squares(twice).unwrap();
    let plan = g.compile(&gpu, PlanOptions::gradients(loss)).unwrap();
    let wv = [0.5f32, -1.0, 2.0, 0.0, 3.0];
    plan.write(w, &wv).unwrap();
    plan.step(&[], &[loss]).unwrap();
    // loss = sum (2w)^2, so dloss/dw = 8w.
    let want: Vec<f32> = wv.iter().map(|v| 8.0 * v).collect();
    assert_eq!(plan.gradient(w).unwrap(), want);
}

#[test]
fn replaying_a_plan_gives_bit_identical_results() {
    let gpu = Gpu::shared().unwrap();
    let m = mlp();
    let plan =
        m.g.compile(&gpu, PlanOptions::gradients(m.loss).keep(&[m.y]))
            .unwrap();
    for (id, v) in m.params.iter().zip(&init_params(7)) {
        plan.write(*id, &f32s(v)).unwrap();
    }
    let x = f32s(&rounded(B * IN, 8, 1.0));
    let t = f32s(&rounded(B * OUT, 9, 1.0));
    let run = || {
        let r = plan.step(&[(m.x, &x), (m.t, &t)], &[m.loss, m.y]).unwrap();
        let grads: Vec<Vec<f32>> = m
            .params
            .iter()
            .map(|p| plan.gradient(*p).unwrap())
            .collect();
        (r, grads)
    };
    let bits = |v: &[Vec<f32>]| {
        v.iter()
            .flatten()
            .map(|f| f.to_bits())
            .collect::<Vec<u32>>()
    };
    let (r1, g1) = run();
    let (r2, g2) = run();
    assert_eq!(
        bits(&r1),
        bits(&r2),
        "loss and output differ between replays"
    );
    assert_eq!(bits(&g1), bits(&g2), "gradients differ between replays");
    assert!(
        g1.iter().flatten().any(|&v| v != 0.0),
        "gradients are all zero"
    );
}

#[test]
fn liveness_reuse_reduces_buffer_bytes_and_keeps_results_right() {
    let gpu = Gpu::shared().unwrap();
    // A deep inference chain: each activation dies after the next layer.
    let (batch, width, depth) = (3, 33, 8);
    let mut g = Graph::new();
    let x = g.input("x", &[batch, width]);
    let mut h = x;
    let mut params = Vec::new();
    for i in 0..depth {
        let w = g.parameter(&format!("w{i}"), &[width, width]);
        let b = g.parameter(&format!("b{i}"), &[width]);
        let z = g.linear(h, w, b).unwrap();
        h = g.tanh(z).unwrap();
        params.push((w, b));
    }
    let plan = g
        .compile(&gpu, PlanOptions::inference().keep(&[h]))
        .unwrap();
    let mem = plan.memory();
    assert!(
        mem.planned_bytes * 3 <= mem.naive_bytes,
        "planned {} vs naive {} bytes",
        mem.planned_bytes,
        mem.naive_bytes
    );

    let mut hv = rounded(batch * width, 1, 1.0);
    for (i, (w, b)) in params.iter().enumerate() {
        let wv = rounded(width * width, 10 + i as u64, 0.3);
        let bv = rounded(width, 30 + i as u64, 0.3);
        plan.write(*w, &f32s(&wv)).unwrap();
        plan.write(*b, &f32s(&bv)).unwrap();
        hv = ew::tanh(&linear(batch, width, width, &hv, &wv, &bv));
    }
    let got = plan
        .step(&[(x, &f32s(&rounded(batch * width, 1, 1.0)))], &[h])
        .unwrap();
    assert_rel(&got[0], &hv, 1e-5, "output of the planned chain");

    // With the backward, the saved activations live longer, but gradients
    // of activations still share.
    let loss = g.sum(h).unwrap();
    let train = g
        .compile(
            &gpu,
            PlanOptions::training(loss, OptimizerSettings::sgd(0.1, 0.0)),
        )
        .unwrap();
    let tm = train.memory();
    assert!(
        tm.planned_bytes * 2 <= tm.naive_bytes,
        "training plan: planned {} vs naive {}",
        tm.planned_bytes,
        tm.naive_bytes
    );
    eprintln!("inference plan {mem:?}; training plan {tm:?}");
}

#[test]
fn shape_errors_name_the_op_and_reading_unkept_tensors_fails_clearly() {
    let gpu = Gpu::shared().unwrap();
    let mut g = Graph::new();
    let x = g.input("x", &[2, 3]);
    let w = g.parameter("w", &[4, 5]);
    let b = g.parameter("b", &[4]);
    let err = g.linear(x, w, b).unwrap_err();
    assert!(format!("{err:#}").contains("linear"), "{err:#}");
    let w = g.parameter("w_ok", &[4, 3]);
    let y = g.linear(x, w, b).unwrap();
    let z = g.tanh(y).unwrap();
    let plan = g
        .compile(&gpu, PlanOptions::inference().keep(&[z]))
        .unwrap();
    let err = plan.step(&[], &[y]).unwrap_err();
    assert!(format!("{err:#}").contains("not kept"), "{err:#}");
    assert!(plan.write(x, &[1.0; 5]).is_err(), "wrong length must fail");
    let err = g
        .compile(&gpu, PlanOptions::gradients(z))
        .err()
        .expect("non-scalar loss");
    assert!(format!("{err:#}").contains("one value"), "{err:#}");
}

mod convnet {
    use super::*;
    use uvo::ops::conv2d::Conv2dShape;
    use uvo::reference::conv2d as rc;

    const N: usize = 3;
    const C0: usize = 3;
    const H: usize = 7;
    const W: usize = 13;
    const C1: usize = 5;
    const C2: usize = 6;
    const OUT: usize = 4;

    fn shapes() -> (Conv2dShape, Conv2dShape) {
        let s1 = Conv2dShape {
            batch: N,
            in_channels: C0,
            in_h: H,
            in_w: W,
            out_channels: C1,
            kernel_h: 3,
            kernel_w: 3,
            stride: 1,
            padding: 1,
        };
        let s2 = Conv2dShape {
            batch: N,
            in_channels: C1,
            in_h: s1.out_h(),
            in_w: s1.out_w(),
            out_channels: C2,
            kernel_h: 3,
            kernel_w: 3,
            stride: 2,
            padding: 1,
        };
        (s1, s2)
    }

    /// One f64 SGD step of conv(leaky) -> conv(leaky) -> pool -> linear -> MSE.
    fn reference_step(p: &mut [Vec<f64>; 6], x: &[f64], t: &[f64], lr: f64) -> f64 {
        let (s1, s2) = shapes();
        let z1 = rc::forward_linear(&s1, x, &p[0], &p[1]);
        let a1: Vec<f64> = z1.iter().map(|&v| rc::leaky_relu(v)).collect();
        let z2 = rc::forward_linear(&s2, &a1, &p[2], &p[3]);
        let a2: Vec<f64> = z2.iter().map(|&v| rc::leaky_relu(v)).collect();
        let plane = s2.out_h() * s2.out_w();
        let pooled = uvo::reference::pool::global_avg_pool(&a2, N * C2, plane);
        let y = linear(N, C2, OUT, &pooled, &p[4], &p[5]);
        let n = (N * OUT) as f64;
        let loss = y.iter().zip(t).map(|(y, t)| (y - t).powi(2)).sum::<f64>() / n;
        let dy: Vec<f64> = y.iter().zip(t).map(|(y, t)| 2.0 * (y - t) / n).collect();
        let (dpooled, dw3, db3) = linear_backward(N, C2, OUT, &pooled, &p[4], &dy);
        let da2 = uvo::reference::pool::global_avg_pool_backward(&dpooled, plane);
        let dz2 = rc::activation_backward(&z2, &da2, true);
        let (dw2, db2) = rc::backward_weight(&s2, &a1, &dz2);
        let da1 = rc::backward_data(&s2, &dz2, &p[2]);
        let dz1 = rc::activation_backward(&z1, &da1, true);
        let (dw1, db1) = rc::backward_weight(&s1, x, &dz1);
        for (param, grad) in p.iter_mut().zip([dw1, db1, dw2, db2, dw3, db3]) {
            for (w, g) in param.iter_mut().zip(grad) {
                *w -= lr * g;
            }
        }
        loss
    }

    #[test]
    fn conv_pool_linear_sgd_steps_match_the_f64_reference() {
        let gpu = Gpu::shared().unwrap();
        let (s1, s2) = shapes();
        let mut g = Graph::new();
        let x = g.input("images", &[N, C0, H, W]);
        let t = g.input("target", &[N, OUT]);
        let w1 = g.parameter("conv1.w", &[C1, C0, 3, 3]);
        let b1 = g.parameter("conv1.b", &[C1]);
        let w2 = g.parameter("conv2.w", &[C2, C1, 3, 3]);
        let b2 = g.parameter("conv2.b", &[C2]);
        let w3 = g.parameter("fc.w", &[OUT, C2]);
        let b3 = g.parameter("fc.b", &[OUT]);
        let a1 = g.conv2d(x, w1, b1, 1, 1, true).unwrap();
        let a2 = g.conv2d(a1, w2, b2, 2, 1, true).unwrap();
        assert_eq!(g.shape(a2), &[N, C2, s2.out_h(), s2.out_w()]);
        let pooled = g.global_avg_pool(a2).unwrap();
        let y = g.linear(pooled, w3, b3).unwrap();
        let loss = g.mse(y, t).unwrap();
        let lr = 0.5;
        let plan = g
            .compile(
                &gpu,
                PlanOptions::training(loss, OptimizerSettings::sgd(lr as f32, 0.0)),
            )
            .unwrap();
        let ids = [w1, b1, w2, b2, w3, b3];
        let mut p = [
            rounded(s1.weight_len(), 1, 0.5),
            rounded(C1, 2, 0.2),
            rounded(s2.weight_len(), 3, 0.5),
            rounded(C2, 4, 0.2),
            rounded(OUT * C2, 5, 0.8),
            rounded(OUT, 6, 0.2),
        ];
        for (id, v) in ids.iter().zip(&p) {
            plan.write(*id, &f32s(v)).unwrap();
        }
        let mut losses = Vec::new();
        for step in 0..4 {
            let xv = rounded(s1.input_len(), 40 + step, 1.0);
            let tv = rounded(N * OUT, 50 + step, 1.0);
            let got = plan
                .step(&[(x, &f32s(&xv)), (t, &f32s(&tv))], &[loss])
                .unwrap();
            let want = reference_step(&mut p, &xv, &tv, lr);
            assert_rel(&got[0], &[want], 1e-4, &format!("loss at step {step}"));
            for (i, (id, v)) in ids.iter().zip(&p).enumerate() {
                assert_rel(
                    &plan.read(*id).unwrap(),
                    v,
                    1e-4,
                    &format!("param {i} after step {step}"),
                );
            }
            losses.push(want);
        }
        eprintln!(
            "losses {losses:?}; memory {:?}; {} dispatches",
            plan.memory(),
            plan.dispatch_count()
        );

        // Replays of the conv plan (split-K weight gradients included) are bit-identical.
        let grads_plan = g.compile(&gpu, PlanOptions::gradients(loss)).unwrap();
        for (id, v) in ids.iter().zip(&p) {
            grads_plan.write(*id, &f32s(v)).unwrap();
        }
        let xv = f32s(&rounded(s1.input_len(), 60, 1.0));
        let tv = f32s(&rounded(N * OUT, 61, 1.0));
        let run = || {
            let l = grads_plan.step(&[(x, &xv), (t, &tv)], &[loss]).unwrap()[0][0].to_bits();
            let g: Vec<u32> = ids
                .iter()
                .flat_map(|id| grads_plan.gradient(*id).unwrap())
                .map(f32::to_bits)
                .collect();
            (l, g)
        };
        assert_eq!(run(), run(), "conv plan replays differ");
    }
}

#[test]
fn carried_state_stays_on_the_gpu_between_steps() {
    let gpu = Gpu::shared().unwrap();
    let mut g = Graph::new();
    let x = g.input("x", &[2, 3]);
    let state_in = g.input("state", &[2, 3]);
    let state_out = g.add(state_in, x).unwrap();
    let plan = g
        .compile(&gpu, PlanOptions::inference().carry(state_out, state_in))
        .unwrap();
    let xv = [1.0f32, -2.0, 0.5, 3.0, 0.25, -1.0];
    for step in 1..=3 {
        let out = plan.step(&[(x, &xv)], &[state_out]).unwrap();
        let want: Vec<f32> = xv.iter().map(|v| v * step as f32).collect();
        assert_eq!(out[0], want, "state after step {step}");
    }
    assert_eq!(
        plan.read(state_in).unwrap(),
        xv.iter().map(|v| v * 3.0).collect::<Vec<f32>>()
    );
    let bad = g.compile(&gpu, PlanOptions::inference().carry(x, state_out));
    assert!(bad.is_err(), "a computed tensor cannot be a carry target");
}

/// `graph::check::check_op` passes for correct ops and catches a wrong
/// backward; it also covers builtin ops one by one.
mod op_check {
    use uvo::gpu::{Dispatch, Gpu};
    use uvo::graph::check::check_op;
    use uvo::graph::{BackwardCtx, ForwardCtx, Op, Shape};
    use uvo::ops::activation::Activation;
    use uvo::ops::arith::AddScaled;
    use uvo::ops::conv2d::Conv2dShape;
    use uvo::ops::conv2d_op::Conv2d;
    use uvo::ops::elementwise::{unary, Unary};
    use uvo::ops::linear::Linear;
    use uvo::ops::pool_op::GlobalAvgPool;
    use uvo::ops::reduce::Reduction;
    use uvo::ops::reduce_op::Reduce;
    use uvo::reference;
    use uvo::reference::finite_diff::rand_vec;

    #[test]
    fn builtin_ops_pass_the_check() {
        let gpu = Gpu::shared().unwrap();
        let (b, i, o) = (3, 6, 5);
        check_op(
            &gpu,
            Linear,
            &[
                (vec![b, i], rand_vec(b * i, 1)),
                (vec![o, i], rand_vec(o * i, 2)),
                (vec![o], rand_vec(o, 3)),
            ],
            |v| vec![reference::gemm::linear(b, i, o, &v[0], &v[1], &v[2])],
            1e-3,
        )
        .unwrap();
        check_op(
            &gpu,
            Activation::Sigmoid,
            &[(vec![4, 5], rand_vec(20, 4))],
            |v| vec![reference::elementwise::sigmoid(&v[0])],
            1e-3,
        )
        .unwrap();
        // LeakyReLU inputs kept away from the kink, where differences are meaningless.
        let away: Vec<f64> = rand_vec(21, 11)
            .iter()
            .map(|v| if v.abs() < 0.05 { v + 0.1 } else { *v })
            .collect();
        check_op(
            &gpu,
            Activation::LeakyRelu(0.1),
            &[(vec![3, 7], away)],
            |v| vec![reference::elementwise::leaky_relu(&v[0], 0.1)],
            1e-3,
        )
        .unwrap();
        check_op(
            &gpu,
            Activation::Tanh,
            &[(vec![9], rand_vec(9, 12))],
            |v| vec![reference::elementwise::tanh(&v[0])],
            1e-3,
        )
        .unwrap();
        check_op(
            &gpu,
            GlobalAvgPool,
            &[(vec![3, 5, 7, 13], rand_vec(3 * 5 * 7 * 13, 13))],
            |v| vec![reference::pool::global_avg_pool(&v[0], 15, 91)],
            1e-3,
        )
        .unwrap();
        for (kind, f) in [
            (Reduction::Sum, reference::reduce::sum as fn(&[f64]) -> f64),
            (Reduction::Mean, reference::reduce::mean),
            (Reduction::SumSquares, reference::reduce::sum_squares),
        ] {
            check_op(
                &gpu,
                Reduce(kind),
                &[(vec![2, 3, 5], rand_vec(30, 14))],
                |v| vec![vec![f(&v[0])]],
                1e-3,
            )
            .unwrap();
        }
        check_op(
            &gpu,
            AddScaled(-0.5),
            &[
                (vec![4, 3], rand_vec(12, 15)),
                (vec![4, 3], rand_vec(12, 16)),
            ],
            |v| vec![reference::elementwise::add(&v[0], &v[1], -0.5)],
            1e-3,
        )
        .unwrap();
        let s = Conv2dShape {
            batch: 2,
            in_channels: 3,
            in_h: 5,
            in_w: 7,
            out_channels: 4,
            kernel_h: 3,
            kernel_w: 2,
            stride: 2,
            padding: 1,
        };
        check_op(
            &gpu,
            Conv2d {
                stride: 2,
                padding: 1,
                leaky: false,
            },
            &[
                (vec![2, 3, 5, 7], rand_vec(s.input_len(), 5)),
                (vec![4, 3, 3, 2], rand_vec(s.weight_len(), 6)),
                (vec![4], rand_vec(4, 7)),
            ],
            |v| vec![reference::conv2d::forward(&s, &v[0], &v[1], &v[2], false)],
            1e-3,
        )
        .unwrap();
    }

    /// `2x` whose backward forgets the factor 2.
    struct WrongDouble;

    impl Op for WrongDouble {
        fn name(&self) -> &'static str {
            "wrong_double"
        }
        fn output_shapes(&self, inputs: &[Shape]) -> anyhow::Result<Vec<Shape>> {
            Ok(vec![inputs[0].clone()])
        }
        fn forward(&self, c: &ForwardCtx) -> anyhow::Result<Vec<Dispatch>> {
            Ok(vec![unary(
                c.gpu,
                Unary::Scale(2.0),
                c.inputs[0].numel(),
                c.inputs[0].buffer,
                c.outputs[0].buffer,
            )?])
        }
        fn backward(&self, c: &BackwardCtx) -> anyhow::Result<Vec<Dispatch>> {
            let dx = c.grad_inputs[0].unwrap();
            Ok(vec![unary(
                c.gpu,
                Unary::Scale(1.0),
                dx.numel(),
                c.grad_outputs[0].buffer,
                dx.buffer,
            )?])
        }
    }

    #[test]
    fn a_wrong_backward_is_caught() {
        let gpu = Gpu::shared().unwrap();
        let err = check_op(
            &gpu,
            WrongDouble,
            &[(vec![7], rand_vec(7, 9))],
            |v| vec![v[0].iter().map(|x| 2.0 * x).collect()],
            1e-3,
        )
        .unwrap_err();
        assert!(
            format!("{err:#}").contains("gradient of input 0"),
            "{err:#}"
        );
    }
}

#[test]
fn pipelined_steps_give_the_same_losses_as_sequential_ones() {
    let gpu = Gpu::shared().unwrap();
    let m = mlp();
    let make = || {
        let plan =
            m.g.compile(
                &gpu,
                PlanOptions::training(m.loss, OptimizerSettings::sgd(0.2, 0.0)),
            )
            .unwrap();
        for (id, v) in m.params.iter().zip(&init_params(70)) {
            plan.write(*id, &f32s(v)).unwrap();
        }
        plan
    };
    let batches: Vec<(Vec<f32>, Vec<f32>)> = (0..4)
        .map(|s| {
            (
                f32s(&rounded(B * IN, 80 + s, 1.0)),
                f32s(&rounded(B * OUT, 90 + s, 1.0)),
            )
        })
        .collect();
    let seq = make();
    let sequential: Vec<u32> = batches
        .iter()
        .map(|(x, t)| seq.step(&[(m.x, x), (m.t, t)], &[m.loss]).unwrap()[0][0].to_bits())
        .collect();

    let pipe = make();
    let mut pipelined = Vec::new();
    let mut pending = None;
    for (x, t) in &batches {
        let p = pipe.submit(&[(m.x, x), (m.t, t)], &[m.loss]).unwrap();
        if let Some(prev) = pending.replace(p) {
            let prev: uvo::graph::plan::PendingStep = prev;
            pipelined.push(prev.wait().unwrap()[0][0].to_bits());
        }
    }
    pipelined.push(pending.take().unwrap().wait().unwrap()[0][0].to_bits());
    assert_eq!(sequential, pipelined);

    let a = pipe.submit(&[], &[m.loss]).unwrap();
    let b = pipe.submit(&[], &[m.loss]).unwrap();
    assert!(
        pipe.submit(&[], &[m.loss]).is_err(),
        "a third pending step must be refused"
    );
    drop(a);
    b.wait().unwrap();
}
