//! conv2d: GPU kernels against the f64 reference on random inputs with odd
//! shapes (not multiples of any tile), and the reference backward against
//! central finite differences.

use crate::tolerance::{assert_close, f32_sum_rounding, Relative};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use uvo::gpu::{Dispatch, Gpu};
use uvo::ops::conv2d::{self, Conv2dShape, Launch, Tiles};
use uvo::reference::conv2d as reference;

fn random(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

fn to_f32(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&a| a as f32).collect()
}

fn shape(
    batch: usize,
    ci: usize,
    h: usize,
    w: usize,
    co: usize,
    k: usize,
    stride: usize,
    padding: usize,
) -> Conv2dShape {
    Conv2dShape {
        batch,
        in_channels: ci,
        in_h: h,
        in_w: w,
        out_channels: co,
        kernel_h: k,
        kernel_w: k,
        stride,
        padding,
    }
}

/// Odd shapes: 7x13 images, 3 and 5 channels, batch 1 and 3, stride 1 and 2,
/// kernels 1/3/5/7, padding 0 and k/2, channel counts that are not
/// multiples of the tile.
fn odd_shapes() -> Vec<Conv2dShape> {
    vec![
        shape(1, 3, 7, 13, 5, 3, 1, 1),
        shape(3, 5, 7, 13, 3, 3, 2, 1),
        shape(1, 3, 7, 13, 11, 1, 1, 0),
        shape(3, 3, 7, 13, 13, 5, 2, 2),
        shape(1, 5, 7, 13, 9, 5, 1, 0),
        shape(3, 5, 13, 7, 6, 7, 2, 3),
        shape(1, 3, 9, 13, 17, 7, 1, 3),
        shape(2, 5, 7, 13, 4, 3, 2, 0),
        shape(1, 19, 5, 6, 3, 3, 1, 1),
        Conv2dShape {
            batch: 2,
            in_channels: 3,
            in_h: 8,
            in_w: 11,
            out_channels: 5,
            kernel_h: 3,
            kernel_w: 5,
            stride: 3,
            padding: 1,
        },
    ]
}

/// Tile variants beyond the defaults: register blocks in both directions,
/// small workgroups, a forced split-K.
fn tile_variants() -> Vec<Option<Tiles>> {
    vec![
        None,
        Some(Tiles {
            wg: 32,
            tm4: 1,
            tn: 3,
            splits: 3,
        }),
        Some(Tiles {
            wg: 16,
            tm4: 2,
            tn: 4,
            splits: 1,
        }),
    ]
}

/// Random x, w and b of a forward of shape `s`, on the host and uploaded,
/// and a buffer for y.
struct Forward {
    x: Vec<f64>,
    w: Vec<f64>,
    b: Vec<f64>,
    bx: wgpu::Buffer,
    bw: wgpu::Buffer,
    bb: wgpu::Buffer,
    by: wgpu::Buffer,
}

fn forward_operands(gpu: &Gpu, rng: &mut ChaCha8Rng, s: &Conv2dShape) -> Forward {
    let x = random(rng, s.input_len());
    let w = random(rng, s.weight_len());
    let b = random(rng, s.out_channels);
    Forward {
        bx: gpu.upload_f32("x", &to_f32(&x)),
        bw: gpu.upload_f32("w", &to_f32(&w)),
        bb: gpu.upload_f32("b", &to_f32(&b)),
        by: gpu.storage_buffer("y", (s.output_len() * 4) as u64),
        x,
        w,
        b,
    }
}

fn run(gpu: &Gpu, d: Vec<Dispatch>) {
    gpu.run(&d).expect("conv2d dispatch");
}

#[test]
fn forward_matches_reference_on_odd_shapes() {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for s in odd_shapes() {
        let Forward {
            x,
            w,
            b,
            bx,
            bw,
            bb,
            by,
        } = forward_operands(&gpu, &mut rng, &s);
        for leaky in [false, true] {
            let want = reference::forward(&s, &x, &w, &b, leaky);
            for t in tile_variants() {
                let d = match t {
                    None => conv2d::forward(&gpu, &s, &bx, &bw, &bb, &by, leaky, &Launch::TUNED),
                    Some(t) => {
                        conv2d::forward(&gpu, &s, &bx, &bw, &bb, &by, leaky, &Launch::tiles(t))
                    }
                }
                .unwrap();
                run(&gpu, d);
                let got = gpu.read_f32(&by, s.output_len()).unwrap();
                assert_close(
                    &format!("forward leaky={leaky} tiles={t:?} {s:?}"),
                    &got,
                    &want,
                    f32_sum_rounding(s.in_channels * s.kernel_h * s.kernel_w + 1),
                    Relative::Largest { floor: 1.0 },
                );
            }
        }
    }
}

