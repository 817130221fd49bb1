//! conv2d autotune: every tile it may choose matches the f64 reference on
//! odd shapes (so a tuned run is as correct as the rules), its choice is
//! one of those tiles and survives in its cache file, and a foreign or
//! broken cache file is ignored. Also: every load path (weights shared over a
//! subgroup or not, operands in buffers or textures) matches the reference,
//! and a plan counts conv2d's own scratch.

use crate::tolerance::{assert_close, f32_sum_rounding, Relative};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use uvo::gpu::Gpu;
use uvo::graph::{Graph, PlanOptions};
use uvo::ops::conv2d::{self, Conv2dShape, Kernel, Launch};
use uvo::ops::conv2d_operands::{Store, ROW_TEXELS};
use uvo::ops::conv2d_tune::{candidates, Bound, Tuner};
use uvo::ops::optim::OptimizerSettings;
use uvo::reference::conv2d as reference;

fn random(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

fn f32s(v: &[f64]) -> Vec<f32> {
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
        padding: k / 2,
    }
}

/// Odd shapes shaped like the encoder's: a 7x7/2 first layer on 6 channels,
/// a 5x5/2, and 3x3 at stride 1 and 2 with channel counts off the tile.
fn odd_shapes() -> Vec<Conv2dShape> {
    vec![
        shape(2, 6, 13, 19, 9, 7, 2),
        shape(1, 7, 11, 17, 13, 5, 2),
        shape(3, 9, 5, 11, 10, 3, 1),
        shape(2, 13, 9, 7, 5, 3, 2),
    ]
}

