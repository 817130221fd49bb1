//! Streaming inference (one frame at a time, LSTM state carried on the GPU)
//! equals whole-sequence inference in chunks with padding; the files of
//! `uvo infer` have the documented shape.

use crate::train_support;
use train_support::{micro_world, temp_dir};
use uvo::data::kitti::{Camera, KittiSequence};
use uvo::data::sequences::sequence_frames;
use uvo::gpu::Gpu;
use uvo::infer::write::write_prediction;
use uvo::infer::{Odometry, Predictor};
use uvo::lie::se3;
use uvo::model::recalibration::Recalibration;
use uvo::model::{Checkpoint, NetworkConfig, Parameters};

#[test]
fn streaming_equals_batch_inference() {
    let gpu = Gpu::shared().unwrap();
    let root = temp_dir("infer-stream");
    let data = root.join("data");
    micro_world(&data, 1, 11, 9);
    let cfg = NetworkConfig::micro();
    let params = Parameters::init(&cfg, 21).unwrap();
    let seq = KittiSequence::open(&data, "00", Camera::LeftColour).unwrap();
    let frames = sequence_frames(&seq, &cfg).unwrap();

    // Chunks of 4 steps: 10 steps = 4 + 4 + 2 (padded).
    let mut batch = Predictor::new(&gpu, &cfg, 4, None, 0).unwrap();
    batch.set_parameters(&params).unwrap();
    let pred = batch.predict(&frames).unwrap();
    assert_eq!(pred.steps.len(), 10);

    let mut odo = Odometry::new(&gpu, &Checkpoint::new(params.clone())).unwrap();
    assert!(odo.step(frames.frame(0)).unwrap().is_none());
    let mut worst: f64 = 0.0;
    for k in 1..frames.frames {
        let s = odo
            .step(frames.frame(k))
            .unwrap()
            .expect("a step after the first frame");
        let b = &pred.steps[k - 1];
        let d = se3::log(&s.relative) - b.xi;
        worst = worst.max(d.abs().max());
        let dc = (s.covariance - b.covariance).abs().max() / b.covariance.abs().max();
        worst = worst.max(dc);
    }
    assert!(worst < 1e-4, "streaming and batch differ by {worst}");
    let global = pred.global_poses();
    let g = odo.global_pose();
    assert!((g.t - global[10].t).norm() < 1e-4 * (1.0 + global[10].t.norm()));
    let gc = pred.global_covariances();
    let dgc = (odo.global_covariance() - gc[10]).abs().max() / gc[10].abs().max();
    assert!(dgc < 1e-4, "global covariance differs by {dgc}");
    // With a recalibration whose errors last (lag correlations), both
    // compound the global covariance with them, the same way, and wider.
    let lagged = Recalibration {
        sigma_scale: [1.0; 6],
        steps: 10,
        fitted_on: "test".into(),
        lag_correlation: vec![[0.8; 6], [0.5; 6]],
    };
    batch.set_recalibration(Some(lagged.clone()));
    let lagged_pred = batch.predict(&frames).unwrap();
    let lagged_gc = lagged_pred.global_covariances();
    let mut lagged_odo = Odometry::new(
        &gpu,
        &Checkpoint {
            params: params.clone(),
            optimizer: None,
            recalibration: Some(lagged),
        },
    )
    .unwrap();
    for k in 0..frames.frames {
        lagged_odo.step(frames.frame(k)).unwrap();
    }
    let d =
        (lagged_odo.global_covariance() - lagged_gc[10]).abs().max() / lagged_gc[10].abs().max();
    assert!(d < 1e-4, "lagged global covariance differs by {d}");
    assert!(
        lagged_gc[10].trace() > 1.5 * gc[10].trace(),
        "lags {} against independent {}",
        lagged_gc[10].trace(),
        gc[10].trace()
    );
    batch.set_recalibration(None);
    // The state really carries: with restarts every 2 steps the third step differs.
    let mut restarted = Predictor::new(&gpu, &cfg, 4, Some(2), 0).unwrap();
    restarted.set_parameters(&params).unwrap();
    let r = restarted.predict(&frames).unwrap();
    assert!((r.steps[0].xi - pred.steps[0].xi).abs().max() < 1e-5);
    assert!(
        (r.steps[2].xi - pred.steps[2].xi).abs().max() > 1e-7,
        "restarting the LSTM changed nothing"
    );
    // A reset odometry starts over.
    odo.reset().unwrap();
    assert!(odo.step(frames.frame(0)).unwrap().is_none());
    let s = odo.step(frames.frame(1)).unwrap().unwrap();
    assert!((se3::log(&s.relative) - pred.steps[0].xi).abs().max() < 1e-4);
    assert!(odo
        .step(&[0u8; 5])
        .unwrap_err()
        .to_string()
        .contains("bytes"));

    // The files: N poses, N-1 step covariances, N global covariances.
    let out = root.join("out");
    write_prediction(&out, "00", &pred, &serde_json::json!({})).unwrap();
    let count = |f: &str, fields: usize| {
        let text = std::fs::read_to_string(out.join(f)).unwrap();
        assert!(
            text.lines().all(|l| l.split_whitespace().count() == fields),
            "{f}"
        );
        text.lines().count()
    };
    assert_eq!(count("00.txt", 12), 11);
    assert_eq!(count("00_cov.txt", 21), 10);
    assert_eq!(count("00_global_cov.txt", 21), 11);

    // MC dropout needs a config with dropout.
    assert!(Predictor::new(&gpu, &cfg, 4, None, 3)
        .err()
        .unwrap()
        .to_string()
        .contains("dropout"));
}

