//! What a validation line of `metrics.jsonl` holds beyond the KITTI metric:
//! the per-axis correlation of predicted and true steps, which says whether
//! the network follows the motion on an axis at all (a model stuck at the
//! mean forward step has about 0 on rho_z).

use crate::train_support;
use train_support::{micro_world, temp_dir};
use uvo::gpu::Gpu;
use uvo::train::validation::correlation;
use uvo::train::{train, TrainOptions};

#[test]
fn correlation_is_pearsons() {
    let a = [1.0, 2.0, 3.0, 4.0];
    assert!((correlation(&a, &[2.0, 4.0, 6.0, 8.0]).unwrap() - 1.0).abs() < 1e-12);
    assert!((correlation(&a, &[4.0, 3.0, 2.0, 1.0]).unwrap() + 1.0).abs() < 1e-12);
    // Centred, orthogonal deviations: no correlation.
    assert!(correlation(&a, &[1.0, -1.0, -1.0, 1.0]).unwrap().abs() < 1e-12);
    // By hand: a = (1, 2, 4), b = (1, 3, 2): means 7/3 and 2,
    // da = (-4/3, -1/3, 5/3), db = (-1, 1, 0): sum da db = 1,
    // sum da^2 = 14/3, sum db^2 = 2.
    let r = correlation(&[1.0, 2.0, 4.0], &[1.0, 3.0, 2.0]).unwrap();
    assert!(
        (r - 1.0 / (14.0f64 / 3.0 * 2.0).sqrt()).abs() < 1e-12,
        "{r}"
    );
    assert_eq!(correlation(&a, &[5.0; 4]), None);
    assert_eq!(correlation(&[1.0], &[2.0]), None);
}

#[test]
fn validation_lines_carry_the_step_correlation_and_gain_per_axis() {
    let root = temp_dir("train-validation");
    let data = root.join("data");
    micro_world(&data, 2, 14, 11);
    let mut o = TrainOptions::new(
        &data,
        vec!["00".into()],
        vec!["01".into()],
        root.join("run"),
    );
    o.preset = "micro".into();
    o.steps = Some(2);
    o.batch = 1;
    o.seq_len = 4;
    o.window = 2;
    o.validate_every = 1;
    train(&Gpu::shared().unwrap(), &o).unwrap();
    let log = std::fs::read_to_string(root.join("run/metrics.jsonl")).unwrap();
    let validations: Vec<serde_json::Value> = log
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v.get("validation").is_some())
        .collect();
    assert_eq!(validations.len(), 2, "{log}");
    for v in validations {
        let axes = v["validation"]["step_correlation"]
            .as_array()
            .unwrap()
            .clone();
        assert_eq!(axes.len(), 6, "{v}");
        // The true steps of a driving sequence vary on every axis and an
        // untrained network's outputs vary with its input: each axis has a
        // figure, and it is a correlation.
        for r in axes {
            let r = r
                .as_f64()
                .unwrap_or_else(|| panic!("no correlation in {v}"));
            assert!((-1.0..=1.0).contains(&r), "{r}");
        }
        // The gain of every axis is there too, and finite.
        let gains = v["validation"]["step_gain"].as_array().unwrap().clone();
        assert_eq!(gains.len(), 6, "{v}");
        for g in gains {
            let g = g.as_f64().unwrap_or_else(|| panic!("no gain in {v}"));
            assert!(g.is_finite(), "{g}");
        }
    }
    let _ = std::fs::remove_dir_all(&root);
}
