//! Every kind of bad input gives a clear error naming the file and the line,
//! and nothing is written.

use crate::eval_common;
use eval_common::{cov_line, diag_cov, scratch, SIGMA};
use std::path::{Path, PathBuf};
use std::process::Command;
use uvo::eval::ate::Alignment;
use uvo::eval::run::{run_eval, EvalOptions};

const ID: &str = "1 0 0 0 0 1 0 0 0 0 1 0";

fn line_at(z: f64) -> String {
    format!("1 0 0 0 0 1 0 0 0 0 1 {z}")
}

fn good_lines(n: usize) -> Vec<String> {
    (0..n).map(|i| line_at(i as f64)).collect()
}

fn write(dir: &Path, name: &str, lines: &[String]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    p
}

fn options(dir: &Path, gt: PathBuf, est: PathBuf, cov: Option<PathBuf>) -> EvalOptions {
    EvalOptions {
        gt,
        est,
        cov,
        alignment: Alignment::Se3,
        fixed_interval_from: None,
        plots: Some(dir.join("plots")),
        report: Some(dir.join("report.md")),
        ellipse_every: 10,
        independent_windows: false,
    }
}

/// Runs the evaluation, expects an error containing every `needle`, and checks
/// that no plot or report was written.
fn expect_error(dir: &Path, opts: EvalOptions, needles: &[&str]) {
    let err = match run_eval(&opts) {
        Ok(_) => panic!("expected an error containing {needles:?}"),
        Err(e) => format!("{e:#}"),
    };
    for n in needles {
        assert!(err.contains(n), "error {err:?} lacks {n:?}");
    }
    assert!(
        !dir.join("plots").exists(),
        "plots written despite the error"
    );
    assert!(
        !dir.join("report.md").exists(),
        "report written despite the error"
    );
}

#[test]
fn pose_counts_that_differ_name_the_shorter_file_and_line() {
    let d = scratch("counts");
    let gt = write(&d, "gt.txt", &good_lines(30));
    let est = write(&d, "est.txt", &good_lines(27));
    let est_name = est.display().to_string();
    expect_error(
        &d,
        options(&d, gt, est, None),
        &[&format!("{est_name}:28"), "pose counts differ", "gt.txt"],
    );
}

#[test]
fn an_empty_file_is_refused() {
    let d = scratch("empty");
    let gt = write(&d, "gt.txt", &good_lines(30));
    let est = d.join("est.txt");
    std::fs::write(&est, "\n\n").unwrap();
    expect_error(
        &d,
        options(&d, gt, est, None),
        &["est.txt", "empty pose file"],
    );
}

#[test]
fn a_malformed_line_names_file_line_and_field() {
    let d = scratch("malformed");
    let mut lines = good_lines(30);
    lines[6] = "1 0 0 0 0 1 0 x 0 0 1 6".into();
    let gt = write(&d, "gt.txt", &lines);
    let est = write(&d, "est.txt", &good_lines(30));
    expect_error(
        &d,
        options(&d, gt, est, None),
        &["gt.txt:7", "field 8", "not a number"],
    );

    let d = scratch("short-line");
    let mut lines = good_lines(30);
    lines[3] = "1 0 0 0 0 1 0 0 0 0 1".into();
    let gt = write(&d, "gt.txt", &good_lines(30));
    let est = write(&d, "est.txt", &lines);
    expect_error(
        &d,
        options(&d, gt, est, None),
        &["est.txt:4", "expected 12 numbers"],
    );
}

#[test]
fn nan_is_refused() {
    let d = scratch("nan");
    let mut lines = good_lines(30);
    lines[11] = "1 0 0 NaN 0 1 0 0 0 0 1 11".into();
    let gt = write(&d, "gt.txt", &good_lines(30));
    let est = write(&d, "est.txt", &lines);
    expect_error(
        &d,
        options(&d, gt, est, None),
        &["est.txt:12", "field 4", "not finite"],
    );
}

#[test]
fn a_position_beyond_ten_thousand_km_is_refused() {
    let d = scratch("far");
    let mut lines = good_lines(30);
    // Once: inf metrics with --json, and plots whose axis ticks never end.
    lines[7] = "1 0 0 1e200 0 1 0 0 0 0 1 7".into();
    let gt = write(&d, "gt.txt", &good_lines(30));
    let est = write(&d, "est.txt", &lines);
    expect_error(
        &d,
        options(&d, gt, est, None),
        &["est.txt:8", "field 4", "beyond 1e7 m"],
    );
    // 1e308 on z, the last field.
    lines[7] = "1 0 0 0 0 1 0 0 0 0 1 1e308".into();
    let est = write(&d, "est.txt", &lines);
    let gt = d.join("gt.txt");
    expect_error(&d, options(&d, gt, est, None), &["est.txt:8", "field 12"]);
}

