//! The window sampler: deterministic for a seed, relative poses equal to
//! `P_{i-1}^-1 P_i` of the written poses, reversal and mirroring invert /
//! conjugate them, and the worker thread yields exactly `batch_at`.

use crate::data_support;
use data_support::{temp_dir, write_sequence};
use std::sync::Arc;
use uvo::data::cache::CachePolicy;
use uvo::data::kitti::Camera;
use uvo::data::sampler::{mirror_pose, Sampler, SamplerConfig, WindowSource};
use uvo::lie::pose_file::read_poses;
use uvo::lie::Pose;

const W: u32 = 10;
const H: u32 = 6;

fn dataset(name: &str) -> std::path::PathBuf {
    let root = temp_dir(name);
    write_sequence(&root, "00", 12, W, H, 21);
    write_sequence(&root, "01", 9, W, H, 22);
    root
}

fn source(root: &std::path::Path, cfg: SamplerConfig) -> WindowSource {
    WindowSource::load(
        root,
        &["00".into(), "01".into()],
        Camera::LeftColour,
        W,
        H,
        &CachePolicy::Off,
        cfg,
    )
    .unwrap()
}

fn close(a: &Pose, b: &Pose) -> bool {
    (a.r - b.r).norm() < 1e-9 && (a.t - b.t).norm() < 1e-9
}

#[test]
fn same_seed_same_batches_other_seed_other_order() {
    let root = dataset("sampler-det");
    let cfg = SamplerConfig {
        seq_len: 3,
        batch: 4,
        seed: 5,
        jitter: 0.2,
        reverse_probability: 0.5,
        mirror_probability: 0.5,
        ..SamplerConfig::default()
    };
    let a = source(&root, cfg.clone());
    let b = source(&root, cfg.clone());
    let c = source(&root, SamplerConfig { seed: 6, ..cfg });
    let (mut oa, mut ob, mut oc) = (None, None, None);
    let mut differs = false;
    for i in 0..6 {
        let x = a.batch_at(i, &mut oa);
        let y = b.batch_at(i, &mut ob);
        let z = c.batch_at(i, &mut oc);
        assert_eq!(x.images, y.images, "batch {i}");
        assert_eq!(x.windows, y.windows);
        assert!(x.relative.iter().zip(&y.relative).all(|(p, q)| close(p, q)));
        differs |= x.windows != z.windows || x.images != z.images;
    }
    assert!(differs, "another seed must give another order");
    // 9 + 6 windows (stride 1): every one exactly once per epoch.
    let order = a.epoch_order(0);
    let mut sorted = order.clone();
    sorted.sort();
    assert_eq!(sorted, (0..a.windows.len() as u32).collect::<Vec<_>>());
    assert_eq!(a.windows.len(), (12 - 3) + (9 - 3));
}

#[test]
fn another_draw_is_the_draw_of_another_seed() {
    let root = dataset("sampler-other-draw");
    let cfg = SamplerConfig {
        seq_len: 3,
        batch: 4,
        seed: 5,
        jitter: 0.2,
        mirror_probability: 0.5,
        ..SamplerConfig::default()
    };
    let a = source(&root, cfg.clone());
    let c = source(&root, SamplerConfig { seed: 9, ..cfg });
    let drawn = a.other_draw(9, 5);
    assert_eq!(drawn.len(), 5);
    let mut order = None;
    let mut own = None;
    let mut differs = false;
    for (i, d) in drawn.iter().enumerate() {
        let want = c.batch_at(i as u64, &mut order);
        assert_eq!(d.images, want.images, "batch {i}");
        assert_eq!(d.windows, want.windows, "batch {i}");
        let mine = a.batch_at(i as u64, &mut own);
        differs |= mine.windows != d.windows || mine.images != d.images;
    }
    assert!(differs, "the other draw must not be the source's own");
}

#[test]
fn relative_poses_are_written_poses_composed() {
    let root = dataset("sampler-rel");
    let cfg = SamplerConfig {
        seq_len: 4,
        batch: 3,
        seed: 1,
        ..SamplerConfig::default()
    };
    let src = source(&root, cfg);
    let written = [
        read_poses(&root.join("poses/00.txt")).unwrap(),
        read_poses(&root.join("poses/01.txt")).unwrap(),
    ];
    let mut order = None;
    for i in 0..5 {
        let batch = src.batch_at(i, &mut order);
        assert_eq!(batch.relative.len(), 3 * 4);
        assert_eq!(batch.images.len(), 3 * 5 * 3 * (W * H) as usize);
        for (b, w) in batch.windows.iter().enumerate() {
            let p = &written[w.sequence];
            for step in 1..=4 {
                let expect = p[w.start + step - 1].inverse() * p[w.start + step];
                assert!(
                    close(&batch.relative[b * 4 + step - 1], &expect),
                    "batch {i} window {b} step {step}"
                );
            }
            // Frames are the sequence's frames, normalised.
            let frame = &src.sequences[w.sequence].frames;
            let mut expect = vec![0f32; 3 * (W * H) as usize];
            uvo::data::frames::normalise_into(frame.frame(w.start + 2), &mut expect);
            let at = (b * 5 + 2) * expect.len();
            assert_eq!(&batch.images[at..at + expect.len()], &expect[..]);
        }
    }
}

