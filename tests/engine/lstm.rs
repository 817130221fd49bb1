//! The LSTM op on the GPU against the f64 reference (forward and BPTT), on
//! sizes that fit no tile, with a carried-in initial state.

use crate::tolerance::{assert_close, Relative};
use rand::{Rng, SeedableRng};
use uvo::gpu::Gpu;
use uvo::graph::{BackwardCtx, ForwardCtx, Op};
use uvo::ops::conv2d_operands::Store;
use uvo::ops::lstm::{shader_sources, Lstm};
use uvo::reference::lstm::{self as reference, LstmDims, LstmWeights};
use uvo::tensor::{Tensor, TensorRef};

fn random(rng: &mut impl Rng, n: usize, scale: f64) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(-scale..scale)).collect()
}

fn f32s(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

fn views(ts: &[Tensor]) -> Vec<TensorRef<'_>> {
    ts.iter().map(|t| t.view()).collect()
}

#[test]
fn lstm_shaders_validate_with_naga() {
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

/// Both step-kernel variants: W_hh and the state in storage buffers (GPUs)
/// and in textures (CPU adapters).
fn run_case(d: LstmDims, seed: u64, carried_state: bool) {
    for store in [Store::Buffers, Store::Textures] {
        run_case_with(d, seed, carried_state, store);
    }
}

fn run_case_with(d: LstmDims, seed: u64, carried_state: bool, store: Store) {
    eprintln!("step kernels on {store:?} ({d:?})");
    let gpu = Gpu::shared().unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let h = d.hidden;
    let bound = 1.0 / (h as f64).sqrt();
    let x = random(&mut rng, d.batch * d.steps * d.input, 1.0);
    let w = LstmWeights {
        w_ih: random(&mut rng, 4 * h * d.input, 2.0 * bound),
        w_hh: random(&mut rng, 4 * h * h, 2.0 * bound),
        b_ih: random(&mut rng, 4 * h, bound),
        b_hh: random(&mut rng, 4 * h, bound),
    };
    let (h0, c0) = if carried_state {
        (
            random(&mut rng, d.batch * h, 0.8),
            random(&mut rng, d.batch * h, 0.8),
        )
    } else {
        (vec![0.0; d.batch * h], vec![0.0; d.batch * h])
    };
    let dy = random(&mut rng, d.batch * d.steps * h, 1.0);
    let dhl = random(&mut rng, d.batch * h, 1.0);
    let dcl = random(&mut rng, d.batch * h, 1.0);

    let shapes = [
        vec![d.batch, d.steps, d.input],
        vec![4 * h, d.input],
        vec![4 * h, h],
        vec![4 * h],
        vec![4 * h],
        vec![d.batch, h],
        vec![d.batch, h],
    ];
    let data = [&x, &w.w_ih, &w.w_hh, &w.b_ih, &w.b_hh, &h0, &c0];
    let inputs: Vec<Tensor> = shapes
        .iter()
        .zip(data)
        .map(|(s, v)| Tensor::upload(&gpu, "in", s, &f32s(v)).unwrap())
        .collect();
    let op = Lstm { store: Some(store) };
    let out_shapes = op.output_shapes(&shapes).unwrap();
    let alloc = |ss: &[Vec<usize>]| {
        ss.iter()
            .map(|s| Tensor::zeros(&gpu, "t", s))
            .collect::<Vec<_>>()
    };
    let outputs = alloc(&out_shapes);
    let saved = alloc(&op.saved_shapes(&shapes));
    let fscratch = alloc(&op.forward_scratch_shapes(&shapes));
    let bscratch = alloc(&op.backward_scratch_shapes(&shapes));
    let grad_outs: Vec<Tensor> = out_shapes
        .iter()
        .zip([&dy, &dhl, &dcl])
        .map(|(s, v)| Tensor::upload(&gpu, "gout", s, &f32s(v)).unwrap())
        .collect();
    let grad_ins = alloc(&shapes);

    let (iv, ov, sv, fv, bv, gv) = (
        views(&inputs),
        views(&outputs),
        views(&saved),
        views(&fscratch),
        views(&bscratch),
        views(&grad_outs),
    );
    let giv: Vec<Option<TensorRef>> = grad_ins.iter().map(|t| Some(t.view())).collect();
    let fwd = op
        .forward(&ForwardCtx {
            gpu: &gpu,
            inputs: &iv,
            outputs: &ov,
            saved: &sv,
            scratch: &fv,
            kept: &Default::default(),
        })
        .unwrap();
    let bwd = op
        .backward(&BackwardCtx {
            gpu: &gpu,
            inputs: &iv,
            outputs: &ov,
            saved: &sv,
            scratch: &bv,
            kept: &Default::default(),
            grad_outputs: &gv,
            grad_inputs: &giv,
        })
        .unwrap();
    // Replay twice: recorded dispatches must give the same result again.
    for _ in 0..2 {
        gpu.run(&fwd).unwrap();
        gpu.run(&bwd).unwrap();
    }

    let rf = reference::forward(d, &x, &w, &h0, &c0);
    let rg = reference::backward(d, &x, &w, &rf, &dy, &dhl, &dcl);
    let tol = 2e-5;
    assert_close(
        "y",
        &outputs[0].download(&gpu).unwrap(),
        &rf.y,
        tol,
        Relative::Largest { floor: 1e-3 },
    );
    assert_close(
        "h_last",
        &outputs[1].download(&gpu).unwrap(),
        &rf.h_last,
        tol,
        Relative::Largest { floor: 1e-3 },
    );
    assert_close(
        "c_last",
        &outputs[2].download(&gpu).unwrap(),
        &rf.c_last,
        tol,
        Relative::Largest { floor: 1e-3 },
    );
    assert_close(
        "gates",
        &saved[0].download(&gpu).unwrap(),
        &rf.gates,
        tol,
        Relative::Largest { floor: 1e-3 },
    );
    let names = ["dx", "dw_ih", "dw_hh", "db_ih", "db_hh", "dh0", "dc0"];
    let want = [
        &rg.x, &rg.w_ih, &rg.w_hh, &rg.b_ih, &rg.b_hh, &rg.h0, &rg.c0,
    ];
    for ((name, t), w) in names.iter().zip(&grad_ins).zip(want) {
        assert_close(
            name,
            &t.download(&gpu).unwrap(),
            w,
            1e-4,
            Relative::Largest { floor: 1e-3 },
        );
    }
}

#[test]
fn lstm_matches_reference_with_zero_initial_state() {
    run_case(
        LstmDims {
            batch: 3,
            steps: 5,
            input: 19,
            hidden: 13,
        },
        1,
        false,
    );
}

#[test]
fn lstm_matches_reference_with_carried_state_and_wide_hidden() {
    run_case(
        LstmDims {
            batch: 2,
            steps: 4,
            input: 37,
            hidden: 21,
        },
        2,
        true,
    );
}

#[test]
fn lstm_refuses_bad_shapes() {
    let op = Lstm::default();
    let mut shapes = vec![
        vec![2, 3, 5],
        vec![28, 5],
        vec![28, 7],
        vec![28],
        vec![28],
        vec![2, 7],
        vec![2, 7],
    ];
    assert!(op.output_shapes(&shapes).is_ok());
    shapes[1] = vec![28, 6];
    let err = format!("{:#}", op.output_shapes(&shapes).unwrap_err());
    assert!(err.contains("w_ih"), "{err}");
}

/// W_hh's textures span two rows of texels (H x H > 4096).
#[test]
fn lstm_matches_reference_with_weights_over_several_texture_rows() {
    run_case(
        LstmDims {
            batch: 2,
            steps: 3,
            input: 5,
            hidden: 70,
        },
        3,
        true,
    );
}