#[test]
fn a_rotation_far_from_orthonormal_is_refused() {
    let d = scratch("rotation");
    let mut lines = good_lines(30);
    lines[1] = "1.1 0 0 0 0 1 0 0 0 0 1 1".into();
    let gt = write(&d, "gt.txt", &lines);
    let est = write(&d, "est.txt", &good_lines(30));
    expect_error(
        &d,
        options(&d, gt, est, None),
        &["gt.txt:2", "not a rotation"],
    );
}

#[test]
fn missing_files_and_mixed_file_folder_pairs_are_refused() {
    let d = scratch("missing");
    let gt = write(&d, "gt.txt", &good_lines(30));
    expect_error(
        &d,
        options(&d, gt.clone(), d.join("nope.txt"), None),
        &["nope.txt", "no such file"],
    );
    let sub = d.join("folder");
    std::fs::create_dir_all(&sub).unwrap();
    expect_error(
        &d,
        options(&d, gt.clone(), sub.clone(), None),
        &["estimate is a folder"],
    );
    // A folder pair where the estimate lacks a sequence.
    let gts = d.join("gts");
    std::fs::create_dir_all(&gts).unwrap();
    write(&gts, "00.txt", &good_lines(30));
    expect_error(&d, options(&d, gts, sub, None), &["00.txt", "no estimate"]);
}

#[test]
fn bad_covariance_files_are_refused_with_file_and_line() {
    let d = scratch("cov");
    let gt = write(&d, "gt.txt", &good_lines(30));
    let est = write(&d, "est.txt", &good_lines(30));
    let good = cov_line(&diag_cov(&SIGMA));

    // One line short: 29 steps need 29 lines.
    let cov = write(&d, "cov.txt", &vec![good.clone(); 28]);
    expect_error(
        &d,
        options(&d, gt.clone(), est.clone(), Some(cov)),
        &["cov.txt:29", "28 covariances", "29 steps"],
    );

    let mut lines = vec![good.clone(); 29];
    lines[4] = "1 2 3".into();
    let cov = write(&d, "cov.txt", &lines);
    expect_error(
        &d,
        options(&d, gt.clone(), est.clone(), Some(cov)),
        &["cov.txt:5", "expected 6 numbers (diagonal) or 21"],
    );

    let mut lines = vec![good.clone(); 29];
    lines[9] = "1e-4 1e-4 -1e-4 1e-6 1e-6 1e-6".into();
    let cov = write(&d, "cov.txt", &lines);
    expect_error(
        &d,
        options(&d, gt.clone(), est.clone(), Some(cov)),
        &["cov.txt:10", "not positive definite"],
    );

    let mut lines = vec![good.clone(); 29];
    lines[2] = "1e-4 nan 1e-4 1e-6 1e-6 1e-6".into();
    let cov = write(&d, "cov.txt", &lines);
    expect_error(
        &d,
        options(&d, gt.clone(), est.clone(), Some(cov)),
        &["cov.txt:3", "not finite"],
    );

    // A global covariance file beside the estimate is checked too.
    let cov = write(&d, "cov.txt", &vec![good.clone(); 29]);
    write(&d, "est_global_cov.txt", &vec![good; 12]);
    expect_error(
        &d,
        options(&d, gt, est, Some(cov)),
        &["est_global_cov.txt:13", "12 global covariances"],
    );
}

#[test]
fn the_binary_exits_1_with_a_message_and_writes_nothing() {
    let d = scratch("binary");
    let gt = write(
        &d,
        "gt.txt",
        &[ID.to_string(), "1 0 0 0 0 1 0 0 0 0 1 1e999".to_string()],
    );
    let est = write(&d, "est.txt", &good_lines(2));
    let out = Command::new(env!("CARGO_BIN_EXE_uvo"))
        .args(["eval", "--json", "--gt"])
        .arg(&gt)
        .arg("--est")
        .arg(&est)
        .arg("--report")
        .arg(d.join("report.md"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.starts_with("uvo: error: "), "{stderr}");
    assert!(stderr.contains("gt.txt:2"), "{stderr}");
    assert!(out.stdout.is_empty());
    assert!(!d.join("report.md").exists());
    assert!(!d.join("report_figures").exists());
}
