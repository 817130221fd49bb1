//! `uvo recalibrate` fits the per-axis sigma scale on held-out sequences so
//! that each axis's mean z^2 there is 1, stores it in the model, and every
//! reader applies it unless told not to: `uvo infer` (and
//! `--no-recalibration`), the streaming `Odometry`.

use crate::train_support;
use std::path::Path;
use train_support::{micro_world, temp_dir};
use uvo::data::kitti::{Camera, KittiSequence};
use uvo::data::sequences::sequence_frames;
use uvo::eval::calibration::step_residuals;
use uvo::eval::covariance_file::read_covariances;
use uvo::gpu::Gpu;
use uvo::infer::{Odometry, Predictor};
use uvo::lie::pose_file::read_poses;
use uvo::model::{Checkpoint, NetworkConfig, Parameters};

fn uvo(args: &[&str]) -> (i32, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_uvo"))
        .args(args)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

#[test]
fn the_fitted_scale_makes_mean_z2_one_and_every_reader_applies_it() {
    let root = temp_dir("recalibrate");
    let data = root.join("data");
    micro_world(&data, 3, 30, 4);
    let model = root.join("model.safetensors");
    Checkpoint::new(Parameters::init(&NetworkConfig::micro(), 8).unwrap())
        .save(&model)
        .unwrap();
    let recal = root.join("recalibrated.safetensors");
    let (code, out, err) = uvo(&[
        "recalibrate",
        "--checkpoint",
        &s(&model),
        "--data",
        &s(&data),
        "--sequences",
        "00,01",
        "--out",
        &s(&recal),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("mean z^2") && out.contains("NEES"), "{out}");
    let ck = Checkpoint::load(&recal).unwrap();
    let r = ck
        .recalibration
        .clone()
        .expect("the recalibration is in the model");
    assert_eq!(r.steps, 2 * 29);
    assert!(ck.optimizer.is_none());

    // On the fitting sequences every axis's mean z^2 is now 1.
    let gpu = Gpu::shared().unwrap();
    let cfg = &ck.params.config;
    let mut predictor = Predictor::new(&gpu, cfg, 8, None, 0).unwrap();
    predictor.set_parameters(&ck.params).unwrap();
    predictor.set_recalibration(ck.recalibration.clone());
    let mut z2 = [0.0f64; 6];
    let mut n = 0.0;
    for name in ["00", "01"] {
        let seq = KittiSequence::open(&data, name, Camera::LeftColour).unwrap();
        let p = predictor
            .predict(&sequence_frames(&seq, cfg).unwrap())
            .unwrap();
        let e = step_residuals(seq.poses_required().unwrap(), &p.global_poses());
        for (ei, c) in e.iter().zip(p.step_covariances()) {
            for a in 0..6 {
                z2[a] += ei[a] * ei[a] / c[(a, a)];
            }
            n += 1.0;
        }
    }
    for (a, z) in z2.iter().enumerate() {
        assert!((z / n - 1.0).abs() < 1e-3, "axis {a}: mean z^2 {}", z / n);
    }

    // uvo infer applies it on a held-out sequence, --no-recalibration does not.
    let with = root.join("with");
    let without = root.join("without");
    for (dir, extra) in [(&with, None), (&without, Some("--no-recalibration"))] {
        let mut args = vec![
            "infer".to_string(),
            "--checkpoint".into(),
            s(&recal),
            "--data".into(),
            s(&data),
            "--sequences".into(),
            "02".into(),
            "--out".into(),
            s(dir),
        ];
        args.extend(extra.map(String::from));
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, _, err) = uvo(&refs);
        assert_eq!(code, 0, "{err}");
    }
    let cw = read_covariances(&with.join("02_cov.txt"), true).unwrap();
    let co = read_covariances(&without.join("02_cov.txt"), true).unwrap();
    assert_eq!(cw.len(), co.len());
    for (a, b) in cw.iter().zip(&co) {
        for i in 0..6 {
            for j in 0..6 {
                let want = b[(i, j)] * r.sigma_scale[i] * r.sigma_scale[j];
                assert!(
                    (a[(i, j)] - want).abs() <= 1e-6 * want.abs().max(1e-30),
                    "({i},{j})"
                );
            }
        }
    }
    assert_eq!(
        read_poses(&with.join("02.txt")).unwrap(),
        read_poses(&without.join("02.txt")).unwrap(),
        "the poses are the network's either way"
    );

    // The streaming Odometry applies the model's recalibration, and can be told not to.
    let seq = KittiSequence::open(&data, "02", Camera::LeftColour).unwrap();
    let frames = sequence_frames(&seq, cfg).unwrap();
    let mut a = Odometry::new(&gpu, &ck).unwrap();
    let mut b = Odometry::new(&gpu, &ck).unwrap();
    b.set_recalibration(None);
    a.step(frames.frame(0)).unwrap();
    b.step(frames.frame(0)).unwrap();
    let sa = a.step(frames.frame(1)).unwrap().unwrap();
    let sb = b.step(frames.frame(1)).unwrap().unwrap();
    let want = r.apply(&sb.covariance);
    assert!((sa.covariance - want).abs().max() <= 1e-9 * want.abs().max());

    // The recalibrated model cannot overwrite its own input.
    let (code, _, err) = uvo(&[
        "recalibrate",
        "--checkpoint",
        &s(&recal),
        "--data",
        &s(&data),
        "--sequences",
        "00",
        "--out",
        &s(&recal),
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("--out"), "{err}");
}