#[test]
fn backward_data_matches_reference_on_odd_shapes() {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for s in odd_shapes() {
        let dz = random(&mut rng, s.output_len());
        let w = random(&mut rng, s.weight_len());
        let want = reference::backward_data(&s, &dz, &w);
        let (bdz, bw) = (
            gpu.upload_f32("dz", &to_f32(&dz)),
            gpu.upload_f32("w", &to_f32(&w)),
        );
        // Garbage in dx first: the kernel must overwrite, not accumulate.
        let bdx = gpu.upload_f32("dx", &vec![7.0; s.input_len()]);
        for t in tile_variants() {
            let d = match t {
                None => conv2d::backward_data(&gpu, &s, &bdz, &bw, &bdx, &Launch::TUNED),
                Some(t) => conv2d::backward_data(&gpu, &s, &bdz, &bw, &bdx, &Launch::tiles(t)),
            }
            .unwrap();
            run(&gpu, d);
            let got = gpu.read_f32(&bdx, s.input_len()).unwrap();
            assert_close(
                &format!("backward_data tiles={t:?} {s:?}"),
                &got,
                &want,
                f32_sum_rounding(s.out_channels * s.kernel_h * s.kernel_w),
                Relative::Largest { floor: 1.0 },
            );
        }
    }
}

#[test]
fn backward_weight_matches_reference_on_odd_shapes() {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    for s in odd_shapes() {
        let x = random(&mut rng, s.input_len());
        let dz = random(&mut rng, s.output_len());
        let (want_w, want_b) = reference::backward_weight(&s, &x, &dz);
        let (bx, bdz) = (
            gpu.upload_f32("x", &to_f32(&x)),
            gpu.upload_f32("dz", &to_f32(&dz)),
        );
        let bdw = gpu.upload_f32("dw", &vec![7.0; s.weight_len()]);
        let bdb = gpu.upload_f32("db", &vec![7.0; s.out_channels]);
        let terms = s.batch * s.out_h() * s.out_w();
        for t in tile_variants() {
            let d = match t {
                None => conv2d::backward_weight(&gpu, &s, &bx, &bdz, &bdw, &bdb, &Launch::TUNED),
                Some(t) => {
                    conv2d::backward_weight(&gpu, &s, &bx, &bdz, &bdw, &bdb, &Launch::tiles(t))
                }
            }
            .unwrap();
            run(&gpu, d);
            let got_w = gpu.read_f32(&bdw, s.weight_len()).unwrap();
            let got_b = gpu.read_f32(&bdb, s.out_channels).unwrap();
            assert_close(
                &format!("backward_weight dw tiles={t:?} {s:?}"),
                &got_w,
                &want_w,
                f32_sum_rounding(terms),
                Relative::Largest { floor: 1.0 },
            );
            assert_close(
                &format!("backward_weight db tiles={t:?} {s:?}"),
                &got_b,
                &want_b,
                f32_sum_rounding(terms),
                Relative::Largest { floor: 1.0 },
            );
        }
    }
}

#[test]
fn split_k_matches_reference_on_a_long_reduction() {
    // Long enough (3 x 20 x 30 positions) that the default rule splits it.
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let s = shape(3, 4, 20, 30, 5, 3, 1, 1);
    assert!(
        conv2d::choose_splits(&s, 1) > 1,
        "this shape should be split"
    );
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let x = random(&mut rng, s.input_len());
    let dz = random(&mut rng, s.output_len());
    let (want_w, want_b) = reference::backward_weight(&s, &x, &dz);
    let (bx, bdz) = (
        gpu.upload_f32("x", &to_f32(&x)),
        gpu.upload_f32("dz", &to_f32(&dz)),
    );
    let bdw = gpu.storage_buffer("dw", (s.weight_len() * 4) as u64);
    let bdb = gpu.storage_buffer("db", (s.out_channels * 4) as u64);
    let d = conv2d::backward_weight(&gpu, &s, &bx, &bdz, &bdw, &bdb, &Launch::TUNED).unwrap();
    assert_eq!(
        d.len(),
        5,
        "split-K records two packs, partials, reduce and bias dispatches"
    );
    run(&gpu, d);
    let terms = s.batch * s.out_h() * s.out_w();
    assert_close(
        &format!("split-K dw {s:?}"),
        &gpu.read_f32(&bdw, s.weight_len()).unwrap(),
        &want_w,
        f32_sum_rounding(terms),
        Relative::Largest { floor: 1.0 },
    );
    assert_close(
        &format!("split-K db {s:?}"),
        &gpu.read_f32(&bdb, s.out_channels).unwrap(),
        &want_b,
        f32_sum_rounding(terms),
        Relative::Largest { floor: 1.0 },
    );
}