#[test]
fn skipped_windows_step_over_frames_and_compose_their_poses() {
    let root = dataset("sampler-skip");
    let cfg = SamplerConfig {
        seq_len: 2,
        batch: 4,
        seed: 3,
        max_frame_skip: 3,
        ..SamplerConfig::default()
    };
    let src = source(&root, cfg);
    // Every start leaves room for 2 steps of 3 frames: 12 and 9 frames give 6 and 3 starts.
    assert_eq!(src.windows.len(), 6 + 3);
    let written = [
        read_poses(&root.join("poses/00.txt")).unwrap(),
        read_poses(&root.join("poses/01.txt")).unwrap(),
    ];
    let mut order = None;
    let mut seen = [false; 3];
    for i in 0..12 {
        let batch = src.batch_at(i, &mut order);
        for (b, w) in batch.windows.iter().enumerate() {
            assert!((1..=3).contains(&w.skip), "skip {}", w.skip);
            seen[w.skip - 1] = true;
            let p = &written[w.sequence];
            for step in 1..=2 {
                let (from, to) = (w.start + (step - 1) * w.skip, w.start + step * w.skip);
                let expect = p[from].inverse() * p[to];
                assert!(
                    close(&batch.relative[b * 2 + step - 1], &expect),
                    "batch {i} window {b} step {step} skip {}",
                    w.skip
                );
            }
            // The last frame of the window is frame start + 2 * skip.
            let frame = &src.sequences[w.sequence].frames;
            let mut expect = vec![0f32; 3 * (W * H) as usize];
            uvo::data::frames::normalise_into(frame.frame(w.start + 2 * w.skip), &mut expect);
            let at = (b * 3 + 2) * expect.len();
            assert_eq!(&batch.images[at..at + expect.len()], &expect[..]);
        }
    }
    assert_eq!(seen, [true; 3], "every skip of 1..=3 drawn in 48 windows");
}

#[test]
fn reversed_windows_invert_poses_and_mirrored_conjugate() {
    let root = dataset("sampler-rev");
    let l = 3;
    let fwd = source(
        &root,
        SamplerConfig {
            seq_len: l,
            batch: 2,
            seed: 9,
            ..SamplerConfig::default()
        },
    );
    let rev = source(
        &root,
        SamplerConfig {
            seq_len: l,
            batch: 2,
            seed: 9,
            reverse_probability: 1.0,
            ..SamplerConfig::default()
        },
    );
    let mir = source(
        &root,
        SamplerConfig {
            seq_len: l,
            batch: 2,
            seed: 9,
            mirror_probability: 1.0,
            ..SamplerConfig::default()
        },
    );
    let (mut o1, mut o2, mut o3) = (None, None, None);
    let (a, b, m) = (
        fwd.batch_at(0, &mut o1),
        rev.batch_at(0, &mut o2),
        mir.batch_at(0, &mut o3),
    );
    assert_eq!(
        a.windows
            .iter()
            .map(|w| (w.sequence, w.start))
            .collect::<Vec<_>>(),
        b.windows
            .iter()
            .map(|w| (w.sequence, w.start))
            .collect::<Vec<_>>()
    );
    let n = 3 * (W * H) as usize;
    for item in 0..2 {
        assert!(b.windows[item].reversed && !a.windows[item].reversed);
        for i in 1..=l {
            // Reversed step i covers forward step l + 1 - i backwards.
            let f = &a.relative[item * l + (l - i)];
            assert!(close(&b.relative[item * l + i - 1], &f.inverse()));
            assert!(close(
                &m.relative[item * l + i - 1],
                &mirror_pose(&a.relative[item * l + i - 1])
            ));
        }
        for k in 0..=l {
            let fa = (item * (l + 1) + k) * n;
            let fb = (item * (l + 1) + (l - k)) * n;
            assert_eq!(a.images[fa..fa + n], b.images[fb..fb + n]);
            // Mirrored: pixel x of the mirror is pixel W-1-x of the original.
            let (y, x) = (2usize, 1usize);
            let w = W as usize;
            assert_eq!(m.images[fa + y * w + x], a.images[fa + y * w + (w - 1 - x)]);
        }
    }
    let t = &a.relative[0];
    assert!(close(&mirror_pose(&mirror_pose(t)), t));
    assert!((mirror_pose(t).r.determinant() - t.r.determinant()).abs() < 1e-12);
}