#[test]
fn every_candidate_tile_matches_the_reference() {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for s in odd_shapes() {
        let (x, w, b, dz) = (
            random(&mut rng, s.input_len()),
            random(&mut rng, s.weight_len()),
            random(&mut rng, s.out_channels),
            random(&mut rng, s.output_len()),
        );
        let want_y = reference::forward(&s, &x, &w, &b, true);
        let want_dx = reference::backward_data(&s, &dz, &w);
        let (want_dw, want_db) = reference::backward_weight(&s, &x, &dz);
        let up = |l: &str, v: &[f64]| gpu.upload_f32(l, &f32s(v));
        let (bx, bw, bb, bdz) = (up("x", &x), up("w", &w), up("b", &b), up("dz", &dz));
        // Garbage first: every kernel must overwrite its output.
        let (by, bdx) = (
            gpu.upload_f32("y", &vec![7.0; s.output_len()]),
            gpu.upload_f32("dx", &vec![7.0; s.input_len()]),
        );
        let (bdw, bdb) = (
            gpu.upload_f32("dw", &vec![7.0; s.weight_len()]),
            gpu.upload_f32("db", &vec![7.0; s.out_channels]),
        );
        let bound = Bound {
            x: &bx,
            w: &bw,
            b: &bb,
            y: &by,
            dz: &bdz,
            dx: &bdx,
            dw: &bdw,
            db: &bdb,
        };
        for kernel in [
            Kernel::Forward,
            Kernel::BackwardData,
            Kernel::BackwardWeight,
        ] {
            let tiles = candidates(&gpu, &s, kernel);
            assert!(tiles.len() >= 4, "{kernel:?} {s:?}: only {tiles:?}");
            for t in tiles {
                gpu.run(&bound.record(&gpu, &s, kernel, &t).unwrap())
                    .unwrap();
                let what = format!("{kernel:?} {s:?} tiles {t:?}");
                match kernel {
                    Kernel::Forward => assert_close(
                        &what,
                        &gpu.read_f32(&by, s.output_len()).unwrap(),
                        &want_y,
                        f32_sum_rounding(s.in_channels * s.kernel_h * s.kernel_w + 1),
                        Relative::Largest { floor: 1.0 },
                    ),
                    Kernel::BackwardData => assert_close(
                        &what,
                        &gpu.read_f32(&bdx, s.input_len()).unwrap(),
                        &want_dx,
                        f32_sum_rounding(s.out_channels * s.kernel_h * s.kernel_w),
                        Relative::Largest { floor: 1.0 },
                    ),
                    Kernel::BackwardWeight => {
                        let terms = s.batch * s.out_h() * s.out_w();
                        assert_close(
                            &what,
                            &gpu.read_f32(&bdw, s.weight_len()).unwrap(),
                            &want_dw,
                            f32_sum_rounding(terms),
                            Relative::Largest { floor: 1.0 },
                        );
                        assert_close(
                            &what,
                            &gpu.read_f32(&bdb, s.out_channels).unwrap(),
                            &want_db,
                            f32_sum_rounding(terms),
                            Relative::Largest { floor: 1.0 },
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn every_load_path_matches_the_reference() {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let shared_modes: Vec<bool> = if conv2d::subgroup_weights(&gpu) {
        vec![false, true]
    } else {
        vec![false]
    };
    let modes: Vec<(bool, Store)> = shared_modes
        .iter()
        .flat_map(|&m| [(m, Store::Buffers), (m, Store::Textures)])
        .collect();
    // The last shape's packed operands span several texture rows.
    let mut shapes = odd_shapes();
    shapes.push(shape(2, 9, 33, 41, 10, 3, 1));
    const { assert!(2 * 35 * 43 * 3 > 2 * ROW_TEXELS) };
    for s in shapes {
        let (x, w, b) = (
            random(&mut rng, s.input_len()),
            random(&mut rng, s.weight_len()),
            random(&mut rng, s.out_channels),
        );
        let want = reference::forward(&s, &x, &w, &b, true);
        let (bx, bw, bb) = (
            gpu.upload_f32("x", &f32s(&x)),
            gpu.upload_f32("w", &f32s(&w)),
            gpu.upload_f32("b", &f32s(&b)),
        );
        let by = gpu.upload_f32("y", &vec![7.0; s.output_len()]);
        let dz = random(&mut rng, s.output_len());
        let want_dx = reference::backward_data(&s, &dz, &w);
        let (bdz, bdx) = (
            gpu.upload_f32("dz", &f32s(&dz)),
            gpu.upload_f32("dx", &vec![7.0; s.input_len()]),
        );
        let (want_dw, want_db) = reference::backward_weight(&s, &x, &dz);
        let (bdw, bdb) = (
            gpu.upload_f32("dw", &vec![7.0; s.weight_len()]),
            gpu.upload_f32("db", &vec![7.0; s.out_channels]),
        );
        for &(shared, store) in &modes {
            for t in candidates(&gpu, &s, Kernel::BackwardWeight) {
                let launch = Launch {
                    tiles: Some(t),
                    subgroups: Some(shared),
                    store: Some(store),
                };
                let d = conv2d::backward_weight(&gpu, &s, &bx, &bdz, &bdw, &bdb, &launch);
                if shared && t.wg % 8 != 0 {
                    assert!(d.is_err(), "partial subgroups refused");
                    continue;
                }
                gpu.run(&d.unwrap()).unwrap();
                let terms = s.batch * s.out_h() * s.out_w();
                let what = format!("backward_weight shared={shared} {store:?} {s:?} {t:?}");
                assert_close(
                    &what,
                    &gpu.read_f32(&bdw, s.weight_len()).unwrap(),
                    &want_dw,
                    f32_sum_rounding(terms),
                    Relative::Largest { floor: 1.0 },
                );
                assert_close(
                    &what,
                    &gpu.read_f32(&bdb, s.out_channels).unwrap(),
                    &want_db,
                    f32_sum_rounding(terms),
                    Relative::Largest { floor: 1.0 },
                );
            }
        }
        for &(shared, store) in &modes {
            for t in candidates(&gpu, &s, Kernel::BackwardData) {
                let launch = Launch {
                    tiles: Some(t),
                    subgroups: Some(shared),
                    store: Some(store),
                };
                let d = conv2d::backward_data(&gpu, &s, &bdz, &bw, &bdx, &launch);
                if shared && t.wg % 8 != 0 {
                    assert!(d.is_err(), "partial subgroups refused");
                    continue;
                }
                gpu.run(&d.unwrap()).unwrap();
                let got = gpu.read_f32(&bdx, s.input_len()).unwrap();
                assert_close(
                    &format!("backward_data shared={shared} {store:?} {s:?} {t:?}"),
                    &got,
                    &want_dx,
                    f32_sum_rounding(s.out_channels * s.kernel_h * s.kernel_w),
                    Relative::Largest { floor: 1.0 },
                );
            }
        }
        for &(shared, store) in &modes {
            for t in candidates(&gpu, &s, Kernel::Forward) {
                let launch = Launch {
                    tiles: Some(t),
                    subgroups: Some(shared),
                    store: Some(store),
                };
                let d = conv2d::forward(&gpu, &s, &bx, &bw, &bb, &by, true, &launch);
                if shared && t.wg % 8 != 0 {
                    assert!(d.is_err(), "partial subgroups refused");
                    continue;
                }
                gpu.run(&d.unwrap()).unwrap();
                let got = gpu.read_f32(&by, s.output_len()).unwrap();
                assert_close(
                    &format!("forward shared={shared} {store:?} {s:?} {t:?}"),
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
fn the_choice_is_a_candidate_and_is_cached_per_adapter() {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let dir = std::env::temp_dir().join(format!("uvo-tune-test-{}", std::process::id()));
    let path = dir.join("autotune.json");
    let s = shape(1, 5, 9, 13, 7, 3, 1);
    let tuner = Tuner::new(&path, &gpu.info.name);
    assert_eq!(tuner.cached(Kernel::BackwardWeight, &s), None);
    let t = tuner.tune(&gpu, &s, Kernel::BackwardWeight, 1).unwrap();
    assert!(
        candidates(&gpu, &s, Kernel::BackwardWeight).contains(&t),
        "{t:?}"
    );
    // A new tuner (a later process) reads the same choice from the file.
    assert_eq!(
        Tuner::new(&path, &gpu.info.name).cached(Kernel::BackwardWeight, &s),
        Some(t)
    );
    assert_eq!(
        Tuner::new(&path, &gpu.info.name).cached(Kernel::Forward, &s),
        None,
        "per kernel"
    );
    // Another adapter's file, or a broken one, is ignored.
    assert_eq!(
        Tuner::new(&path, "another adapter").cached(Kernel::BackwardWeight, &s),
        None
    );
    std::fs::write(&path, "{ not json").unwrap();
    let fresh = Tuner::new(&path, &gpu.info.name);
    assert_eq!(fresh.cached(Kernel::BackwardWeight, &s), None);
    let again = fresh.tune(&gpu, &s, Kernel::BackwardWeight, 1).unwrap();
    assert!(candidates(&gpu, &s, Kernel::BackwardWeight).contains(&again));
    assert!(
        serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(&path).unwrap()).is_ok(),
        "rewritten whole"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_training_plan_counts_the_conv_scratch() {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    // 3 x 24 x 32 positions: long enough that the weight gradient is split.
    let s = shape(3, 5, 24, 32, 6, 3, 1);
    let mut g = Graph::new();
    let x = g.input("x", &[s.batch, s.in_channels, s.in_h, s.in_w]);
    let w = g.parameter("w", &[s.out_channels, s.in_channels, 3, 3]);
    let b = g.parameter("b", &[s.out_channels]);
    let y = g.conv2d(x, w, b, 1, 1, true).unwrap();
    let loss = g.sum(y).unwrap();
    let infer = g
        .compile(&gpu, PlanOptions::inference().keep(&[y]))
        .unwrap()
        .memory();
    let train = g
        .compile(
            &gpu,
            PlanOptions::training(loss, OptimizerSettings::sgd(0.1, 0.0)),
        )
        .unwrap()
        .memory();
    // Forward: packed input (padded, channel quads) and packed weights.
    let quads = |c: usize| c.div_ceil(4) * 16;
    let packed_x = (s.batch * (s.in_h + 2) * (s.in_w + 2) * quads(s.in_channels)) as u64;
    assert!(
        infer.op_scratch_bytes >= packed_x,
        "inference scratch {} < packed input {packed_x}",
        infer.op_scratch_bytes
    );
    // Training adds the backward's packings and split-K partials.
    assert!(conv2d_splits(&s) > 1);
    let partials = (conv2d_splits(&s) * s.weight_len() * 4) as u64;
    assert!(
        train.op_scratch_bytes >= infer.op_scratch_bytes + partials,
        "training scratch {} vs inference {} + partials {partials}",
        train.op_scratch_bytes,
        infer.op_scratch_bytes
    );
    assert_eq!(
        train.total_bytes(),
        train.planned_bytes + train.persistent_bytes + train.op_scratch_bytes
    );
}

fn conv2d_splits(s: &Conv2dShape) -> usize {
    let d = uvo::ops::conv2d::default_tiles(&Gpu::shared().unwrap(), s, Kernel::BackwardWeight);
    let blocks =
        (s.kernel_h * s.kernel_w * s.in_channels.div_ceil(4)).div_ceil((d.wg * d.tn) as usize);
    let wanted = uvo::ops::conv2d::choose_splits(
        s,
        blocks * s.out_channels.div_ceil(4).div_ceil(d.tm4 as usize),
    );
    // As backward_weight with its tiles given: whole rows per split.
    let rows = s.batch * s.out_h();
    rows.div_ceil(rows.div_ceil(wanted))
}