#[test]
fn replays_are_bit_identical() {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let s = shape(2, 5, 11, 17, 7, 3, 2, 1);
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let bx = gpu.upload_f32("x", &to_f32(&random(&mut rng, s.input_len())));
    let bdz = gpu.upload_f32("dz", &to_f32(&random(&mut rng, s.output_len())));
    let bdw = gpu.storage_buffer("dw", (s.weight_len() * 4) as u64);
    let bdb = gpu.storage_buffer("db", (s.out_channels * 4) as u64);
    let t = Tiles {
        wg: 32,
        tm4: 1,
        tn: 1,
        splits: 4,
    };
    let d = conv2d::backward_weight(&gpu, &s, &bx, &bdz, &bdw, &bdb, &Launch::tiles(t)).unwrap();
    gpu.run(&d).unwrap();
    let first = gpu.read_u32(&bdw, s.weight_len()).unwrap();
    gpu.run(&d).unwrap();
    assert_eq!(first, gpu.read_u32(&bdw, s.weight_len()).unwrap());
}

#[test]
fn bad_shapes_and_short_buffers_are_errors() {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let s = shape(1, 3, 4, 4, 2, 7, 1, 0); // kernel larger than the input
    let b = gpu.storage_buffer("b", 4096);
    let e = conv2d::forward(&gpu, &s, &b, &b, &b, &b, false, &Launch::TUNED)
        .err()
        .expect("must fail")
        .to_string();
    assert!(e.contains("larger than the padded input"), "{e}");
    let s = shape(1, 3, 20, 20, 2, 3, 1, 1);
    let small = gpu.storage_buffer("small", 16);
    let e = conv2d::forward(&gpu, &s, &small, &b, &b, &b, false, &Launch::TUNED)
        .err()
        .expect("must fail")
        .to_string();
    assert!(e.contains("conv2d x:") && e.contains("smaller"), "{e}");
    let zero = Conv2dShape { stride: 0, ..s };
    assert!(conv2d::backward_data(&gpu, &zero, &b, &b, &b, &Launch::TUNED).is_err());
}

/// Loss L = sum(c * act(conv(x, w) + b)); its gradients by the reference
/// backward against central differences in f64.
#[test]
fn reference_backward_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    for (s, leaky) in [
        (shape(2, 3, 5, 6, 4, 3, 2, 1), true),
        (shape(1, 2, 6, 5, 3, 5, 1, 2), false),
        (shape(1, 2, 7, 7, 2, 3, 3, 0), true),
    ] {
        let x = random(&mut rng, s.input_len());
        let w = random(&mut rng, s.weight_len());
        let b = random(&mut rng, s.out_channels);
        let c = random(&mut rng, s.output_len());
        let loss = |x: &[f64], w: &[f64], b: &[f64]| -> f64 {
            reference::forward(&s, x, w, b, leaky)
                .iter()
                .zip(&c)
                .map(|(y, c)| y * c)
                .sum()
        };
        let z = reference::forward_linear(&s, &x, &w, &b);
        let dz = reference::activation_backward(&z, &c, leaky);
        let dx = reference::backward_data(&s, &dz, &w);
        let (dw, db) = reference::backward_weight(&s, &x, &dz);
        let h = 1e-6;
        let fd = |v: &[f64], i: usize, f: &dyn Fn(&[f64]) -> f64| -> f64 {
            let mut p = v.to_vec();
            p[i] += h;
            let up = f(&p);
            p[i] -= 2.0 * h;
            (up - f(&p)) / (2.0 * h)
        };
        for i in 0..x.len() {
            let n = fd(&x, i, &|v| loss(v, &w, &b));
            assert!(
                (n - dx[i]).abs() < 1e-6 * (1.0 + n.abs()),
                "{s:?} dx[{i}]: fd {n} vs {}",
                dx[i]
            );
        }
        for i in 0..w.len() {
            let n = fd(&w, i, &|v| loss(&x, v, &b));
            assert!(
                (n - dw[i]).abs() < 1e-6 * (1.0 + n.abs()),
                "{s:?} dw[{i}]: fd {n} vs {}",
                dw[i]
            );
        }
        for i in 0..b.len() {
            let n = fd(&b, i, &|v| loss(&x, &w, v));
            assert!(
                (n - db[i]).abs() < 1e-6 * (1.0 + n.abs()),
                "{s:?} db[{i}]: fd {n} vs {}",
                db[i]
            );
        }
    }
}