#[test]
fn worker_thread_yields_batch_at_from_any_start() {
    let root = dataset("sampler-thread");
    let cfg = SamplerConfig {
        seq_len: 2,
        batch: 3,
        seed: 4,
        jitter: 0.1,
        prefetch: 2,
        ..SamplerConfig::default()
    };
    let src = Arc::new(source(&root, cfg));
    let mut order = None;
    let expect: Vec<_> = (0..8).map(|i| src.batch_at(i, &mut order)).collect();
    let mut s = Sampler::spawn(src.clone(), 0);
    for e in expect.iter().take(4) {
        let b = s.next_batch().unwrap();
        assert_eq!(b.index, e.index);
        assert_eq!(b.images, e.images);
    }
    assert_eq!(s.position(), 4);
    drop(s);
    // A resumed run continues exactly where the first stopped.
    let mut resumed = Sampler::spawn(src, 4);
    for e in expect.iter().skip(4) {
        let b = resumed.next_batch().unwrap();
        assert_eq!(
            (b.index, &b.images, &b.windows),
            (e.index, &e.images, &e.windows)
        );
    }
}

#[test]
fn bad_sampler_settings_are_errors() {
    let root = dataset("sampler-bad");
    let e = WindowSource::load(
        &root,
        &["00".into()],
        Camera::LeftColour,
        W,
        H,
        &CachePolicy::Off,
        SamplerConfig {
            seq_len: 12,
            ..SamplerConfig::default()
        },
    );
    assert!(format!("{:#}", e.err().unwrap()).contains("13 frames"));
    let e = WindowSource::load(
        &root,
        &["00".into()],
        Camera::LeftColour,
        W,
        H,
        &CachePolicy::Off,
        SamplerConfig {
            batch: 0,
            ..SamplerConfig::default()
        },
    );
    assert!(e.is_err());
    let e = WindowSource::load(
        &root,
        &["05".into()],
        Camera::LeftColour,
        W,
        H,
        &CachePolicy::Off,
        SamplerConfig::default(),
    );
    assert!(format!("{:#}", e.err().unwrap()).contains("sequences/05"));
}

/// 80 straight steps, then 10 turning 3 degrees a step: 87 windows of 4
/// steps, 10 of them touching the corner.
fn turning_source(turn_balance: f64) -> anyhow::Result<WindowSource> {
    let step = |yaw_deg: f64| {
        uvo::lie::se3::exp(&nalgebra::Vector6::new(
            0.0,
            0.0,
            1.0,
            0.0,
            yaw_deg.to_radians(),
            0.0,
        ))
    };
    let mut poses = vec![Pose::identity()];
    for k in 0..90 {
        let next = *poses.last().unwrap() * step(if k < 80 { 0.0 } else { 3.0 });
        poses.push(next);
    }
    let frames = uvo::data::cache::FrameStack {
        width: 2,
        height: 2,
        frames: poses.len(),
        rgb: vec![0; 12 * poses.len()],
    };
    WindowSource::from_sequences(
        vec![uvo::data::sampler::TrainSequence {
            name: "corner".into(),
            frames,
            poses,
        }],
        SamplerConfig {
            seq_len: 4,
            batch: 1,
            seed: 3,
            turn_balance,
            ..SamplerConfig::default()
        },
    )
}

#[test]
fn turn_balanced_draws_bring_up_the_rare_corner_and_stay_deterministic() {
    let uniform = turning_source(0.0).unwrap();
    let balanced = turning_source(1.0).unwrap();
    let touching_corner = |s: &WindowSource, order: &[u32]| {
        order
            .iter()
            .filter(|&&w| s.windows[w as usize].1 >= 77)
            .count() as f64
            / order.len() as f64
    };
    assert_eq!(uniform.windows.len(), 87);
    let uniform_share = touching_corner(&uniform, &uniform.epoch_order(0));
    assert!(
        (uniform_share - 10.0 / 87.0).abs() < 1e-12,
        "{uniform_share}"
    );
    // The corner's windows turn 0.75, 1.5, 2.25 and 3 deg a step: with the
    // straight ones four occupied bins, each drawn equally often at
    // exponent 1, so about three quarters of the draws touch the corner.
    assert!((balanced.turn_rates[77] - 0.75).abs() < 1e-9);
    let orders: Vec<u32> = (0..20).flat_map(|e| balanced.epoch_order(e)).collect();
    let share = touching_corner(&balanced, &orders);
    assert!(
        share > 0.65 && share < 0.85,
        "balanced corner share {share}"
    );
    let again = turning_source(1.0).unwrap();
    assert_eq!(balanced.epoch_order(4), again.epoch_order(4));
    assert_ne!(balanced.epoch_order(4), balanced.epoch_order(5));
    let (mut o1, mut o2) = (None, None);
    assert_eq!(
        balanced.batch_at(7, &mut o1).windows,
        again.batch_at(7, &mut o2).windows
    );
}

#[test]
fn a_turn_balance_below_zero_or_not_a_number_is_refused() {
    for bad in [-0.5, f64::NAN] {
        let err = turning_source(bad).err().map(|e| e.to_string());
        assert!(
            err.as_deref().is_some_and(|e| e.contains("turn balance")),
            "turn balance {bad}: {err:?}"
        );
    }
}
