//! `uvo loopclose` end to end on a small looped synthetic sequence
//! (`uvo synth --loops`, 700 frames at 96x32 as the detector's own test
//! uses, scaled to the micro network's 40x24 with `--resize`) with a freshly
//! initialised micro checkpoint: the three-row table with finite figures,
//! every file written and readable, the detector's candidates against the
//! ground-truth revisits, and the bad inputs refused with a clear message.
//! The untrained network's figures are whatever it gives; only their
//! presence and consistency are asserted.

use std::path::{Path, PathBuf};
use std::process::Command;
use uvo::data::synth::{self, SynthConfig};
use uvo::gpu::Gpu;
use uvo::lie::pose_file::read_poses;
use uvo::loopclose::loop_file::read_loops;
use uvo::loopclose::table::{score_row, FIXED_COVARIANCE, NETWORK_COVARIANCE, NO_LOOPS};
use uvo::loopclose::{run, LoopCloseOptions};
use uvo::model::{Checkpoint, NetworkConfig, Parameters};
use uvo::posegraph::loop_detect_score::read_revisits;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("uvo-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn uvo(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_uvo"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ),
    )
}

fn world(root: &Path, frames: usize, width: u32, height: u32, loops: bool) {
    let mut cfg = SynthConfig::new(root);
    cfg.frames = Some(frames);
    cfg.width = width;
    cfg.height = height;
    cfg.seed = 1;
    cfg.loops = loops;
    synth::generate(&Gpu::shared().unwrap(), &cfg, |_| {}).unwrap();
}

fn micro_checkpoint(dir: &Path) -> PathBuf {
    let path = dir.join("micro.safetensors");
    Checkpoint::new(Parameters::init(&NetworkConfig::micro(), 0).unwrap())
        .save(&path)
        .unwrap();
    path
}

/// Measured on this sequence (seed 1): see README, "uvo loopclose".
const MIN_CANDIDATE_PRECISION: f64 = 0.95;
const MIN_CANDIDATE_RECALL: f64 = 0.50;

