//! SeqSLAM loop-candidate detection on small looped synthetic sequences
//! (`uvo synth --loops`, 700 frames at 96x32, rendered on the GPU: lavapipe
//! in CI) reaches a stated precision and recall against the written
//! ground-truth revisits (`sequences/00/loops.txt`).
//!
//! Measured with the default options on seeds 1, 3 and 4 together: 157
//! detections, 156 correct, 156 of 286 revisit frames found (precision 0.994,
//! recall 0.545). The recall is bounded by the ground truth itself: it lists
//! every frame within 4 m of an earlier one, including the frames that enter
//! the revisited street through the loop's last turn (heading up to 60 deg
//! away from the first pass), which no trail of 30 frames can match yet.

use std::path::PathBuf;
use uvo::data::kitti::{Camera, KittiSequence};
use uvo::data::synth::{self, SynthConfig};
use uvo::gpu::Gpu;
use uvo::posegraph::loop_detect::{describe_all, detect, LoopDetectorOptions};
use uvo::posegraph::loop_detect_score::{read_revisits, score};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("uvo-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The figures this test asserts (also stated in README.md).
const MIN_PRECISION: f64 = 0.95;
const MIN_RECALL: f64 = 0.50;

#[test]
fn seqslam_finds_the_revisits_of_looped_synthetic_sequences() {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let (mut detections, mut correct, mut found, mut revisit_frames) = (0, 0, 0, 0);
    for seed in [1u64, 3, 4] {
        let root = temp_dir(&format!("loop-detect-{seed}"));
        let mut cfg = SynthConfig::new(&root);
        cfg.frames = Some(700);
        cfg.width = 96;
        cfg.height = 32;
        cfg.seed = seed;
        cfg.loops = true;
        synth::generate(&gpu, &cfg, |_| {}).unwrap();
        let seq = KittiSequence::open(&root, "00", Camera::LeftColour).unwrap();
        let images: Vec<_> = (0..seq.len()).map(|k| seq.read_rgb(k).unwrap()).collect();
        let poses = seq.poses_required().unwrap().to_vec();
        let revisits = read_revisits(&root.join("sequences/00/loops.txt")).unwrap();
        assert!(
            revisits.len() > 20,
            "seed {seed}: only {} revisits to find",
            revisits.len()
        );
        let opts = LoopDetectorOptions {
            exclusion: synth::LOOP_MIN_GAP,
            ..Default::default()
        };
        let candidates = detect(&describe_all(&images, opts.thumbnail), &opts);
        for c in &candidates {
            assert!(
                c.matched + opts.exclusion <= c.query,
                "temporal exclusion violated: {c:?}"
            );
        }
        let pairs: Vec<(usize, usize)> = candidates.iter().map(|c| (c.query, c.matched)).collect();
        let s = score(
            &pairs,
            &revisits,
            &poses,
            synth::LOOP_RADIUS,
            synth::LOOP_MIN_GAP,
        );
        eprintln!(
            "seed {seed}: {} detections, {} correct, {} of {} revisit frames found: precision {:.3}, recall {:.3}",
            s.detections, s.correct, s.found, s.revisits, s.precision, s.recall
        );
        detections += s.detections;
        correct += s.correct;
        found += s.found;
        revisit_frames += s.revisits;
        let _ = std::fs::remove_dir_all(&root);
    }
    let precision = correct as f64 / detections.max(1) as f64;
    let recall = found as f64 / revisit_frames as f64;
    eprintln!("all: {detections} detections, {correct} correct, {found} of {revisit_frames} found: precision {precision:.3}, recall {recall:.3}");
    assert!(detections > 0);
    assert!(
        precision >= MIN_PRECISION,
        "precision {precision:.3} < {MIN_PRECISION}"
    );
    assert!(recall >= MIN_RECALL, "recall {recall:.3} < {MIN_RECALL}");
}

/// The scorer counts a candidate as correct only within the radius and the
/// gap, and recall per listed revisit frame.
#[test]
fn scoring_counts_what_it_should() {
    use uvo::lie::Pose;
    let poses: Vec<Pose> = (0..10)
        .map(|k| {
            Pose::new(
                nalgebra::Matrix3::identity(),
                nalgebra::Vector3::new(0.0, 0.0, if k < 5 { k as f64 } else { (k - 5) as f64 }),
            )
        })
        .collect();
    let revisits = vec![(5, 0, 0.0), (6, 1, 0.0), (7, 2, 0.0)];
    // (5,0) right; (6,4) 3 m apart: wrong at 2.5 m; (7,2) right; (8,0) 3 m: wrong; (9,8) too recent.
    let s = score(
        &[(5, 0), (6, 4), (7, 2), (8, 0), (9, 8)],
        &revisits,
        &poses,
        2.5,
        3,
    );
    assert_eq!((s.detections, s.correct, s.found, s.revisits), (5, 2, 2, 3));
    assert!((s.precision - 0.4).abs() < 1e-12 && (s.recall - 2.0 / 3.0).abs() < 1e-12);
    let dir = temp_dir("loops-bad");
    std::fs::write(dir.join("loops.txt"), "5 0 0.1\n6 x 0.2\n").unwrap();
    let e = format!("{:#}", read_revisits(&dir.join("loops.txt")).unwrap_err());
    assert!(e.contains("loops.txt:2"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