#[test]
fn streaming_and_batch_inference_fold_batch_norm_and_target_statistics() {
    let gpu = Gpu::shared().unwrap();
    let root = temp_dir("infer-stream-recipe");
    let data = root.join("data");
    micro_world(&data, 1, 6, 4);
    let cfg = NetworkConfig {
        batch_norm: true,
        standardised_targets: true,
        ..NetworkConfig::micro()
    };
    let mut params = Parameters::init(&cfg, 22).unwrap();
    // Statistics away from identity, so that folding them matters.
    for (name, t) in params.buffer_names.iter().zip(params.buffers.iter_mut()) {
        let spread = name.ends_with("_var") || name.ends_with("_std");
        t.data.iter_mut().enumerate().for_each(|(i, v)| {
            *v = if spread {
                0.5 + 0.1 * (i % 7) as f32
            } else {
                0.05 * (i % 5) as f32 - 0.1
            }
        });
    }
    let seq = KittiSequence::open(&data, "00", Camera::LeftColour).unwrap();
    let frames = sequence_frames(&seq, &cfg).unwrap();
    let mut batch = Predictor::new(&gpu, &cfg, 3, None, 0).unwrap();
    batch.set_parameters(&params).unwrap();
    let pred = batch.predict(&frames).unwrap();

    // The first step against the f64 reference with unfolded inference batch norm.
    let plane = 3 * cfg.image_width * cfg.image_height;
    let mut images = vec![0f32; 2 * plane];
    uvo::data::frames::normalise_into(frames.frame(0), &mut images[..plane]);
    uvo::data::frames::normalise_into(frames.frame(1), &mut images[plane..]);
    let img64: Vec<f64> = images.iter().map(|&v| v as f64).collect();
    let want = uvo::reference::network::forward_inference(&params, &img64, 1, 1);
    let got = &pred.steps[0].xi;
    for k in 0..6 {
        assert!(
            (got[k] - want[k]).abs() < 1e-4 * (1.0 + want[k].abs()),
            "xi[{k}]: {} vs reference {}",
            got[k],
            want[k]
        );
    }

    let mut odo = Odometry::new(&gpu, &Checkpoint::new(params)).unwrap();
    assert!(odo.step(frames.frame(0)).unwrap().is_none());
    for k in 1..frames.frames {
        let s = odo.step(frames.frame(k)).unwrap().unwrap();
        let d = (se3::log(&s.relative) - pred.steps[k - 1].xi).abs().max();
        assert!(d < 1e-4, "step {k}: streaming and batch differ by {d}");
    }
}