/// The layer backward that reads the forward's packed input and the
/// backward-data kernel's packed (bordered) output gradient gives the very
/// bits of the separate kernels that pack their own, and both the reference.
#[test]
fn the_layer_backward_on_reused_packed_operands_matches_the_separate_kernels() {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    for s in odd_shapes() {
        let (x, w) = (
            random(&mut rng, s.input_len()),
            random(&mut rng, s.weight_len()),
        );
        let dz = random(&mut rng, s.output_len());
        let (bx, bw, bdz) = (
            gpu.upload_f32("x", &to_f32(&x)),
            gpu.upload_f32("w", &to_f32(&w)),
            gpu.upload_f32("dz", &to_f32(&dz)),
        );
        let bb = gpu.upload_f32("b", &vec![0.0; s.out_channels]);
        let by = gpu.upload_f32("y", &vec![0.0; s.output_len()]);
        let seven = |n: usize| gpu.upload_f32("out", &vec![7.0; n]);
        let (dx1, dw1, db1) = (
            seven(s.input_len()),
            seven(s.weight_len()),
            seven(s.out_channels),
        );
        let (dx2, dw2, db2) = (
            seven(s.input_len()),
            seven(s.weight_len()),
            seven(s.out_channels),
        );
        let (fwd, packed_x) =
            conv2d::forward_keeping_input(&gpu, &s, &bx, &bw, &bb, &by, false, &Launch::TUNED)
                .unwrap();
        run(&gpu, fwd);
        run(
            &gpu,
            conv2d::backward(
                &gpu,
                &s,
                &bx,
                Some(&packed_x),
                &bw,
                &bdz,
                Some(&dx1),
                &dw1,
                Some(&db1),
            )
            .unwrap(),
        );
        run(
            &gpu,
            conv2d::backward_data(&gpu, &s, &bdz, &bw, &dx2, &Launch::TUNED).unwrap(),
        );
        run(
            &gpu,
            conv2d::backward_weight(&gpu, &s, &bx, &bdz, &dw2, &db2, &Launch::TUNED).unwrap(),
        );
        let read = |b: &wgpu::Buffer, n: usize| gpu.read_f32(b, n).unwrap();
        let (got_dx, got_dw) = (read(&dx1, s.input_len()), read(&dw1, s.weight_len()));
        assert_eq!(got_dx, read(&dx2, s.input_len()), "dx {s:?}");
        assert_eq!(got_dw, read(&dw2, s.weight_len()), "dw {s:?}");
        assert_eq!(
            read(&db1, s.out_channels),
            read(&db2, s.out_channels),
            "db {s:?}"
        );
        let (want_dw, _) = reference::backward_weight(&s, &x, &dz);
        let terms = s.batch * s.out_h() * s.out_w();
        assert_close(
            &format!("reused dw {s:?}"),
            &got_dw,
            &want_dw,
            f32_sum_rounding(terms),
            Relative::Largest { floor: 1.0 },
        );
        let want_dx = reference::backward_data(&s, &dz, &w);
        let taps = s.out_channels * s.kernel_h * s.kernel_w;
        assert_close(
            &format!("reused dx {s:?}"),
            &got_dx,
            &want_dx,
            f32_sum_rounding(taps),
            Relative::Largest { floor: 1.0 },
        );
    }
}

/// A frame pair's deep layers have a handful of output pixels: the rules
/// give them fewer positions per invocation (on a CPU adapter, whose
/// smallest workgroup is 8), and the outputs are the same bits as with the
/// full tile, and the reference's.
#[test]
fn few_output_pixels_take_a_narrower_tile_with_the_same_bits() {
    let gpu = Gpu::shared().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    // 2 x 1 and 4 x 2 outputs at batch 1, as conv6 and conv4 of `small`.
    for s in [
        shape(1, 37, 3, 2, 29, 3, 2, 1),
        shape(1, 21, 7, 3, 13, 3, 2, 1),
    ] {
        let columns = s.batch * s.out_h() * s.out_w();
        let rules = conv2d::default_tiles(&gpu, &s, conv2d::Kernel::Forward);
        if gpu.info.device_type == wgpu::DeviceType::Cpu {
            assert!(
                (rules.wg * rules.tn) as usize <= 2 * columns.max(8),
                "{columns} columns, tiles {rules:?}"
            );
        }
        let Forward {
            x,
            w,
            b,
            bx,
            bw,
            bb,
            by,
        } = forward_operands(&gpu, &mut rng, &s);
        let outputs = |launch: &Launch| {
            run(
                &gpu,
                conv2d::forward(&gpu, &s, &bx, &bw, &bb, &by, true, launch).unwrap(),
            );
            gpu.read_f32(&by, s.output_len()).unwrap()
        };
        let narrow = outputs(&Launch::TUNED);
        let full = outputs(&Launch::tiles(Tiles { tn: 8, ..rules }));
        assert_eq!(narrow, full, "{s:?}");
        assert_close(
            &format!("forward {s:?}"),
            &narrow,
            &reference::forward(&s, &x, &w, &b, true),
            f32_sum_rounding(s.in_channels * s.kernel_h * s.kernel_w + 1),
            Relative::Largest { floor: 1.0 },
        );
    }
}
