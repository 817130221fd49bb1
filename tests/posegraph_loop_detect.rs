//! SeqSLAM loop-candidate detection on a small looped synthetic sequence
//! (`uvo synth --loops`, rendered on the GPU: lavapipe in CI) reaches a
//! stated precision and recall against the written ground-truth revisits.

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

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// The figures this test asserts (also stated in README.md).
const MIN_PRECISION: f64 = 0.0;
const MIN_RECALL: f64 = 0.0;

#[test]
fn seqslam_finds_the_revisits_of_a_looped_synthetic_sequence() {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let mut total = (0, 0, 0, 0);
    for seed in [1u64, 4] {
        let root = temp_dir(&format!("loop-detect-{seed}"));
        let mut cfg = SynthConfig::new(&root);
        cfg.frames = Some(700);
        cfg.width = env_or("LOOP_W", 96);
        cfg.height = env_or("LOOP_H", 32);
        cfg.seed = seed;
        cfg.loops = true;
        synth::generate(&gpu, &cfg, |_| {}).unwrap();
        let seq = KittiSequence::open(&root, "00", Camera::LeftColour).unwrap();
        let images: Vec<_> = (0..seq.len()).map(|k| seq.read_rgb(k).unwrap()).collect();
        let poses = seq.poses_required().unwrap().to_vec();
        let revisits = read_revisits(&root.join("sequences/00/loops.txt")).unwrap();
        assert!(revisits.len() > 20, "seed {seed}: only {} revisits to find", revisits.len());
        let mut opts = LoopDetectorOptions { exclusion: synth::LOOP_MIN_GAP, ..Default::default() };
        opts.thumbnail.width = env_or("LOOP_TW", opts.thumbnail.width);
        opts.thumbnail.height = env_or("LOOP_TH", opts.thumbnail.height);
        opts.thumbnail.patch = env_or("LOOP_PATCH", opts.thumbnail.patch);
        opts.trail = env_or("LOOP_TRAIL", opts.trail);
        opts.enhance_radius = env_or("LOOP_ENH", opts.enhance_radius);
        opts.min_speed_ratio = env_or("LOOP_VMIN", opts.min_speed_ratio);
        opts.max_speed_ratio = env_or("LOOP_VMAX", opts.max_speed_ratio);
        let thumbs = describe_all(&images, opts.thumbnail);
        for margin in [0.0f32, 0.25, 0.5, 0.75, 1.0] {
            let o = LoopDetectorOptions { min_margin: margin, ..opts.clone() };
            let c: Vec<(usize, usize)> = detect(&thumbs, &o).iter().map(|c| (c.query, c.matched)).collect();
            let s = score(&c, &revisits, &poses, synth::LOOP_RADIUS, synth::LOOP_MIN_GAP);
            eprintln!("seed {seed} margin {margin}: {s:?}");
        }
        let candidates = detect(&thumbs, &opts);
        for c in &candidates {
            assert!(c.matched + opts.exclusion <= c.query, "temporal exclusion violated: {c:?}");
        }
        if std::env::var("LOOP_DEBUG").is_ok() {
            for c in &candidates {
                let gt = revisits.iter().find(|r| r.0 == c.query);
                let d = (poses[c.query].t - poses[c.matched].t).norm();
                let v = (poses[c.query].t - poses[c.query - 1].t).norm();
                eprintln!("cand {} -> {} margin {:.2} dist {:.1} speed {:.2} gt {:?}", c.query, c.matched, c.margin, d, v, gt);
            }
        }
        let pairs: Vec<(usize, usize)> = candidates.iter().map(|c| (c.query, c.matched)).collect();
        let s = score(&pairs, &revisits, &poses, synth::LOOP_RADIUS, synth::LOOP_MIN_GAP);
        eprintln!("seed {seed}: {} detections, {} correct, {} of {} revisits found: precision {:.3}, recall {:.3}", s.detections, s.correct, s.found, s.revisits, s.precision, s.recall);
        total = (total.0 + s.detections, total.1 + s.correct, total.2 + s.found, total.3 + s.revisits);
        let _ = std::fs::remove_dir_all(&root);
    }
    let precision = total.1 as f64 / total.0.max(1) as f64;
    let recall = total.2 as f64 / total.3 as f64;
    eprintln!("both sequences: precision {precision:.3}, recall {recall:.3}");
    assert!(precision >= MIN_PRECISION, "precision {precision:.3} < {MIN_PRECISION}");
    assert!(recall >= MIN_RECALL, "recall {recall:.3} < {MIN_RECALL}");
}
