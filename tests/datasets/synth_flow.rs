//! Ground-truth optical flow of `uvo synth --flow` (lavapipe in CI): the
//! flow of the rendered road plane against the plane's homography, colours
//! carried along by the flow, the flow file format, and the command end to end.

use nalgebra::{Matrix3, Vector3};
use std::path::PathBuf;
use uvo::data::calib::{Intrinsics, CAMERA_OFFSETS};
use uvo::data::flow::{flow_path, has_flow, read_flow_png, write_flow_png, FlowField};
use uvo::data::synth::{self, depth_flow, render, trajectory, world, SequencePlan, SynthConfig};
use uvo::gpu::Gpu;
use uvo::lie::pose_file::write_poses;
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

/// Frames of `plan` as the generator renders them: (rgba, depth) each.
fn render_plan(
    gpu: &Gpu,
    cfg: &SynthConfig,
    plan: &SequencePlan,
) -> (Vec<Pose>, Vec<(Vec<u8>, Vec<f32>)>) {
    let scene =
        synth::appearance::scene_buffer(&plan.world, &plan.layout, &plan.look, &cfg.markers);
    let cams: Vec<Pose> = plan
        .trajectory
        .map_poses
        .iter()
        .map(|p| render::offset_camera(p, CAMERA_OFFSETS[2]))
        .collect();
    let job = render::RenderJob {
        world: &plan.world,
        scene: &scene,
        cameras: &cams,
        intrinsics: Intrinsics::kitti_scaled(cfg.width, cfg.height),
        width: cfg.width,
        height: cfg.height,
        samples: cfg.samples,
    };
    let mut frames = Vec::new();
    render::render_with_depth(gpu, &job, |_, rgba, depth| {
        frames.push((rgba.to_vec(), depth.to_vec()));
        Ok(())
    })
    .unwrap();
    (cams, frames)
}

fn flow_of_pair(
    cfg: &SynthConfig,
    plan: &SequencePlan,
    frames: &[(Vec<u8>, Vec<f32>)],
    pair: usize,
) -> FlowField {
    let b_from_a =
        depth_flow::camera_b_from_a(&plan.poses[pair - 1], &plan.poses[pair], CAMERA_OFFSETS[2]);
    let k = Intrinsics::kitti_scaled(cfg.width, cfg.height);
    depth_flow::flow_from_depth(
        &frames[pair - 1].1,
        &frames[pair].1,
        cfg.width as usize,
        cfg.height as usize,
        &k,
        &b_from_a,
    )
}

/// Whether the straight line from the camera above (x0, z0) to the ground
/// point (x1, z1) crosses only cells with nothing standing on them.
fn open_ground_between(w: &world::WorldMap, x0: f64, z0: f64, x1: f64, z1: f64) -> bool {
    let steps =
        ((((x1 - x0).powi(2) + (z1 - z0).powi(2)).sqrt() / (0.25 * w.cell)).ceil() as usize).max(1);
    (0..=steps).all(|s| {
        let f = s as f64 / steps as f64;
        matches!(
            w.kinds_at(x0 + f * (x1 - x0), z0 + f * (z1 - z0)),
            Some((_, world::OBJ_NONE))
        )
    })
}

