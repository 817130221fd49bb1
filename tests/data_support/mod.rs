//! A small hand-made KITTI-format dataset for reader and sampler tests.

#![allow(dead_code)]

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use uvo::data::calib::{Calib, Intrinsics};
use uvo::lie::pose_file::{chain, write_poses};
use uvo::lie::{se3, Pose};

pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("uvo-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub fn random_poses(n: usize, seed: u64) -> Vec<Pose> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let rel: Vec<Pose> = (1..n)
        .map(|_| {
            let rho = Vector3::new(
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.05..0.05),
                rng.random_range(0.5..1.5),
            );
            let phi = Vector3::new(
                rng.random_range(-0.01..0.01),
                rng.random_range(-0.05..0.05),
                rng.random_range(-0.01..0.01),
            );
            se3::exp(&se3::join(&rho, &phi))
        })
        .collect();
    chain(&rel)
}

/// Writes sequence `name` with `n` random `w` x `h` frames, poses, times, calib.
pub fn write_sequence(root: &Path, name: &str, n: usize, w: u32, h: u32, seed: u64) -> Vec<Pose> {
    let dir = root.join("sequences").join(name);
    std::fs::create_dir_all(dir.join("image_2")).unwrap();
    std::fs::create_dir_all(root.join("poses")).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for k in 0..n {
        let img = image::RgbImage::from_fn(w, h, |_, _| {
            image::Rgb([rng.random(), rng.random(), rng.random()])
        });
        img.save(dir.join("image_2").join(format!("{k:06}.png")))
            .unwrap();
    }
    let poses = random_poses(n, seed);
    write_poses(&root.join("poses").join(format!("{name}.txt")), &poses).unwrap();
    let times: String = (0..n)
        .map(|k| format!("{:.6e}\n", k as f64 * 0.1))
        .collect();
    std::fs::write(dir.join("times.txt"), times).unwrap();
    std::fs::write(
        dir.join("calib.txt"),
        Calib::stereo_rig(Intrinsics::kitti_scaled(w, h)).format(),
    )
    .unwrap();
    poses
}