#[test]
fn loopclose_writes_the_table_and_the_files_on_a_looped_sequence() {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let root = temp_dir("loopclose-world");
    world(&root, 700, 96, 32, true);
    let ck = micro_checkpoint(&root);
    let out = root.join("out");
    let mut opts = LoopCloseOptions::new(&ck, &root, "00", &out);
    opts.resize = true;
    let o = run(&gpu, &opts).unwrap();
    eprint!("{}", uvo::loopclose::report::text_summary(&o, &opts));

    let labels: Vec<&str> = o.rows.iter().map(|r| r.label.as_str()).collect();
    assert_eq!(labels, [NO_LOOPS, FIXED_COVARIANCE, NETWORK_COVARIANCE]);
    for r in &o.rows {
        let figures = [
            r.unaligned_t_pct,
            r.unaligned_r_deg_per_100m,
            r.aligned_t_pct,
            r.aligned_r_deg_per_100m,
            r.sim3_scale,
        ];
        assert!(figures.iter().all(|v| v.is_finite()), "{r:?}");
        assert!(r.segments > 0);
    }
    assert!(o.table_note.is_none());
    for label in labels {
        assert!(
            o.table_markdown.contains(&format!("| {label} |")),
            "{}",
            o.table_markdown
        );
    }

    let gt = read_poses(&root.join("poses/00.txt")).unwrap();
    let written = read_poses(&out.join("00.txt")).unwrap();
    let odometry = read_poses(&out.join("00_odometry.txt")).unwrap();
    assert_eq!((written.len(), odometry.len(), o.frames), (700, 700, 700));
    assert_eq!(o.trajectory, out.join("00.txt"));
    // 00.txt is the network-covariance solution (the default --cov), 00_odometry.txt the first row.
    let again = score_row(NETWORK_COVARIANCE, &gt, &written).unwrap();
    assert!(
        (again.unaligned_t_pct - o.rows[2].unaligned_t_pct).abs()
            < 1e-6 * o.rows[2].unaligned_t_pct.max(1.0)
    );
    let again = score_row(NO_LOOPS, &gt, &odometry).unwrap();
    assert!(
        (again.unaligned_t_pct - o.rows[0].unaligned_t_pct).abs()
            < 1e-6 * o.rows[0].unaligned_t_pct.max(1.0)
    );
    let loops = read_loops(&out.join("00_loops.txt")).unwrap();
    assert_eq!(loops.len(), o.detector.accepted);
    for (l, d2) in &loops {
        assert!(
            l.i + opts.detector.exclusion <= l.j
                && *d2 <= o.gate.threshold
                && l.pose.t.norm() <= o.gate.max_translation
        );
    }
    let report = std::fs::read_to_string(out.join("loopclose.md")).unwrap();
    assert!(
        report.contains(&o.table_markdown) && report.contains("fixed covariance"),
        "{report}"
    );

    let d = &o.detector;
    let listed = read_revisits(&root.join("sequences/00/loops.txt")).unwrap();
    assert_eq!(d.true_revisits, listed.len());
    assert!(d.candidates > 0 && d.accepted <= d.candidates, "{d:?}");
    assert!(d.candidate_precision >= MIN_CANDIDATE_PRECISION, "{d:?}");
    assert!(d.candidate_recall >= MIN_CANDIDATE_RECALL, "{d:?}");
    assert!(
        d.accepted == 0 && d.precision.is_nan() || (0.0..=1.0).contains(&d.precision),
        "{d:?}"
    );

    // Through the binary, --no-loops: the odometry becomes 00.txt, the table keeps its three rows.
    let out2 = root.join("out-no-loops");
    let (ok, msg) = uvo(&[
        "loopclose",
        "--checkpoint",
        s(&ck),
        "--data",
        s(&root),
        "--sequence",
        "00",
        "--out",
        s(&out2),
        "--no-loops",
        "--resize",
    ]);
    assert!(ok, "{msg}");
    for label in [NO_LOOPS, FIXED_COVARIANCE, NETWORK_COVARIANCE] {
        assert!(msg.contains(label), "{msg}");
    }
    assert_eq!(
        std::fs::read_to_string(out2.join("00.txt")).unwrap(),
        std::fs::read_to_string(out.join("00_odometry.txt")).unwrap()
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn bad_input_is_refused_clearly_and_no_ground_truth_still_writes_the_trajectory() {
    let root = temp_dir("loopclose-bad");
    world(&root, 30, 40, 24, false);
    let ck = micro_checkpoint(&root);
    let out = root.join("out");
    let args = |ck: &str, seq: &str, extra: &[&str]| {
        let mut a = vec![
            "loopclose",
            "--checkpoint",
            ck,
            "--data",
            s(&root),
            "--sequence",
            seq,
            "--out",
            s(&out),
        ];
        a.extend_from_slice(extra);
        a.iter().map(|x| x.to_string()).collect::<Vec<String>>()
    };
    let run_args = |a: Vec<String>| uvo(&a.iter().map(String::as_str).collect::<Vec<_>>());

    let missing = root.join("none.safetensors");
    let (ok, msg) = run_args(args(s(&missing), "00", &[]));
    assert!(
        !ok && msg.contains("--checkpoint") && msg.contains("none.safetensors"),
        "{msg}"
    );
    let (ok, msg) = run_args(args(s(&ck), "07", &[]));
    assert!(
        !ok && msg.contains("unknown sequence \"07\"") && msg.contains("00"),
        "{msg}"
    );
    let (ok, msg) = run_args(args(s(&ck), "00", &["--gate", "1.5"]));
    assert!(!ok && msg.contains("gate probability"), "{msg}");
    let tiny = root.join("tiny.safetensors");
    Checkpoint::new(Parameters::init(&NetworkConfig::tiny(), 0).unwrap())
        .save(&tiny)
        .unwrap();
    let (ok, msg) = run_args(args(s(&tiny), "00", &[]));
    assert!(
        !ok && msg.contains("images are 40x24 but the network takes 208x64"),
        "{msg}"
    );
    assert!(!out.exists(), "a refused run wrote {}", out.display());

    // With ground truth but a path shorter than 100 m: files, and why there is no table.
    let (ok, msg) = run_args(args(s(&ck), "00", &[]));
    assert!(
        ok && msg.contains("shorter than the KITTI metric's shortest segment"),
        "{msg}"
    );
    // Without ground truth: the trajectory, and what the table would need.
    std::fs::remove_file(root.join("poses/00.txt")).unwrap();
    std::fs::remove_file(out.join("00.txt")).unwrap();
    let (ok, msg) = run_args(args(s(&ck), "00", &["--cov", "fixed"]));
    assert!(
        ok && msg.contains("no ground truth") && msg.contains("need"),
        "{msg}"
    );
    assert_eq!(read_poses(&out.join("00.txt")).unwrap().len(), 30);
    assert!(std::fs::read_to_string(out.join("loopclose.md"))
        .unwrap()
        .contains("no ground truth"));
    let _ = std::fs::remove_dir_all(&root);
}
