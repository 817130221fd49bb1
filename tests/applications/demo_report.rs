//! `uvo demo` end to end on a micro world: the report shows the calibration
//! at a glance (coverage, NEES and NLL beside a constant covariance fitted
//! on the training sequences) and, with a model given, the training speed
//! and the bundled model's committed learning curve instead of a
//! from-scratch loss that shows nothing; with `--from-scratch`, the run that
//! made the evaluated model.

use std::path::{Path, PathBuf};
use std::process::Command;
use uvo::train::demo::{run_demo, DemoOptions};

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("uvo-demo-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn micro_options(out: &Path, model: &Path) -> DemoOptions {
    let mut o = DemoOptions::new(out, 7);
    o.model = model.to_path_buf();
    o.preset = "micro".into();
    o.train_sequences = 1;
    o.test_sequences = 1;
    o.frames = 150;
    o.test_frames = 150;
    o.train_seconds = 3.0;
    o
}

fn summary(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn the_demo_reports_calibration_against_a_constant_covariance_and_training_speed() {
    let dir = temp("given-model");
    let model = dir.join("micro.safetensors");
    let init = Command::new(env!("CARGO_BIN_EXE_uvo"))
        .args(["init", "--preset", "micro", "--out"])
        .arg(&model)
        .output()
        .unwrap();
    assert!(init.status.success(), "{init:?}");

    let done = run_demo(&micro_options(&dir.join("demo"), &model)).unwrap();
    let md = std::fs::read_to_string(&done.report).unwrap();
    for heading in [
        "## Uncertainty on the held-out steps",
        "NLL, constant covariance",
        "## Training on this machine",
    ] {
        assert!(md.contains(heading), "the report lacks {heading:?}:\n{md}");
    }
    assert!(!md.contains("## Training here"), "{md}");
    let s = summary(&done.summary);
    assert_eq!(s["bundled"], true);
    let windows = s["consistency"].as_array().unwrap();
    let constant = s["constant_covariance"]["consistency"].as_array().unwrap();
    assert_eq!(windows.len(), 5, "windows 1..5");
    assert_eq!(constant.len(), 5);
    for (k, (w, c)) in windows.iter().zip(constant).enumerate() {
        assert_eq!(w["window"], k + 1);
        assert_eq!(c["window"], k + 1);
        assert!(w["gaussian_nll"].as_f64().unwrap().is_finite(), "{w}");
        assert!(c["gaussian_nll"].as_f64().unwrap().is_finite(), "{c}");
        assert_eq!(w["steps"], c["steps"], "both scored on the same errors");
    }
    let variances = s["constant_covariance"]["variances"].as_array().unwrap();
    assert_eq!(variances.len(), 6);
    assert!(variances.iter().all(|v| v.as_f64().unwrap() > 0.0));
    assert_eq!(
        s["constant_covariance"]["fitted_on"],
        serde_json::json!(["00"])
    );
    assert_eq!(s["training_speed"]["batch"], 8);
    assert!(s["training_speed"]["frame_pairs_per_s"].as_f64().unwrap() > 0.0);
    // Run from the repository's root, the bundled model's committed runs give its learning curve.
    if Path::new("models/uvo-small-run/metrics.jsonl").is_file() {
        assert!(
            md.contains("figures/bundled-model-learning.png")
                && dir
                    .join("demo/figures/bundled-model-learning.png")
                    .is_file(),
            "{md}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn from_scratch_the_demo_reports_the_run_that_made_its_model() {
    let dir = temp("from-scratch");
    let mut o = micro_options(&dir.join("demo"), &dir.join("absent.safetensors"));
    o.from_scratch = true;
    let done = run_demo(&o).unwrap();
    let md = std::fs::read_to_string(&done.report).unwrap();
    assert!(md.contains("## Training here"), "{md}");
    assert!(md.contains("## Uncertainty on the held-out steps"), "{md}");
    assert!(md.contains("the ones this model was trained on"), "{md}");
    assert!(!md.contains("## Training on this machine"), "{md}");
    let s = summary(&done.summary);
    assert_eq!(s["bundled"], false);
    assert_eq!(s["training_speed"]["batch"], 2);
    let _ = std::fs::remove_dir_all(&dir);
}
