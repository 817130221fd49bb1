//! `uvo synth` end to end on the GPU (lavapipe in CI): the reader reads
//! back exactly what was rendered and written; the same seed gives the same
//! bytes; a road marker projected with the written calibration and poses
//! lands where the renderer drew it.

use nalgebra::Vector3;
use std::path::{Path, PathBuf};
use uvo::data::kitti::{Camera, KittiSequence};
use uvo::data::synth::{self, render, trajectory, SynthConfig};
use uvo::gpu::Gpu;
use uvo::lie::pose_file::{read_poses, write_poses};
use uvo::lie::Pose;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("uvo-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn gpu() -> std::sync::Arc<Gpu> {
    Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)")
}

fn files_under(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(root).unwrap().to_path_buf());
            }
        }
    }
    out.sort();
    out
}

#[test]
fn synth_then_reader_round_trip() {
    let gpu = gpu();
    let root = temp_dir("synth-roundtrip");
    let mut cfg = SynthConfig::new(&root);
    cfg.sequences = 2;
    cfg.frames = Some(5);
    cfg.width = 60; // not a multiple of the 8x8 workgroup
    cfg.height = 21;
    cfg.seed = 3;
    synth::generate(&gpu, &cfg, |_| {}).unwrap();
    for index in 0..2 {
        let plan = synth::plan_sequence(&cfg, index, None).unwrap();
        let seq = KittiSequence::open(&root, &plan.name, Camera::LeftColour).unwrap();
        assert_eq!((seq.len(), seq.width, seq.height), (5, 60, 21));
        // Poses as planned, frame 0 at the identity.
        let poses = seq.poses.as_ref().unwrap();
        assert!(
            (poses[0].r - nalgebra::Matrix3::identity()).norm() < 1e-9 && poses[0].t.norm() < 1e-9
        );
        for (a, b) in poses.iter().zip(&plan.poses) {
            assert!((a.r - b.r).norm() < 1e-8 && (a.t - b.t).norm() < 1e-6 * (1.0 + b.t.norm()));
        }
        let calib = seq.calib.as_ref().unwrap();
        for (a, b) in calib.p.iter().flatten().zip(plan.calib.p.iter().flatten()) {
            assert!((a - b).abs() <= 1e-11 * (1.0 + b.abs()), "{a} vs {b}");
        }
        let times = seq.times.as_ref().unwrap();
        for (k, t) in times.iter().enumerate() {
            assert!((t - k as f64 / trajectory::FRAME_HZ).abs() < 1e-9);
        }
        // Images: the decoded PNGs are the rendered pixels, losslessly.
        let scene = synth::appearance::scene_buffer(&plan.world, &plan.layout, &plan.look, &[]);
        let cams: Vec<Pose> = plan
            .trajectory
            .map_poses
            .iter()
            .map(|p| render::offset_camera(p, uvo::data::calib::CAMERA_OFFSETS[2]))
            .collect();
        let job = render::RenderJob {
            world: &plan.world,
            scene: &scene,
            cameras: &cams,
            intrinsics: calib.intrinsics(2),
            width: 60,
            height: 21,
            samples: 1,
        };
        let mut distinct = std::collections::BTreeSet::new();
        render::render(&gpu, &job, |k, rgba| {
            let img = seq.read_rgb(k)?;
            for (p, q) in img.as_raw().chunks(3).zip(rgba.chunks(4)) {
                assert_eq!(p, &q[..3], "sequence {} frame {k}", plan.name);
                distinct.insert([q[0], q[1], q[2]]);
            }
            Ok(())
        })
        .unwrap();
        assert!(
            distinct.len() > 200,
            "a textured image, not a flat fill ({} colours)",
            distinct.len()
        );
    }
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(root.join("synth.json")).unwrap()).unwrap();
    assert_eq!(json["config"]["seed"], 3);
    assert_eq!(json["sequences"].as_array().unwrap().len(), 2);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn same_seed_same_bytes() {
    let gpu = gpu();
    let (a, b, c) = (
        temp_dir("synth-det-a"),
        temp_dir("synth-det-b"),
        temp_dir("synth-det-c"),
    );
    let run = |dir: &Path, seed: u64| {
        let mut cfg = SynthConfig::new(dir);
        cfg.frames = Some(4);
        cfg.width = 40;
        cfg.height = 16;
        cfg.seed = seed;
        cfg.loops = true;
        synth::generate(&gpu, &cfg, |_| {}).unwrap();
    };
    run(&a, 11);
    run(&b, 11);
    run(&c, 12);
    let files = files_under(&a);
    assert_eq!(files, files_under(&b));
    assert!(files.iter().any(|f| f.ends_with("000003.png")));
    for f in &files {
        assert!(
            std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(),
            "{} differs between two runs of one seed",
            f.display()
        );
    }
    let img = Path::new("sequences/00/image_2/000000.png");
    assert!(
        std::fs::read(a.join(img)).unwrap() != std::fs::read(c.join(img)).unwrap(),
        "another seed, another world"
    );
    for d in [a, b, c] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn projected_road_marker_lands_where_it_was_drawn() {
    let gpu = gpu();
    let root = temp_dir("synth-geometry");
    // A drive along a gentle left curve with some pitch and roll, frame 0 at
    // the identity, so map coordinates are frame-0 coordinates.
    let poses: Vec<Pose> = (0..5)
        .map(|k| {
            let k = k as f64;
            let r = trajectory::camera_rotation(
                -0.006 * k,
                0.01 * (k * 0.7).sin(),
                0.008 * (k * 1.3).sin(),
            );
            Pose::new(r, Vector3::new(-0.002 * k * k, 0.0, 0.6 * k))
        })
        .collect();
    let mut poses = poses;
    let p0inv = poses[0].inverse();
    poses = poses.iter().map(|p| &p0inv * p).collect();
    let traj_file = root.join("traj.txt");
    write_poses(&traj_file, &poses).unwrap();
    let marker = [0.5, 9.5, 0.3];
    let mut cfg = SynthConfig::new(root.join("data"));
    cfg.trajectory = Some(traj_file);
    cfg.seed = 5;
    cfg.markers = vec![marker];
    synth::generate(&gpu, &cfg, |_| {}).unwrap();
    let plan = synth::plan_sequence(
        &cfg,
        0,
        Some(&read_poses(cfg.trajectory.as_ref().unwrap()).unwrap()),
    )
    .unwrap();
    let ground = plan.world.ground_y_at(marker[0], marker[1]).unwrap();
    // The whole disc lies on open road (nothing standing on it to hide a part).
    for i in -4..=4 {
        for j in -4..=4 {
            let (x, z) = (marker[0] + 0.1 * i as f64, marker[1] + 0.1 * j as f64);
            assert_eq!(
                plan.world.kinds_at(x, z).unwrap(),
                (uvo::data::synth::world::GROUND_ROAD, 0),
                "at ({x}, {z})"
            );
            assert!((plan.world.ground_y_at(x, z).unwrap() - ground).abs() < 0.005);
        }
    }
    let seq = KittiSequence::open(&cfg.out, "00", Camera::LeftColour).unwrap();
    let calib = seq.calib.clone().unwrap();
    let written = seq.poses.clone().unwrap();
    let mut checked = 0;
    for (k, pose) in written.iter().enumerate() {
        // The marker centre in camera 0's frame, projected with P2.
        let x = pose
            .inverse()
            .transform_point(&Vector3::new(marker[0], ground, marker[1]));
        let Some([u, v]) = calib.project(2, [x.x, x.y, x.z]) else {
            continue;
        };
        let img = seq.read_rgb(k).unwrap();
        // Only whole discs: a disc cut by the border has a shifted centroid.
        let margin = 6.0;
        if u < margin
            || v < margin
            || u > img.width() as f64 - margin
            || v > img.height() as f64 - margin
        {
            continue;
        }
        let (mut su, mut sv, mut n) = (0.0, 0.0, 0.0);
        for (px, py, p) in img.enumerate_pixels() {
            if p[0] > 150 && p[1] < 50 && p[2] > 150 {
                su += px as f64;
                sv += py as f64;
                n += 1.0;
            }
        }
        assert!(
            n >= 15.0,
            "frame {k}: marker at ({u:.1}, {v:.1}) drawn with only {n} pixels"
        );
        let (cu, cv) = (su / n, sv / n);
        let err = ((cu - u).powi(2) + (cv - v).powi(2)).sqrt();
        eprintln!("frame {k}: marker centroid ({cu:.2}, {cv:.2}) of {n} px, projection ({u:.2}, {v:.2}), error {err:.3} px");
        assert!(err < 1.0, "frame {k}: marker drawn at ({cu:.2}, {cv:.2}), projected to ({u:.2}, {v:.2}): {err:.2} px");
        checked += 1;
    }
    assert!(checked >= 3, "marker visible in only {checked} frames");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn bad_synth_inputs_are_errors() {
    let gpu = gpu();
    let root = temp_dir("synth-bad");
    let mut cfg = SynthConfig::new(root.join("out"));
    cfg.trajectory = Some(root.join("missing.txt"));
    let e = format!("{:#}", synth::generate(&gpu, &cfg, |_| {}).err().unwrap());
    assert!(e.contains("missing.txt"), "{e}");
    std::fs::write(root.join("bad.txt"), "1 0 0 0 0 1 0 0 0 0 1\n").unwrap();
    cfg.trajectory = Some(root.join("bad.txt"));
    let e = format!("{:#}", synth::generate(&gpu, &cfg, |_| {}).err().unwrap());
    assert!(e.contains("bad.txt:1"), "{e}");
    let mut cfg = SynthConfig::new(root.join("out"));
    cfg.frames = Some(1);
    assert!(synth::generate(&gpu, &cfg, |_| {}).is_err());
    cfg.frames = Some(3);
    cfg.width = 2;
    assert!(synth::generate(&gpu, &cfg, |_| {}).is_err());
}

#[test]
fn loops_revisit_earlier_places() {
    let model = trajectory::DrivingModel {
        loops: true,
        ..Default::default()
    };
    let t = trajectory::procedural(1500, &model, 4);
    let poses = t.kitti_poses();
    let speeds: Vec<f64> = poses
        .windows(2)
        .map(|w| (w[1].t - w[0].t).norm() * trajectory::FRAME_HZ)
        .collect();
    assert!(speeds.iter().all(|&v| v <= 15.0 + 1e-6));
    let rev = trajectory::revisits(&poses, synth::LOOP_MIN_GAP, synth::LOOP_RADIUS);
    assert!(
        !rev.is_empty(),
        "a looped route of 1500 frames revisits a place"
    );
    for (j, i, d) in rev {
        assert!(j >= i + synth::LOOP_MIN_GAP && d <= synth::LOOP_RADIUS);
        let dx = poses[j].t - poses[i].t;
        assert!((dx.x * dx.x + dx.z * dx.z).sqrt() <= synth::LOOP_RADIUS + 1e-9);
    }
}

#[test]
fn camera_rides_1_65_m_above_the_road_also_on_revisits() {
    let mut cfg = SynthConfig::new("unused");
    cfg.frames = Some(900);
    cfg.seed = 2;
    cfg.loops = true;
    let plan = synth::plan_sequence(&cfg, 0, None).unwrap();
    assert!(
        plan.revisits.len() > 50,
        "only {} revisits",
        plan.revisits.len()
    );
    let mut worst: f64 = 0.0;
    for (k, p) in plan.trajectory.map_poses.iter().enumerate() {
        let ground = plan.world.ground_y_at(p.t.x, p.t.z).unwrap();
        let height = ground - p.t.y;
        worst = worst.max((height - trajectory::CAMERA_HEIGHT).abs());
        assert!(
            (height - trajectory::CAMERA_HEIGHT).abs() < 0.03,
            "frame {k}: camera {height:.3} m above the road"
        );
        assert_eq!(
            plan.world.kinds_at(p.t.x, p.t.z).unwrap(),
            (uvo::data::synth::world::GROUND_ROAD, 0),
            "frame {k} not on an open road"
        );
    }
    eprintln!(
        "largest deviation from 1.65 m: {worst:.4} m over {} frames",
        plan.poses.len()
    );
}