#[test]
fn road_plane_flow_matches_its_homography() {
    let gpu = gpu();
    let root = temp_dir("flow-plane");
    // A level drive (no pitch, no roll: the road is the plane y = g of the
    // map) turning left and sliding right, so the flow mixes rotation,
    // forward and sideways motion. Frame 0 at the identity: map = KITTI world.
    let poses: Vec<Pose> = (0..4)
        .map(|k| {
            let k = k as f64;
            Pose::new(
                trajectory::camera_rotation(-0.03 * k, 0.0, 0.0),
                Vector3::new(0.04 * k * k, 0.0, 1.3 * k),
            )
        })
        .collect();
    let traj_file = root.join("traj.txt");
    write_poses(&traj_file, &poses).unwrap();
    let mut cfg = SynthConfig::new(root.join("data"));
    cfg.trajectory = Some(traj_file);
    cfg.width = 96;
    cfg.height = 40;
    cfg.seed = 9;
    let plan = synth::plan_sequence(&cfg, 0, Some(&poses)).unwrap();
    let (cams, frames) = render_plan(&gpu, &cfg, &plan);
    let k = Intrinsics::kitti_scaled(cfg.width, cfg.height);
    let kmat = Matrix3::new(k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0);
    let kinv = kmat.try_inverse().unwrap();
    let (w, h) = (cfg.width as usize, cfg.height as usize);
    let g = plan.world.ground_y_at(0.0, 0.0).unwrap();
    let (mut checked, mut worst_flow, mut worst_depth) = (0usize, 0.0f64, 0.0f64);
    for pair in 1..poses.len() {
        let flow = flow_of_pair(&cfg, &plan, &frames, pair);
        let (ca, cb) = (&cams[pair - 1], &cams[pair]);
        // Independent of the flow code: the renderer's own camera poses
        // (map frame) and the plane-induced homography H = K (R + t n^T / d) K^-1.
        let b_from_a = cb.inverse() * *ca;
        let n = ca.r.transpose() * Vector3::new(0.0, 1.0, 0.0);
        let d = g - ca.t.y;
        let hom = kmat * (b_from_a.r + b_from_a.t * n.transpose() / d) * kinv;
        for y in 0..h {
            for x in 0..w {
                let ray = kinv * Vector3::new(x as f64, y as f64, 1.0);
                let denom = n.dot(&ray);
                if denom <= 1e-9 {
                    continue; // at or above the horizon
                }
                let depth = d / denom; // z of the ray's plane point (ray has z = 1)
                let p_map = ca.transform_point(&(ray * depth));
                let q = hom * Vector3::new(x as f64, y as f64, 1.0);
                let (xb, yb) = (q.x / q.z, q.y / q.z);
                let pb = cb.inverse().transform_point(&p_map);
                let on_open_road = depth < 30.0
                    && plan.world.kinds_at(p_map.x, p_map.z)
                        == Some((world::GROUND_ROAD, world::OBJ_NONE))
                    && plan.world.ground_y_at(p_map.x, p_map.z) == Some(g)
                    && open_ground_between(&plan.world, ca.t.x, ca.t.z, p_map.x, p_map.z)
                    && open_ground_between(&plan.world, cb.t.x, cb.t.z, p_map.x, p_map.z);
                // Landing well inside frame b, so that all four neighbours are road.
                let inside = pb.z > 0.0
                    && xb >= 1.0
                    && xb <= w as f64 - 2.0
                    && yb >= 1.0
                    && yb <= h as f64 - 2.0;
                let landing_on_road = |dx: f64, dy: f64| {
                    let r = kinv * Vector3::new(xb.floor() + dx, yb.floor() + dy, 1.0);
                    let nb = cb.r.transpose() * Vector3::new(0.0, 1.0, 0.0);
                    let den = nb.dot(&r);
                    den > 1e-9 && {
                        let p = cb.transform_point(&(r * ((g - cb.t.y) / den)));
                        plan.world.kinds_at(p.x, p.z) == Some((world::GROUND_ROAD, world::OBJ_NONE))
                            && plan.world.ground_y_at(p.x, p.z) == Some(g)
                    }
                };
                if !(on_open_road
                    && inside
                    && [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]
                        .iter()
                        .all(|&(a, b)| landing_on_road(a, b)))
                {
                    continue;
                }
                let i = y * w + x;
                let rendered = frames[pair - 1].1[i] as f64;
                worst_depth = worst_depth.max((rendered / depth - 1.0).abs());
                // The GPU's f32 ray-plane hit: a few ulp (1e-7 each) of error, 1e-5 at most.
                assert!(
                    (rendered / depth - 1.0).abs() < 1e-5,
                    "pair {pair} ({x}, {y}): rendered depth {rendered} vs plane {depth}"
                );
                assert!(
                    flow.valid[i],
                    "pair {pair} ({x}, {y}): open road seen in both frames marked invalid"
                );
                let err = ((flow.u[i] as f64 - (xb - x as f64)).powi(2)
                    + (flow.v[i] as f64 - (yb - y as f64)).powi(2))
                .sqrt();
                worst_flow = worst_flow.max(err);
                // A relative depth error e moves the point along its ray and
                // the flow by at most e times its translational part (under
                // 50 px at this size and motion): with e < 1e-5, < 5e-4 px.
                // 1e-3 px is also 16 times finer than the file's 1/64 px step.
                assert!(
                    err < 1e-3,
                    "pair {pair} ({x}, {y}): flow ({}, {}) vs homography ({}, {}): {err} px",
                    flow.u[i],
                    flow.v[i],
                    xb - x as f64,
                    yb - y as f64
                );
                checked += 1;
            }
        }
    }
    eprintln!("{checked} road pixels checked; worst flow error {worst_flow:.2e} px, worst relative depth error {worst_depth:.2e}");
    assert!(
        checked >= w * h / 10 * (poses.len() - 1),
        "only {checked} open-road pixels to check"
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// Frame b's colour at (x, y) by bilinear interpolation (inside the image).
fn bilinear_rgb(rgba: &[u8], w: usize, h: usize, x: f64, y: f64) -> [f64; 3] {
    let x = x.clamp(0.0, (w - 1) as f64);
    let y = y.clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let px = |xx: usize, yy: usize, c: usize| rgba[(yy * w + xx) * 4 + c] as f64;
    let mut out = [0.0; 3];
    for (c, o) in out.iter_mut().enumerate() {
        *o = (px(x0, y0, c) * (1.0 - fx) + px(x1, y0, c) * fx) * (1.0 - fy)
            + (px(x0, y1, c) * (1.0 - fx) + px(x1, y1, c) * fx) * fy;
    }
    out
}

#[test]
fn flow_carries_colours_to_the_same_surface() {
    let gpu = gpu();
    let root = temp_dir("flow-colours");
    // 1.1 m a frame while turning and pitching slightly: most vectors
    // several pixels long, so an unwarped comparison is clearly worse.
    let poses: Vec<Pose> = (0..6)
        .map(|k| {
            let k = k as f64;
            Pose::new(
                trajectory::camera_rotation(0.025 * k, 0.004 * k, 0.0),
                Vector3::new(-0.05 * k * k, 0.0, 1.1 * k),
            )
        })
        .collect();
    let traj_file = root.join("traj.txt");
    write_poses(&traj_file, &poses).unwrap();
    let mut cfg = SynthConfig::new(root.join("data"));
    cfg.trajectory = Some(traj_file);
    cfg.width = 208;
    cfg.height = 64;
    // Anti-aliased colours (3x3 rays): a pixel's colour is then a smooth
    // function of where it looks, which bilinear sampling can follow; point
    // samples of the fine textures decorrelate within a pixel.
    cfg.samples = 3;
    cfg.seed = 21;
    let plan = synth::plan_sequence(&cfg, 0, Some(&poses)).unwrap();
    let (_, frames) = render_plan(&gpu, &cfg, &plan);
    let (w, h) = (cfg.width as usize, cfg.height as usize);
    let (mut warped_err, mut still_err, mut reversed_err, mut close, mut valid, mut moving) =
        (0.0, 0.0, 0.0, 0usize, 0usize, 0usize);
    for pair in 1..frames.len() {
        let flow = flow_of_pair(&cfg, &plan, &frames, pair);
        let (a, b) = (&frames[pair - 1].0, &frames[pair].0);
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                if !flow.valid[i] {
                    continue;
                }
                let (u, v) = (flow.u[i] as f64, flow.v[i] as f64);
                let diff = |c: [f64; 3]| {
                    (0..3)
                        .map(|ch| (c[ch] - a[i * 4 + ch] as f64).abs())
                        .sum::<f64>()
                        / 3.0
                };
                let e = diff(bilinear_rgb(b, w, h, x as f64 + u, y as f64 + v));
                warped_err += e;
                still_err += diff(bilinear_rgb(b, w, h, x as f64, y as f64));
                reversed_err += diff(bilinear_rgb(b, w, h, x as f64 - u, y as f64 - v));
                // Sensor grain is redrawn every frame (at most +-2.5 of 255);
                // 12 of 255 leaves room for it, fog and interpolation, and is
                // far below the contrast of the textures.
                close += (e <= 12.0) as usize;
                moving += (u.hypot(v) > 1.0) as usize;
                valid += 1;
            }
        }
    }
    let (warped, still, reversed) = (
        warped_err / valid as f64,
        still_err / valid as f64,
        reversed_err / valid as f64,
    );
    let share = close as f64 / valid as f64;
    eprintln!(
        "{valid} valid vectors ({moving} longer than 1 px): mean colour error {warped:.2} warped, {still:.2} unwarped, {reversed:.2} warped backwards; {:.1} % within 12/255",
        100.0 * share
    );
    assert!(
        valid > w * h * (frames.len() - 1) / 2,
        "only {valid} valid vectors"
    );
    assert!(
        moving > valid / 2,
        "the camera hardly moved: {moving} of {valid} vectors above 1 px"
    );
    assert!(warped < 0.5 * still && warped < 0.5 * reversed, "warping by the flow should bring colours much closer: {warped:.2} vs {still:.2} unwarped, {reversed:.2} backwards");
    assert!(
        share > 0.85,
        "only {:.1} % of valid pixels land on a matching colour",
        100.0 * share
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn bad_flow_files_are_refused_naming_the_file() {
    let dir = temp_dir("flow-bad-files");
    // An 8-bit RGB PNG.
    let eight = dir.join("eight_bit.png");
    image::RgbImage::from_pixel(5, 4, image::Rgb([128, 128, 1]))
        .save(&eight)
        .unwrap();
    let e = format!("{:#}", read_flow_png(&eight).unwrap_err());
    assert!(
        e.contains("eight_bit.png") && e.contains("16-bit RGB"),
        "{e}"
    );
    // A 16-bit grey PNG.
    let grey = dir.join("grey16.png");
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(5, 4, image::Luma([32768]))
        .save(&grey)
        .unwrap();
    let e = format!("{:#}", read_flow_png(&grey).unwrap_err());
    assert!(e.contains("grey16.png"), "{e}");
    // A 16-bit RGBA PNG (not KITTI's layout either).
    let rgba = dir.join("rgba16.png");
    image::ImageBuffer::<image::Rgba<u16>, Vec<u16>>::from_pixel(
        5,
        4,
        image::Rgba([32768, 32768, 1, 65535]),
    )
    .save(&rgba)
    .unwrap();
    assert!(format!("{:#}", read_flow_png(&rgba).unwrap_err()).contains("rgba16.png"));
    // A good file cut short.
    let mut f = FlowField::invalid(40, 24);
    for i in 0..f.u.len() {
        f.u[i] = (i % 17) as f32 * 0.37;
        f.v[i] = -((i % 5) as f32) * 1.5;
        f.valid[i] = i % 3 != 0;
    }
    let good = dir.join("000004.png");
    write_flow_png(&good, &f).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    let cut = dir.join("truncated.png");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = format!("{:#}", read_flow_png(&cut).unwrap_err());
    assert!(e.contains("truncated.png"), "{e}");
    // Not a PNG at all, and a missing file.
    let text = dir.join("notes.png");
    std::fs::write(&text, "not an image").unwrap();
    assert!(format!("{:#}", read_flow_png(&text).unwrap_err()).contains("notes.png"));
    assert!(
        format!("{:#}", read_flow_png(&dir.join("absent.png")).unwrap_err()).contains("absent.png")
    );
    // B = 0 is invalid whatever R and G say.
    let mut words = vec![0u16; 6];
    words[..3].copy_from_slice(&[32768 + 640, 32768, 0]);
    words[3..].copy_from_slice(&[32768 + 640, 32768 - 64, 1]);
    let hand = dir.join("hand.png");
    image::ImageBuffer::<image::Rgb<u16>, Vec<u16>>::from_raw(2, 1, words)
        .unwrap()
        .save(&hand)
        .unwrap();
    let g = read_flow_png(&hand).unwrap();
    assert_eq!(g.valid, vec![false, true]);
    assert_eq!((g.u[0], g.v[0], g.u[1], g.v[1]), (0.0, 0.0, 10.0, -1.0));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn synth_with_flow_end_to_end() {
    let root = temp_dir("flow-cli");
    let out = root.join("world");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_uvo"))
        .args([
            "synth",
            "--out",
            out.to_str().unwrap(),
            "--sequences",
            "2",
            "--frames",
            "6",
            "--size",
            "40x24",
            "--seed",
            "4",
            "--flow",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(stdout.contains("flow of 10 frame pairs"), "{stdout}");
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("synth.json")).unwrap()).unwrap();
    assert_eq!(json["config"]["flow"], true);
    assert!(json["flow"]["format"].as_str().unwrap().contains("16-bit"));
    let gpu = gpu();
    let mut cfg = SynthConfig::new(&out);
    cfg.sequences = 2;
    cfg.frames = Some(6);
    cfg.width = 40;
    cfg.height = 24;
    cfg.seed = 4;
    for (index, name) in ["00", "01"].iter().enumerate() {
        assert!(has_flow(&out, name));
        let dir = out.join("sequences").join(name).join("flow");
        let mut files: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        files.sort();
        assert_eq!(
            files,
            (1..6).map(|i| format!("{i:06}.png")).collect::<Vec<_>>(),
            "sequence {name}"
        );
        // The files hold what the flow code computes from the rendered depths.
        let plan = synth::plan_sequence(&cfg, index, None).unwrap();
        let (_, frames) = render_plan(&gpu, &cfg, &plan);
        let mut share = 0.0;
        for pair in 1..6 {
            let f = read_flow_png(&flow_path(&out, name, pair)).unwrap();
            assert_eq!((f.width, f.height), (40, 24));
            let expect = flow_of_pair(&cfg, &plan, &frames, pair);
            assert_eq!(f.valid, expect.valid, "sequence {name} pair {pair}");
            for i in 0..f.u.len() {
                assert!(
                    (f.u[i] - expect.u[i]).abs() <= 0.5 / 64.0 + 1e-5
                        && (f.v[i] - expect.v[i]).abs() <= 0.5 / 64.0 + 1e-5
                );
            }
            share += f.valid_share() / 5.0;
        }
        let recorded = json["sequences"][index]["flow_valid_share"]
            .as_f64()
            .unwrap();
        assert!(
            (recorded - share).abs() < 1e-9,
            "synth.json says {recorded}, files hold {share}"
        );
        eprintln!("sequence {name}: {:.1} % valid", 100.0 * share);
        // Sky and the image borders go; most of a street scene stays.
        assert!(
            share > 0.4 && share < 0.999,
            "sequence {name}: {:.1} % valid",
            100.0 * share
        );
    }
    // Without --flow: no flow folder, nothing about flow in synth.json.
    let plain = root.join("plain");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_uvo"))
        .args([
            "synth",
            "--out",
            plain.to_str().unwrap(),
            "--frames",
            "3",
            "--size",
            "40x24",
            "--seed",
            "4",
        ])
        .output()
        .unwrap();
    assert!(run.status.success());
    assert!(!has_flow(&plain, "00") && !plain.join("sequences/00/flow").exists());
    let text = std::fs::read_to_string(plain.join("synth.json")).unwrap();
    assert!(!text.contains("flow"), "{text}");
    let _ = std::fs::remove_dir_all(&root);
}
