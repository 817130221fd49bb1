//! GEMM, pooling, elementwise, reduction and SGD kernels against the f64
//! reference (`uvo::reference`) on random inputs with odd shapes.

use crate::tolerance::{assert_close, Relative};
use uvo::gpu::Gpu;
use uvo::ops::elementwise::{self, Binary, Unary};
use uvo::ops::gemm::{gemm, GemmShape};
use uvo::ops::pool;
use uvo::ops::reduce::{self, Reduction};
use uvo::reference;
use uvo::reference::finite_diff::rand_vec;

fn f32s(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

/// The f64 reference is computed on the f32-rounded inputs, so the only
/// difference left is f32 arithmetic.
fn rounded(n: usize, seed: u64) -> Vec<f64> {
    rand_vec(n, seed).iter().map(|&x| x as f32 as f64).collect()
}

fn check_gemm(s: GemmShape, with_bias: bool) {
    let gpu = Gpu::shared().unwrap();
    let a = rounded(s.m * s.k, 11);
    let b = rounded(s.k * s.n, 12);
    let bias = rounded(s.n, 13);
    let c0 = rounded(s.m * s.n, 14);
    let ba = gpu.upload_f32("a", &f32s(&a));
    let bb = gpu.upload_f32("b", &f32s(&b));
    let bbias = gpu.upload_f32("bias", &f32s(&bias));
    let bc = gpu.upload_f32("c", &f32s(&c0));
    let d = gemm(&gpu, &s, &ba, &bb, with_bias.then_some(&bbias), &bc).unwrap();
    gpu.run(&[d]).unwrap();
    let got = gpu.read_f32(&bc, s.m * s.n).unwrap();
    let want = reference::gemm::gemm(&s, &a, &b, with_bias.then_some(&bias[..]), &c0);
    assert_close(
        &format!("{s:?} bias={with_bias}"),
        &got,
        &want,
        1e-5 * (s.k as f64).sqrt().max(1.0),
        Relative::Each,
    );
}

#[test]
fn gemm_matches_reference_on_odd_shapes_transposes_bias_and_accumulate() {
    let base = GemmShape::new(37, 61, 29);
    check_gemm(base, false);
    check_gemm(base, true);
    check_gemm(base.trans_a(), false);
    check_gemm(base.trans_b(), true);
    check_gemm(base.trans_a().trans_b(), false);
    check_gemm(base.accumulate(), true);
    check_gemm(base.trans_a().accumulate(), false);
    check_gemm(GemmShape::new(1, 1, 1), true);
    check_gemm(GemmShape::new(1, 1, 1).trans_a().trans_b(), false);
    check_gemm(GemmShape::new(5, 3, 130), true);
    check_gemm(GemmShape::new(64, 64, 64).trans_b(), false);
    check_gemm(GemmShape::new(2, 300, 7), true);
}

#[test]
fn vec4_gemm_matches_reference_on_aligned_shapes_with_ragged_blocks() {
    // Multiples of 4 but not of the 8x8 block, in all four transpositions.
    for base in [
        GemmShape::new(36, 20, 12),
        GemmShape::new(5, 44, 8),
        GemmShape::new(12, 4, 100),
        GemmShape::new(4, 4, 4),
        // One row, as the LSTM's and the head's GEMMs of one frame pair.
        GemmShape::new(1, 36, 12),
    ] {
        for s in [
            base,
            base.trans_b(),
            base.trans_a(),
            base.trans_a().trans_b(),
            base.accumulate(),
        ] {
            if s.vec4_aligned() {
                check_gemm(s, false);
                check_gemm(s, true);
            }
        }
    }
    assert!(GemmShape::new(36, 20, 12)
        .trans_a()
        .trans_b()
        .vec4_aligned());
    assert!(!GemmShape::new(37, 61, 29).vec4_aligned());
}

#[test]
fn gemm_on_sub_matrices_at_offsets_matches_reference() {
    use uvo::ops::gemm::{gemm_at, GemmOffsets};
    let gpu = Gpu::shared().unwrap();
    // Aligned offsets (vec4 kernel) and odd ones (scalar kernel).
    for (s, off) in [
        (GemmShape::new(12, 8, 16), GemmOffsets { a: 8, b: 4, c: 12 }),
        (
            GemmShape::new(12, 8, 16).trans_b(),
            GemmOffsets { a: 3, b: 5, c: 7 },
        ),
        (
            GemmShape::new(9, 5, 7).trans_a().accumulate(),
            GemmOffsets { a: 11, b: 2, c: 1 },
        ),
    ] {
        let pad = 13;
        let a = rounded(off.a + s.m * s.k + pad, 71);
        let b = rounded(off.b + s.k * s.n + pad, 72);
        let c0 = rounded(off.c + s.m * s.n + pad, 73);
        let (ba, bb, bc) = (
            gpu.upload_f32("a", &f32s(&a)),
            gpu.upload_f32("b", &f32s(&b)),
            gpu.upload_f32("c", &f32s(&c0)),
        );
        gpu.run(&[gemm_at(&gpu, &s, off, &ba, &bb, None, &bc).unwrap()])
            .unwrap();
        let got = gpu.read_f32(&bc, c0.len()).unwrap();
        let sub = reference::gemm::gemm(&s, &a[off.a..], &b[off.b..], None, &c0[off.c..]);
        let mut want = c0.clone();
        want[off.c..off.c + s.m * s.n].copy_from_slice(&sub);
        assert_close(
            &format!("{s:?} {off:?}"),
            &got,
            &want,
            1e-5 * 4.0,
            Relative::Each,
        );
    }
}

#[test]
fn tensor_upload_write_download_round_trip_and_length_errors() {
    use uvo::tensor::Tensor;
    let gpu = Gpu::shared().unwrap();
    let t = Tensor::upload(&gpu, "t", &[2, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap();
    assert_eq!(t.numel(), 6);
    assert_eq!(
        t.download(&gpu).unwrap(),
        vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    );
    t.write(&gpu, &[0.5; 6]).unwrap();
    assert_eq!(t.download(&gpu).unwrap(), vec![0.5; 6]);
    let err = Tensor::upload(&gpu, "bad", &[2, 3], &[1.0; 5])
        .err()
        .expect("wrong length");
    assert!(format!("{err:#}").contains("bad"), "{err:#}");
    assert!(t.write(&gpu, &[1.0; 7]).is_err());
    assert_eq!(
        Tensor::zeros(&gpu, "z", &[4]).download(&gpu).unwrap(),
        vec![0.0; 4]
    );
}

#[test]
fn gemm_rejects_too_small_buffers() {
    let gpu = Gpu::shared().unwrap();
    let small = gpu.upload_f32("small", &[0.0; 4]);
    let other = gpu.upload_f32("other", &[0.0; 100]);
    let c = gpu.upload_f32("c", &[0.0; 100]);
    let err = gemm(&gpu, &GemmShape::new(3, 3, 3), &small, &other, None, &c)
        .err()
        .expect("must fail");
    assert!(format!("{err:#}").contains("gemm A"), "{err:#}");
}

#[test]
fn elementwise_forward_and_backward_match_reference() {
    let gpu = Gpu::shared().unwrap();
    let n = 1000;
    let x: Vec<f64> = rounded(n, 21).iter().map(|v| v * 6.0).collect();
    let y = rounded(n, 22);
    let bx = gpu.upload_f32("x", &f32s(&x));
    let by = gpu.upload_f32("y", &f32s(&y));
    let out = gpu.storage_buffer("out", (n * 4) as u64);
    let run_unary = |op: Unary| {
        let d = elementwise::unary(&gpu, op, n, &bx, &out).unwrap();
        gpu.run(&[d]).unwrap();
        gpu.read_f32(&out, n).unwrap()
    };
    let s = elementwise::LEAKY_SLOPE as f64;
    assert_close(
        "leaky_relu",
        &run_unary(Unary::LeakyRelu(0.1)),
        &reference::elementwise::leaky_relu(&x, s),
        1e-6,
        Relative::Each,
    );
    assert_close(
        "tanh",
        &run_unary(Unary::Tanh),
        &reference::elementwise::tanh(&x),
        1e-6,
        Relative::Each,
    );
    assert_close(
        "sigmoid",
        &run_unary(Unary::Sigmoid),
        &reference::elementwise::sigmoid(&x),
        1e-6,
        Relative::Each,
    );
    assert_close(
        "scale",
        &run_unary(Unary::Scale(-2.5)),
        &reference::elementwise::scale(&x, -2.5),
        1e-6,
        Relative::Each,
    );
    let before = run_unary(Unary::Scale(1.0));
    let acc = run_unary(Unary::Accumulate(0.5));
    let want: Vec<f64> = before
        .iter()
        .zip(&x)
        .map(|(b, x)| *b as f64 + 0.5 * x)
        .collect();
    assert_close("accumulate", &acc, &want, 1e-6, Relative::Each);

    let run_binary = |op: Binary, first: &wgpu::Buffer| {
        let d = elementwise::binary(&gpu, op, n, first, &by, &out).unwrap();
        gpu.run(&[d]).unwrap();
        gpu.read_f32(&out, n).unwrap()
    };
    assert_close(
        "add",
        &run_binary(Binary::Add(-0.5), &bx),
        &reference::elementwise::add(&x, &y, -0.5),
        1e-6,
        Relative::Each,
    );
    assert_close(
        "leaky_relu_bwd",
        &run_binary(Binary::LeakyReluBwd(0.1), &bx),
        &reference::elementwise::leaky_relu_backward(&x, &y, s),
        1e-6,
        Relative::Each,
    );
    let t = reference::elementwise::tanh(&x);
    let bt = gpu.upload_f32("t", &f32s(&t));
    assert_close(
        "tanh_bwd",
        &run_binary(Binary::TanhBwd, &bt),
        &reference::elementwise::tanh_backward(&t, &y),
        1e-6,
        Relative::Each,
    );
    let sg = reference::elementwise::sigmoid(&x);
    let bs = gpu.upload_f32("s", &f32s(&sg));
    assert_close(
        "sigmoid_bwd",
        &run_binary(Binary::SigmoidBwd, &bs),
        &reference::elementwise::sigmoid_backward(&sg, &y),
        1e-6,
        Relative::Each,
    );

    let d = elementwise::fill(&gpu, n, 3.25, &out).unwrap();
    gpu.run(&[d]).unwrap();
    assert!(gpu.read_f32(&out, n).unwrap().iter().all(|&v| v == 3.25));
}

#[test]
fn reductions_of_any_length_match_reference_and_are_deterministic() {
    let gpu = Gpu::shared().unwrap();
    for &n in &[1usize, 255, 1024, 1025, 1_000_003] {
        let x = rounded(n, 31 + n as u64);
        let bx = gpu.upload_f32("x", &f32s(&x));
        let scratch: Vec<wgpu::Buffer> = reduce::scratch_lens(n)
            .iter()
            .map(|&l| gpu.storage_buffer("s", (l * 4) as u64))
            .collect();
        let scratch_refs: Vec<&wgpu::Buffer> = scratch.iter().collect();
        let out = gpu.storage_buffer("out", 4);
        for (kind, want) in [
            (Reduction::Sum, reference::reduce::sum(&x)),
            (Reduction::Mean, reference::reduce::mean(&x)),
            (Reduction::SumSquares, reference::reduce::sum_squares(&x)),
        ] {
            let ds = reduce::reduce(&gpu, kind, n, &bx, &scratch_refs, &out).unwrap();
            gpu.run(&ds).unwrap();
            let first = gpu.read_f32(&out, 1).unwrap()[0];
            gpu.run(&ds).unwrap();
            let second = gpu.read_f32(&out, 1).unwrap()[0];
            assert_eq!(
                first.to_bits(),
                second.to_bits(),
                "{kind:?} n={n} not deterministic"
            );
            // Sums of n signed values: f32 error grows like sqrt(n) * |x|.
            let tol = 1e-6 * (n as f64).sqrt() * 4.0;
            assert!(
                (first as f64 - want).abs() <= tol * want.abs().max(1.0),
                "{kind:?} n={n}: got {first}, want {want}"
            );
        }
    }
}

#[test]
fn column_sum_matches_reference() {
    let gpu = Gpu::shared().unwrap();
    let (rows, cols) = (13, 70);
    let x = rounded(rows * cols, 41);
    let bx = gpu.upload_f32("x", &f32s(&x));
    let out = gpu.storage_buffer("out", (cols * 4) as u64);
    gpu.run(&[reduce::column_sum(&gpu, rows, cols, 2.0, &bx, &out).unwrap()])
        .unwrap();
    let want: Vec<f64> = (0..cols)
        .map(|c| 2.0 * (0..rows).map(|r| x[r * cols + c]).sum::<f64>())
        .collect();
    assert_close(
        "column_sum",
        &gpu.read_f32(&out, cols).unwrap(),
        &want,
        1e-5,
        Relative::Each,
    );
}

#[test]
fn global_avg_pool_forward_and_backward_match_reference() {
    let gpu = Gpu::shared().unwrap();
    for &(batch, channels) in &[(1usize, 3usize), (3, 5)] {
        let (h, w) = (7, 13);
        let planes = batch * channels;
        let x = rounded(planes * h * w, 51);
        let dy = rounded(planes, 52);
        let bx = gpu.upload_f32("x", &f32s(&x));
        let by = gpu.storage_buffer("y", (planes * 4) as u64);
        let bdy = gpu.upload_f32("dy", &f32s(&dy));
        let bdx = gpu.storage_buffer("dx", (planes * h * w * 4) as u64);
        let f = pool::forward(&gpu, planes, h * w, &bx, &by).unwrap();
        let b = pool::backward(&gpu, planes, h * w, &bdy, &bdx).unwrap();
        gpu.run(&[f, b]).unwrap();
        assert_close(
            "pool fwd",
            &gpu.read_f32(&by, planes).unwrap(),
            &reference::pool::global_avg_pool(&x, planes, h * w),
            1e-6,
            Relative::Each,
        );
        assert_close(
            "pool bwd",
            &gpu.read_f32(&bdx, planes * h * w).unwrap(),
            &reference::pool::global_avg_pool_backward(&dy, h * w),
            1e-6,
            Relative::Each,
        );
    }
}
