//! `uvo eval` compounds windows with the step errors' lag correlations that
//! the covariances' writer recorded in its manifest (`uvo infer` with a
//! recalibration fitted with `--lags`): errors that last over steps are then
//! held by 5-step windows as single steps are, and are not without them.

use crate::eval_common::{car_steps, scratch};
use nalgebra::{Matrix6, Vector6};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::path::Path;
use uvo::eval::ate::Alignment;
use uvo::eval::run::{run_eval, EvalOptions};
use uvo::lie::covariance_file::format_covariances;
use uvo::lie::pose_file::{chain, format_poses};
use uvo::lie::se3;

const SIGMA: [f64; 6] = [0.02, 0.01, 0.05, 1e-3, 2e-3, 1e-3];
const A: f64 = 0.9;

/// Writes `NAME.txt` (ground truth in `gt/`, estimate and step covariances
/// in `est/`) with AR(1) step errors of correlation `A`, and lists the
/// estimate's files in the manifest with `detail`.
fn write_sequence(dir: &Path, name: &str, seed: u64, detail: serde_json::Value) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let steps = car_steps(3000);
    let mut z = Vector6::from_fn(|_, _| StandardNormal.sample(&mut rng));
    let noisy: Vec<_> = steps
        .iter()
        .map(|s| {
            let fresh: Vector6<f64> = Vector6::from_fn(|_, _| StandardNormal.sample(&mut rng));
            z = z * A + fresh * (1.0 - A * A).sqrt();
            se3::exp(&Vector6::from_fn(|a, _| z[a] * SIGMA[a])) * *s
        })
        .collect();
    let cov = Matrix6::from_diagonal(&Vector6::from_fn(|a, _| SIGMA[a] * SIGMA[a]));
    std::fs::create_dir_all(dir.join("gt")).unwrap();
    std::fs::create_dir_all(dir.join("est")).unwrap();
    std::fs::write(
        dir.join(format!("gt/{name}.txt")),
        format_poses(&chain(&steps)),
    )
    .unwrap();
    let est = dir.join(format!("est/{name}.txt"));
    let covs = dir.join(format!("est/{name}_cov.txt"));
    std::fs::write(&est, format_poses(&chain(&noisy))).unwrap();
    std::fs::write(&covs, format_covariances(&vec![cov; steps.len()])).unwrap();
    uvo::output_manifest::finish_group(
        &dir.join("est"),
        "uvo infer",
        name,
        &[est.as_path(), covs.as_path()],
        detail,
    )
    .unwrap();
}

fn options(dir: &Path, independent_windows: bool) -> EvalOptions {
    EvalOptions {
        gt: dir.join("gt"),
        est: dir.join("est"),
        cov: Some(dir.join("est")),
        alignment: Alignment::None,
        fixed_interval_from: None,
        plots: None,
        report: None,
        ellipse_every: 100,
        independent_windows,
    }
}

fn lags() -> Vec<[f64; 6]> {
    (1..5).map(|d| [A.powi(d); 6]).collect()
}

#[test]
fn recorded_lags_make_windows_hold_correlated_errors() {
    let dir = scratch("lag-correlation");
    let detail = serde_json::json!({ "lag_correlation": lags() });
    write_sequence(&dir, "00", 1, detail.clone());
    write_sequence(&dir, "01", 2, detail);
    let with = run_eval(&options(&dir, false)).unwrap().evaluation.figures;
    assert_eq!(with.window_lag_correlation, lags());
    let without = run_eval(&options(&dir, true)).unwrap().evaluation.figures;
    assert!(without.window_lag_correlation.is_empty());
    let (with, without) = (with.consistency.unwrap(), without.consistency.unwrap());
    assert_eq!(with.len(), 5);
    for (w, i) in with.iter().zip(&without).skip(1) {
        assert!(
            (w.nees_6d.mean - 6.0).abs() < 0.8,
            "window {} with the recorded lags: NEES {}",
            w.window,
            w.nees_6d.mean
        );
        assert!(
            i.nees_6d.mean > w.nees_6d.mean + 2.0,
            "window {}: {} as independent",
            i.window,
            i.nees_6d.mean
        );
    }
}

#[test]
fn bad_or_mixed_lags_are_refused_naming_the_manifest_or_the_files() {
    let dir = scratch("lag-correlation-bad");
    write_sequence(
        &dir,
        "00",
        3,
        serde_json::json!({ "lag_correlation": [[1.5, 0, 0, 0, 0, 0]] }),
    );
    let e = format!("{:#}", run_eval(&options(&dir, false)).err().unwrap());
    assert!(
        e.contains("manifest.json") && e.contains("lag 1") && e.contains("axis 0"),
        "{e}"
    );
    let e = format!("{:#}", {
        write_sequence(
            &dir,
            "00",
            3,
            serde_json::json!({ "lag_correlation": "high" }),
        );
        run_eval(&options(&dir, false)).err().unwrap()
    });
    assert!(
        e.contains("manifest.json") && e.contains("00_cov.txt"),
        "{e}"
    );
    write_sequence(
        &dir,
        "00",
        3,
        serde_json::json!({ "lag_correlation": lags() }),
    );
    write_sequence(&dir, "01", 4, serde_json::json!({}));
    let e = format!("{:#}", run_eval(&options(&dir, false)).err().unwrap());
    assert!(
        e.contains("00.txt") && e.contains("01.txt") && e.contains("different lag correlations"),
        "{e}"
    );
    // Scored apart, or as independent, they are accepted.
    assert!(run_eval(&options(&dir, true)).is_ok());
}
