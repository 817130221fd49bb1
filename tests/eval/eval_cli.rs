//! `uvo eval` end to end: the JSON object on the KITTI 00 files in tests/data, folder
//! pairs with pooled and per-sequence means, and a full report with
//! covariances, plots and a fixed interval.

use crate::eval_common;
use eval_common::{cov_line, diag_cov, kitti00, noisy_trajectory, scratch, SIGMA};
use serde_json::Value;
use std::path::Path;
use std::process::Command;
use uvo::lie::pose_file::{format_poses, read_poses};

fn uvo(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_uvo"))
        .args(args)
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
fn json_on_kitti_00_has_the_documented_shape_and_figures() {
    let (code, out, err) = uvo(&[
        "eval",
        "--json",
        "--align",
        "sim3",
        "--gt",
        &s(&kitti00("00_gt.txt")),
        "--est",
        &s(&kitti00("00_orbslam2_stereo.txt")),
    ]);
    assert_eq!(code, 0, "{err}");
    // Exactly one JSON object on stdout.
    assert_eq!(out.trim().lines().count(), 1);
    let v: Value = serde_json::from_str(out.trim()).unwrap();
    let seq = &v["sequences"][0];
    assert_eq!(seq["name"], "00_gt");
    assert_eq!(seq["frames"], 4541);
    let segments = seq["segments"].as_u64().unwrap();
    assert!(segments > 3000);
    assert_eq!(format!("{:.2}", seq["t_rel_pct"].as_f64().unwrap()), "0.70");
    assert_eq!(
        format!("{:.2}", seq["r_deg_per_100m"].as_f64().unwrap()),
        "0.25"
    );
    for key in [
        "ate_rmse_m",
        "rpe_trans_m",
        "rpe_rot_deg",
        "rpe_trans_mean_m",
        "rpe_rot_mean_deg",
        "sim3_scale",
    ] {
        assert!(seq[key].as_f64().unwrap() > 0.0, "{key}");
    }
    assert_eq!(seq["ate_align"], "sim3");
    let per = seq["per_length"].as_array().unwrap();
    assert_eq!(per.len(), 8);
    assert_eq!(per[0]["length_m"].as_u64(), Some(100));
    assert_eq!(per[7]["length_m"].as_u64(), Some(800));
    assert_eq!(
        per.iter()
            .map(|l| l["segments"].as_u64().unwrap())
            .sum::<u64>(),
        segments
    );
    assert_eq!(v["pooled"]["segments"].as_u64(), Some(segments));
    assert_eq!(v["pooled"]["t_rel_pct"], seq["t_rel_pct"]);
    assert_eq!(
        v["mean_of_sequences"]["r_deg_per_100m"],
        seq["r_deg_per_100m"]
    );
    assert!(seq.get("calibration").is_none());
}

#[test]
fn folder_pairs_pool_segments_and_average_sequences() {
    let d = scratch("folders");
    let (gt_dir, est_dir) = (d.join("gt"), d.join("est"));
    std::fs::create_dir_all(&gt_dir).unwrap();
    std::fs::create_dir_all(&est_dir).unwrap();
    let gt = read_poses(&kitti00("00_gt.txt")).unwrap();
    let orb = read_poses(&kitti00("00_orbslam2_stereo.txt")).unwrap();
    let sptam = read_poses(&kitti00("00_sptam_stereo_first2000.txt")).unwrap();
    // Sequence "00" in full, sequence "01" = S-PTAM on the first 2000 frames.
    std::fs::write(gt_dir.join("00.txt"), format_poses(&gt)).unwrap();
    std::fs::write(est_dir.join("00.txt"), format_poses(&orb)).unwrap();
    std::fs::write(gt_dir.join("01.txt"), format_poses(&gt[..2000])).unwrap();
    std::fs::write(est_dir.join("01.txt"), format_poses(&sptam[..2000])).unwrap();
    let (code, out, err) = uvo(&["eval", "--json", "--gt", &s(&gt_dir), "--est", &s(&est_dir)]);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(out.trim()).unwrap();
    let seqs = v["sequences"].as_array().unwrap();
    assert_eq!(seqs.len(), 2);
    assert_eq!(seqs[0]["name"], "00");
    assert_eq!(seqs[1]["name"], "01");
    assert_eq!(seqs[1]["frames"], 2000);
    let n: Vec<f64> = seqs
        .iter()
        .map(|q| q["segments"].as_f64().unwrap())
        .collect();
    let t: Vec<f64> = seqs
        .iter()
        .map(|q| q["t_rel_pct"].as_f64().unwrap())
        .collect();
    let pooled = v["pooled"]["t_rel_pct"].as_f64().unwrap();
    assert_eq!(v["pooled"]["segments"].as_f64().unwrap(), n[0] + n[1]);
    assert!((pooled - (n[0] * t[0] + n[1] * t[1]) / (n[0] + n[1])).abs() < 1e-9);
    let mean = v["mean_of_sequences"]["t_rel_pct"].as_f64().unwrap();
    assert!((mean - 0.5 * (t[0] + t[1])).abs() < 1e-12);
    assert!(
        (pooled - mean).abs() > 1e-3,
        "the two means must differ here"
    );

    // The text table labels both.
    let (code, out, _) = uvo(&["eval", "--gt", &s(&gt_dir), "--est", &s(&est_dir)]);
    assert_eq!(code, 0);
    assert!(
        out.contains("pooled (benchmark)") && out.contains("mean of sequences"),
        "{out}"
    );
}

#[test]
fn a_report_with_covariances_plots_and_a_fixed_interval() {
    let d = scratch("report");
    let write_pair = |name: &str, seed: u64| {
        let n = noisy_trajectory(1500, &SIGMA, seed);
        std::fs::write(d.join(format!("{name}_gt.txt")), format_poses(&n.gt)).unwrap();
        std::fs::write(d.join(format!("{name}.txt")), format_poses(&n.est)).unwrap();
    };
    write_pair("val", 1);
    write_pair("test", 2);
    let cov: Vec<String> = (0..1500).map(|_| cov_line(&diag_cov(&SIGMA))).collect();
    std::fs::write(d.join("test_cov.txt"), cov.join("\n") + "\n").unwrap();
    let report = d.join("out/report.md");
    let (code, out, err) = uvo(&[
        "eval",
        "--gt",
        &s(&d.join("test_gt.txt")),
        "--est",
        &s(&d.join("test.txt")),
        "--cov",
        &s(&d.join("test_cov.txt")),
        "--fixed-interval-from",
        &s(&d.join("val.txt")),
        &s(&d.join("val_gt.txt")),
        "--report",
        &s(&report),
        "--ellipse-every",
        "150",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("uncertainty calibration"), "{out}");
    let md = std::fs::read_to_string(&report).unwrap();
    for needle in [
        "## Summary",
        "## Per segment length",
        "## Uncertainty calibration",
        "## Uncertainty consistency, all sequences",
        "1 fixed",
        "4th-order compounding",
        "![",
        "report_figures/trajectory_test_gt.png",
    ] {
        assert!(md.contains(needle), "report lacks {needle:?}");
    }
    for stem in [
        "trajectory_test_gt",
        "segment_errors",
        "coverage_test_gt",
        "weighting_test_gt",
        "calibration_curve",
    ] {
        let png = d.join("out/report_figures").join(format!("{stem}.png"));
        let img = image::open(&png)
            .unwrap_or_else(|e| panic!("{}: {e}", png.display()))
            .to_rgb8();
        assert!(img.width() > 300 && img.height() > 300);
        // Something is drawn: many pixels are not white.
        let inked = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
        assert!(inked > 2000, "{stem}: only {inked} pixels drawn");
        let svg = std::fs::read_to_string(png.with_extension("svg")).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.contains("polyline"),
            "{stem}.svg"
        );
        assert!(md.contains(&format!("report_figures/{stem}.png")));
    }

    // Errors drawn from the stated covariances, steps independent: single
    // steps and compounded windows alike come out at the ideal figures.
    let (code, out, err) = uvo(&[
        "eval",
        "--gt",
        &s(&d.join("test_gt.txt")),
        "--est",
        &s(&d.join("test.txt")),
        "--cov",
        &s(&d.join("test_cov.txt")),
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    let windows = j["consistency"].as_array().unwrap();
    assert_eq!(windows.len(), 5);
    assert_eq!(
        j["sequences"][0]["consistency"], j["consistency"],
        "one sequence: pooled = its own"
    );
    for (k, w) in windows.iter().enumerate() {
        assert_eq!(w["window"].as_u64(), Some(k as u64 + 1));
        let nees = w["nees_6d"]["mean"].as_f64().unwrap();
        // chi2(6) mean over ~1500 errors: sd 0.09 for independent ones; windows overlap.
        assert!((nees - 6.0).abs() < 0.6, "window {}: NEES {nees}", k + 1);
        for a in w["axes"].as_array().unwrap() {
            let c1 = a["coverage_pct"][0].as_f64().unwrap();
            assert!(
                (c1 - 68.27).abs() < 5.0,
                "window {} {}: {c1}",
                k + 1,
                a["axis"]
            );
        }
    }
}

/// A small noisy pair with per-step covariances in a scratch folder.
fn small_pair(d: &Path) {
    let n = noisy_trajectory(400, &SIGMA, 9);
    std::fs::write(d.join("gt.txt"), format_poses(&n.gt)).unwrap();
    std::fs::write(d.join("est.txt"), format_poses(&n.est)).unwrap();
    let cov: Vec<String> = (0..400).map(|_| cov_line(&diag_cov(&SIGMA))).collect();
    std::fs::write(d.join("cov.txt"), cov.join("\n") + "\n").unwrap();
}

#[test]
fn without_a_font_the_figures_have_no_text_and_the_user_is_told() {
    let d = scratch("nofont");
    small_pair(&d);
    let out = Command::new(env!("CARGO_BIN_EXE_uvo"))
        .env("UVO_FONT", d.join("no-such-font.ttf"))
        .args([
            "eval",
            "--gt",
            &s(&d.join("gt.txt")),
            "--est",
            &s(&d.join("est.txt")),
            "--cov",
            &s(&d.join("cov.txt")),
        ])
        .arg("--plots")
        .arg(d.join("figs"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no font found"));
    for stem in [
        "trajectory_gt",
        "segment_errors",
        "coverage_gt",
        "weighting_gt",
    ] {
        let svg = std::fs::read_to_string(d.join("figs").join(format!("{stem}.svg"))).unwrap();
        assert!(!svg.contains("<text"), "{stem}");
        assert!(svg.contains("polyline"), "{stem}");
    }
}

#[test]
fn with_a_system_font_the_figures_carry_text() {
    // The binary looks for a font as this process does: assert whichever
    // behaviour this machine's fonts call for (CI installs DejaVu Sans).
    let font = std::env::var_os("UVO_FONT")
        .is_none()
        .then(uvo::eval::font::ensure_font)
        .flatten();
    let d = scratch("font");
    small_pair(&d);
    let (code, _, err) = uvo(&[
        "eval",
        "--gt",
        &s(&d.join("gt.txt")),
        "--est",
        &s(&d.join("est.txt")),
        "--cov",
        &s(&d.join("cov.txt")),
        "--plots",
        &s(&d.join("figs")),
    ]);
    assert_eq!(code, 0, "{err}");
    let svg = std::fs::read_to_string(d.join("figs/coverage_gt.svg")).unwrap();
    if font.is_some() {
        assert!(!err.contains("no font found"), "{err}");
        assert!(svg.contains("<text") && svg.contains("observed coverage"));
    } else {
        assert!(err.contains("no font found"), "{err}");
        assert!(!svg.contains("<text"));
    }
}

#[test]
fn global_covariances_beside_the_estimate_are_used_for_the_ellipses() {
    let d = scratch("globalcov");
    small_pair(&d);
    // Constant global covariance (zero at frame 0): read, not propagated.
    let mut lines = vec![cov_line(&nalgebra::Matrix6::zeros())];
    lines.extend((0..400).map(|_| cov_line(&diag_cov(&SIGMA))));
    std::fs::write(d.join("est_global_cov.txt"), lines.join("\n") + "\n").unwrap();
    let (code, _, err) = uvo(&[
        "eval",
        "--gt",
        &s(&d.join("gt.txt")),
        "--est",
        &s(&d.join("est.txt")),
        "--cov",
        &s(&d.join("cov.txt")),
        "--report",
        &s(&d.join("r.md")),
    ]);
    assert_eq!(code, 0, "{err}");
    let md = std::fs::read_to_string(d.join("r.md")).unwrap();
    assert!(
        md.contains("read from the propagated global covariances"),
        "{md}"
    );
    assert!(d.join("r_figures/trajectory_gt.png").is_file());
}
