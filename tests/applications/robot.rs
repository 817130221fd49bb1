//! On a robot (`uvo odometry`, `uvo::robot`): the ROS conventions against
//! Monte Carlo samples, the CDR bytes against hand-computed ones, the TUM and
//! ov_eval column layouts, the field-of-view rule and its refusal, and an end
//! to end run on frames of another size with their own intrinsics, read back
//! by the robotics tools themselves (evo, mcap + mcap-ros2-support, rosbags:
//! tests/robot_clients/check_outputs.py, which needs
//! `pip install evo mcap mcap-ros2-support rosbags`; without them this test FAILS).

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::path::{Path, PathBuf};
use std::process::Command;
use uvo::data::calib::{Calib, Intrinsics};
use uvo::lie::{se3, so3, Pose};
use uvo::robot::cdr::CDR_LE_HEADER;
use uvo::robot::field_of_view::{crop_for, Crop, View};
use uvo::robot::messages::{self, Header, Stamp, Transform};
use uvo::robot::ros_frame::{
    base_pose, body_twist, default_extrinsic, optical_to_body, orientation_covariance_in_body,
    pose_covariance, quaternion_xyzw, twist_covariance,
};
use uvo::robot::tum::{
    format_tum, format_tum_with_covariance, OV_EVAL_COLUMNS, OV_EVAL_HEADER, TUM_COLUMNS,
};
use uvo::robot::{camera_info, extrinsic, frame_folder, latency, schemas};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("uvo-robot-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

// ---------------------------------------------------------------- conventions

/// A full covariance with the given standard deviations and correlations.
fn covariance(sigma: [f64; 6], seed: u64) -> Matrix6<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let m: Matrix6<f64> = Matrix6::from_fn(|_, _| StandardNormal.sample(&mut rng));
    let corr = m * m.transpose() + Matrix6::identity() * 3.0;
    let d = Matrix6::from_diagonal(&Vector6::from_fn(|i, _| sigma[i] / corr[(i, i)].sqrt()));
    d * corr * d
}

/// `n` draws of `eps ~ N(0, cov)`.
fn draws(cov: &Matrix6<f64>, n: usize, seed: u64) -> Vec<Vector6<f64>> {
    let l = cov.cholesky().expect("positive definite").l();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| l * Vector6::from_fn(|_, _| StandardNormal.sample(&mut rng)))
        .collect()
}

fn second_moment(errors: &[Vector6<f64>]) -> Matrix6<f64> {
    errors
        .iter()
        .map(|e| e * e.transpose())
        .sum::<Matrix6<f64>>()
        / errors.len() as f64
}

fn relative(a: &Matrix6<f64>, b: &Matrix6<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

/// A mounting other than the default: turned and offset from base_link.
fn other_extrinsic() -> Pose {
    Pose::new(
        so3::exp(&Vector3::new(0.05, -0.1, 0.2)) * optical_to_body(),
        Vector3::new(0.4, -0.1, 0.3),
    )
}

const SAMPLES: usize = 100_000;

#[test]
fn pose_covariance_in_ros_convention_matches_monte_carlo() {
    let cov = covariance([0.05, 0.03, 0.08, 0.004, 0.006, 0.003], 1);
    let camera = Pose::new(
        so3::exp(&Vector3::new(0.1, -0.4, 0.05)),
        Vector3::new(3.0, -1.0, 12.0),
    );
    let eps = draws(&cov, SAMPLES, 2);
    for (name, ext) in [
        ("default", default_extrinsic()),
        ("offset", other_extrinsic()),
    ] {
        let formula = pose_covariance(&cov, &camera, &ext);
        let base = base_pose(&camera, &ext);
        // Perturbed in uvo's convention, measured in ROS's: position error in
        // odom, rotation error about odom's fixed axes, and (ov_eval) about
        // base_link's axes.
        let mut errors = Vec::with_capacity(SAMPLES);
        let mut body = Vec::with_capacity(SAMPLES);
        for e in &eps {
            let b = base_pose(&(se3::exp(e) * camera), &ext);
            let fixed = so3::log(&(b.r * base.r.transpose()));
            errors.push(se3::join(&(b.t - base.t), &fixed));
            let local = so3::log(&(base.r.transpose() * b.r));
            body.push(se3::join(&Vector3::zeros(), &local));
        }
        let empirical = second_moment(&errors);
        let err = relative(&empirical, &formula);
        println!("pose covariance, {name} extrinsic: Monte Carlo vs formula {err:.4}");
        assert!(err < 0.015, "{name}: {err}\n{empirical}\n{formula}");
        // Leaving out the position-rotation coupling A is far off.
        let naive = ext.adjoint() * cov * ext.adjoint().transpose();
        assert!(relative(&empirical, &naive) > 10.0 * err);
        let body_emp = second_moment(&body).fixed_view::<3, 3>(3, 3).into_owned();
        let body_formula = orientation_covariance_in_body(&formula, &base);
        let body_err = (body_emp - body_formula).norm() / body_formula.norm();
        assert!(
            body_err < 0.015,
            "{name}: ov_eval orientation block {body_err}"
        );
    }
    // With the default extrinsic it is the issue's S_ros = B A S A^T B^T,
    // A = [[I, -[t]x], [0, I]] (t the camera position), B = diag(R_c, R_c).
    let mut a = Matrix6::identity();
    a.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-so3::hat(&camera.t)));
    let mut b = Matrix6::zeros();
    b.fixed_view_mut::<3, 3>(0, 0).copy_from(&optical_to_body());
    b.fixed_view_mut::<3, 3>(3, 3).copy_from(&optical_to_body());
    let issue = b * a * cov * a.transpose() * b.transpose();
    let ours = pose_covariance(&cov, &camera, &default_extrinsic());
    assert!(relative(&ours, &issue) < 1e-12);
}

#[test]
fn twist_covariance_matches_monte_carlo() {
    let dt = 0.1;
    let cov = covariance([0.01, 0.01, 0.015, 0.02, 0.015, 0.01], 3);
    let step = Pose::new(
        so3::exp(&Vector3::new(0.02, 0.1, -0.01)),
        Vector3::new(0.1, -0.05, 1.5),
    );
    let eps = draws(&cov, SAMPLES, 4);
    for (name, ext) in [
        ("default", default_extrinsic()),
        ("offset", other_extrinsic()),
    ] {
        let twist = body_twist(&step, &ext, dt);
        let formula = twist_covariance(&cov, &step, &ext, dt);
        let errors: Vec<Vector6<f64>> = eps
            .iter()
            .map(|e| body_twist(&(se3::exp(e) * step), &ext, dt) - twist)
            .collect();
        let empirical = second_moment(&errors);
        let err = relative(&empirical, &formula);
        let naive = ext.adjoint() * cov * ext.adjoint().transpose() / (dt * dt);
        let naive_err = relative(&empirical, &naive);
        println!("twist covariance, {name}: formula {err:.4}, without J_l^-1 {naive_err:.4}");
        assert!(err < 0.015, "{name}: {err}");
        assert!(naive_err > 5.0 * err, "{name}: {naive_err} vs {err}");
    }
    // The twist is the step's motion in base_link: x forward for a camera moving along z.
    let forward = body_twist(
        &Pose::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 2.0)),
        &default_extrinsic(),
        0.5,
    );
    assert!((forward - Vector6::new(4.0, 0.0, 0.0, 0.0, 0.0, 0.0)).norm() < 1e-12);
}

#[test]
fn default_axes_are_rep_103() {
    // A camera looking forward: its z is base_link's x, its x (right) is -y, its y (down) is -z.
    let r = optical_to_body();
    assert_eq!(r * Vector3::z(), Vector3::x());
    assert_eq!(r * Vector3::x(), -Vector3::y());
    assert_eq!(r * Vector3::y(), -Vector3::z());
    assert_eq!(
        quaternion_xyzw(&r),
        [-0.5, 0.5, -0.5, 0.5],
        "static_transform_publisher's optical-frame quaternion"
    );
    assert_eq!(
        extrinsic::parse(Some("0,0,0,-0.5,0.5,-0.5,0.5")).unwrap(),
        default_extrinsic()
    );
    let e = extrinsic::parse(Some("0.1,0,0.2,0,0,0,2"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("length is 2"), "{e}");
    let e = extrinsic::parse(Some("1,2,3")).unwrap_err().to_string();
    assert!(e.contains("expected 7 numbers"), "{e}");
}

// ---------------------------------------------------------------- CDR

fn le32(v: u32) -> Vec<u8> {
    v.to_le_bytes().to_vec()
}

fn f64s(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

#[test]
fn cdr_of_a_small_message_is_byte_exact() {
    let stamp = Stamp {
        sec: 7,
        nanosec: 500,
    };
    let pose = Pose::new(Matrix3::identity(), Vector3::new(1.0, -2.0, 0.5));
    let cov: [f64; 36] = std::array::from_fn(|i| i as f64);
    let got = messages::pose_with_covariance_stamped(
        &Header {
            stamp,
            frame_id: "odom",
        },
        &pose,
        &cov,
    );
    // Offsets count from after the 4-byte header: sec at 0, nanosec at 4, the
    // string's length at 8, "odom\0" at 12..17, padding to 24 for the first
    // float64, then 3 + 4 + 36 float64.
    let mut want = vec![0x00, 0x01, 0x00, 0x00];
    want.extend(le32(7));
    want.extend(le32(500));
    want.extend(le32(5));
    want.extend(b"odom\0");
    want.extend([0u8; 7]);
    want.extend(f64s(&[1.0, -2.0, 0.5, 0.0, 0.0, 0.0, 1.0]));
    want.extend(f64s(&cov));
    assert_eq!(&want[..4], &CDR_LE_HEADER);
    assert_eq!(got, want);
    assert_eq!(got.len(), 4 + 24 + 43 * 8);

    // A sequence of one transform: count at 0, header at 4, the strings'
    // ends decide the padding (child "cam\0" ends at 28: no pad before 32).
    let got = messages::tf_message(&[Transform {
        header: Header {
            stamp,
            frame_id: "base",
        },
        child_frame_id: "cam",
        pose,
    }]);
    let mut want = vec![0x00, 0x01, 0x00, 0x00];
    want.extend(le32(1));
    want.extend(le32(7));
    want.extend(le32(500));
    want.extend(le32(5));
    want.extend(b"base\0");
    want.extend([0u8; 3]); // 21 -> 24 for the next uint32
    want.extend(le32(4));
    want.extend(b"cam\0"); // 28..32: already 8-aligned
    want.extend(f64s(&[1.0, -2.0, 0.5, 0.0, 0.0, 0.0, 1.0]));
    assert_eq!(got, want);

    // Odometry: header, child_frame_id, pose with covariance, twist with covariance.
    let twist = Vector6::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0);
    let got = messages::odometry(
        &Header {
            stamp,
            frame_id: "o",
        },
        "b",
        &pose,
        &cov,
        &twist,
        &cov,
    );
    let mut want = vec![0x00, 0x01, 0x00, 0x00];
    want.extend(le32(7));
    want.extend(le32(500));
    want.extend(le32(2));
    want.extend(b"o\0"); // 12..14
    want.extend([0u8; 2]);
    want.extend(le32(2));
    want.extend(b"b\0"); // 20..22
    want.extend([0u8; 2]); // to 24
    want.extend(f64s(&[1.0, -2.0, 0.5, 0.0, 0.0, 0.0, 1.0]));
    want.extend(f64s(&cov));
    want.extend(f64s(twist.as_slice()));
    want.extend(f64s(&cov));
    assert_eq!(got, want);
}

#[test]
fn stamps_are_nanoseconds() {
    let s = Stamp::from_seconds(1.25).unwrap();
    assert_eq!(
        s,
        Stamp {
            sec: 1,
            nanosec: 250_000_000
        }
    );
    assert_eq!(s.nanoseconds(), 1_250_000_000);
    assert_eq!(
        Stamp::from_seconds(2.9999999999).unwrap(),
        Stamp { sec: 3, nanosec: 0 }
    );
    assert!(Stamp::from_seconds(-0.1).is_err());
}

#[test]
fn schemas_are_concatenated_msg_files() {
    for schema in [
        schemas::odometry(),
        schemas::pose_with_covariance_stamped(),
        schemas::tf_message(),
    ] {
        let parts: Vec<&str> = schema.text.split(schemas::SEPARATOR).collect();
        assert!(!parts[0].contains("MSG:"), "{}", schema.name);
        assert_eq!(schemas::SEPARATOR.len(), 80);
        let mut defined = vec!["builtin_interfaces/Time".to_string()];
        for p in &parts[1..] {
            let name = p
                .strip_prefix("\nMSG: ")
                .and_then(|r| r.lines().next())
                .unwrap_or_else(|| panic!("{}: {p:?}", schema.name));
            let (pkg, ty) = name.split_once("/msg/").expect("package/msg/Type");
            defined.push(format!("{pkg}/{ty}"));
        }
        // Every complex field type is defined in the schema.
        for (k, p) in parts.iter().enumerate() {
            let pkg = if k == 0 {
                schema.name.split('/').next().unwrap().to_string()
            } else {
                p.trim_start_matches("\nMSG: ")
                    .split('/')
                    .next()
                    .unwrap()
                    .to_string()
            };
            for line in p
                .lines()
                .filter(|l| !l.starts_with("MSG:") && !l.is_empty())
            {
                let ty = line.split_whitespace().next().unwrap();
                let ty = ty.split('[').next().unwrap();
                if ty.chars().next().unwrap().is_lowercase() && !ty.contains('/') {
                    continue; // a primitive
                }
                let full = if ty.contains('/') {
                    ty.to_string()
                } else {
                    format!("{pkg}/{ty}")
                };
                assert!(
                    defined.contains(&full),
                    "{}: {full} not defined",
                    schema.name
                );
            }
        }
    }
}

// ---------------------------------------------------------------- TUM / ov_eval

#[test]
fn tum_files_have_evos_and_ov_evals_columns() {
    let poses = vec![
        Pose::identity(),
        Pose::new(
            so3::exp(&Vector3::new(0.1, 0.2, -0.3)),
            Vector3::new(1.0, -1e-7, 123.456),
        ),
    ];
    let times = [0.0, 0.1];
    let tum = format_tum(&times, &poses);
    for line in tum.lines() {
        let cols: Vec<&str> = line.split(' ').collect();
        assert_eq!(cols.len(), TUM_COLUMNS, "{line:?}");
        assert!(cols.iter().all(|c| c.parse::<f64>().is_ok()), "{line:?}");
    }
    assert_eq!(TUM_COLUMNS, 8);
    // Lossless: the position reads back to the same f64.
    let second: Vec<f64> = tum
        .lines()
        .nth(1)
        .unwrap()
        .split(' ')
        .map(|c| c.parse().unwrap())
        .collect();
    assert_eq!(second[0], 0.1);
    assert_eq!([second[1], second[2], second[3]], [1.0, -1e-7, 123.456]);

    let cov = vec![
        Matrix6::zeros(),
        covariance([0.1, 0.2, 0.3, 0.01, 0.02, 0.03], 5),
    ];
    let text = format_tum_with_covariance(&times, &poses, &cov);
    let mut lines = text.lines();
    // ov_eval's recorder writes exactly this header (ov_eval/src/utils/Recorder.h).
    assert_eq!(lines.next().unwrap(), OV_EVAL_HEADER);
    assert_eq!(
        OV_EVAL_HEADER,
        "# timestamp(s) tx ty tz qx qy qz qw Pr11 Pr12 Pr13 Pr22 Pr23 Pr33 Pt11 Pt12 Pt13 Pt22 Pt23 Pt33"
    );
    for (i, line) in lines.enumerate() {
        let cols: Vec<f64> = line.split(' ').map(|c| c.parse().unwrap()).collect();
        assert_eq!(cols.len(), OV_EVAL_COLUMNS);
        assert_eq!(
            line.split(' ').take(8).collect::<Vec<_>>().join(" "),
            tum.lines().nth(i).unwrap()
        );
        // Orientation block (in base_link's axes) first, then position.
        let ori = orientation_covariance_in_body(&cov[i], &poses[i]);
        assert_eq!(
            cols[8..14],
            [
                ori[(0, 0)],
                ori[(0, 1)],
                ori[(0, 2)],
                ori[(1, 1)],
                ori[(1, 2)],
                ori[(2, 2)]
            ]
        );
        let p = &cov[i];
        assert_eq!(
            cols[14..20],
            [
                p[(0, 0)],
                p[(0, 1)],
                p[(0, 2)],
                p[(1, 1)],
                p[(1, 2)],
                p[(2, 2)]
            ]
        );
    }
}

// ---------------------------------------------------------------- field of view

#[test]
fn the_crop_shows_the_trained_view_and_a_narrow_camera_is_refused() {
    let trained = View::trained();
    let (h, v) = trained.degrees();
    assert!(
        (h - 81.6).abs() < 0.05 && (v - 29.3).abs() < 0.05,
        "{h} x {v}"
    );
    // A KITTI-like camera at any size: the whole frame.
    for (w, hh) in [(1241, 376), (208, 64), (72, 24)] {
        let k = Intrinsics::kitti_scaled(w, hh);
        assert_eq!(
            crop_for(&k, w, hh, &trained).unwrap(),
            Crop {
                x: 0,
                y: 0,
                width: w,
                height: hh
            },
            "{w}x{hh}"
        );
    }
    // The same camera inside a bigger frame: the crop finds it.
    let k = Intrinsics::kitti_scaled(72, 24);
    let wider = Intrinsics {
        cx: k.cx + 9.0,
        cy: k.cy + 5.0,
        ..k
    };
    assert_eq!(
        crop_for(&wider, 90, 34, &trained).unwrap(),
        Crop {
            x: 9,
            y: 5,
            width: 72,
            height: 24
        }
    );
    // A 640x480 camera with a 90 x 74 deg view: the middle band, rows by the vertical angle.
    let vga = Intrinsics {
        fx: 320.0,
        fy: 320.0,
        cx: 319.5,
        cy: 239.5,
    };
    let c = crop_for(&vga, 640, 480, &trained).unwrap();
    let want_x0 = (319.5 + 320.0 * trained.left + 0.5).round() as u32;
    let want_y1 = (239.5 + 320.0 * trained.bottom + 0.5).round() as u32;
    assert_eq!((c.x, c.y + c.height), (want_x0, want_y1));
    assert!(c.width > 540 && c.width < 640 && c.height < 200, "{c:?}");
    // A narrow camera (60 deg across) cannot show 81.6 deg: refused, naming both views.
    let narrow = Intrinsics {
        fx: 554.3,
        fy: 554.3,
        cx: 319.5,
        cy: 239.5,
    };
    let e = crop_for(&narrow, 640, 480, &trained)
        .unwrap_err()
        .to_string();
    assert!(e.contains("cannot cover"), "{e}");
    assert!(
        e.contains(&View::of_camera(&narrow, 640, 480).describe()),
        "{e}"
    );
    assert!(e.contains(&trained.describe()), "{e}");
    assert!(e.contains("81.6 x 29.3 deg"), "{e}");
}

#[test]
fn camera_info_yaml_in_both_layouts() {
    let calibration = "image_width: 640\nimage_height: 480\ncamera_name: front\n\
        camera_matrix:\n  rows: 3\n  cols: 3\n  data: [500.0, 0.0, 320.0, 0.0, 501.0, 240.0, 0.0, 0.0, 1.0]\n\
        distortion_model: plumb_bob\n\
        distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [-0.2, 0.05, 0.0, 0.0, 0.0]\n\
        projection_matrix:\n  rows: 3\n  cols: 4\n  data: [480.5, 0, 321.5, 0, 0, 482, 238.25, 0, 0, 0, 1, 0]\n";
    let info = camera_info::parse(calibration, Path::new("front.yaml")).unwrap();
    assert_eq!(info.matrix, "P");
    assert_eq!(
        info.intrinsics,
        Intrinsics {
            fx: 480.5,
            fy: 482.0,
            cx: 321.5,
            cy: 238.25
        }
    );
    assert_eq!(info.size, Some((640, 480)));
    // `ros2 topic echo --once /camera_info`, no distortion, P all zero: K.
    let echoed = "header:\n  stamp:\n    sec: 0\n    nanosec: 0\n  frame_id: cam\nheight: 480\nwidth: 640\n\
        distortion_model: plumb_bob\nd: []\nk:\n- 500.0\n- 0.0\n- 320.0\n- 0.0\n- 500.0\n- 240.0\n- 0.0\n- 0.0\n- 1.0\n\
        p:\n- 0.0\n- 0.0\n- 0.0\n- 0.0\n- 0.0\n- 0.0\n- 0.0\n- 0.0\n- 0.0\n- 0.0\n- 0.0\n- 0.0\n";
    let info = camera_info::parse(echoed, Path::new("echo.yaml")).unwrap();
    assert_eq!(info.matrix, "K");
    assert_eq!(info.intrinsics.fx, 500.0);
    assert_eq!(info.intrinsics.cy, 240.0);
    // Distorted with no P: refused, naming the file.
    let raw = "camera_matrix:\n  data: [500, 0, 320, 0, 500, 240, 0, 0, 1]\n\
        distortion_coefficients:\n  data: [-0.2, 0.05, 0, 0, 0]\n";
    let e = camera_info::parse(raw, Path::new("raw.yaml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("raw.yaml") && e.contains("rectified"), "{e}");
    let e = camera_info::parse(
        "camera_matrix:\n  data: [500, 0, x]\n",
        Path::new("bad.yaml"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("bad.yaml") && e.contains("entry 3"), "{e}");
}

#[test]
fn latency_median_and_p99() {
    let l = latency::summarise(&[5.0, 1.0, 3.0, 2.0]).unwrap();
    assert_eq!((l.median_ms, l.p99_ms), (2.5, 5.0));
    let many: Vec<f64> = (1..=200).map(|i| i as f64).collect();
    let l = latency::summarise(&many).unwrap();
    assert_eq!((l.median_ms, l.p99_ms), (100.5, 198.0));
    assert!(latency::summarise(&[]).is_none());
}

#[test]
fn frame_folders_read_png_and_jpeg_in_number_order_and_refuse_a_size_change() {
    let dir = temp_dir("folder");
    let img = image::RgbImage::from_fn(30, 20, |x, y| image::Rgb([x as u8 * 8, y as u8 * 12, 99]));
    img.save(dir.join("2.jpg")).unwrap();
    img.save(dir.join("10.png")).unwrap();
    img.save(dir.join("1.PNG")).unwrap();
    std::fs::write(dir.join("notes.txt"), "not a frame").unwrap();
    let f = frame_folder::open(&dir).unwrap();
    let names: Vec<String> = f
        .frames
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["1.PNG", "2.jpg", "10.png"]);
    assert_eq!((f.width, f.height), (30, 20));
    let jpeg = frame_folder::load(&f.frames[1], 30, 20).unwrap();
    assert_eq!(jpeg.dimensions(), (30, 20));
    image::RgbImage::new(31, 20)
        .save(dir.join("11.png"))
        .unwrap();
    let e = frame_folder::open(&dir).err().unwrap().to_string();
    assert!(e.contains("11.png") && e.contains("31x20"), "{e}");
    std::fs::remove_file(dir.join("11.png")).unwrap();
    std::fs::write(dir.join("12.png"), b"not a png").unwrap();
    let e = frame_folder::open(&dir).err().unwrap().to_string();
    assert!(e.contains("12.png"), "{e}");
}

// ---------------------------------------------------------------- end to end

fn uvo(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_uvo"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A world at 72x24 (the micro network takes 40x24), 12 frames.
fn world(root: &Path) -> PathBuf {
    let gpu = uvo::gpu::Gpu::shared().unwrap();
    let mut cfg = uvo::data::synth::SynthConfig::new(root);
    cfg.sequences = 1;
    cfg.frames = Some(12);
    cfg.width = 72;
    cfg.height = 24;
    cfg.seed = 29;
    uvo::data::synth::generate(&gpu, &cfg, |_| {}).unwrap();
    root.join("sequences/00")
}

/// The frames of `from` inside a 90x34 canvas of noise, 9 columns and 5 rows in.
fn padded_frames(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    let folder = frame_folder::open(from).unwrap();
    for (i, f) in folder.frames.iter().enumerate() {
        let img = image::open(f).unwrap().to_rgb8();
        let mut canvas = image::RgbImage::from_fn(90, 34, |x, y| {
            let v = ((x * 31 + y * 17 + i as u32 * 7) % 251) as u8;
            image::Rgb([v, v / 2, 255 - v])
        });
        image::imageops::replace(&mut canvas, &img, 9, 5);
        canvas.save(to.join(format!("frame_{i:04}.png"))).unwrap();
    }
}

fn ate_of_uvo_eval(gt: &Path, est: &Path) -> f64 {
    let (ok, out, err) = uvo(&[
        "eval",
        "--gt",
        s(gt),
        "--est",
        s(est),
        "--align",
        "se3",
        "--json",
    ]);
    assert!(ok, "{out}{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    v["sequences"][0]["ate_rmse_m"].as_f64().unwrap()
}

#[test]
fn odometry_on_another_camera_is_read_back_by_evo_and_the_ros2_bag_readers() {
    let root = temp_dir("e2e");
    let seq = world(&root.join("world"));
    let ck = root.join("micro.safetensors");
    let (ok, out, err) = uvo(&["init", "--preset", "micro", "--seed", "3", "--out", s(&ck)]);
    assert!(ok, "{out}{err}");

    // The world as KITTI lays it out: calib.txt and times.txt found beside image_2.
    let plain = root.join("plain");
    let (ok, out, err) = uvo(&[
        "odometry",
        "--frames",
        s(&seq.join("image_2")),
        "--checkpoint",
        s(&ck),
        "--out",
        s(&plain),
    ]);
    assert!(ok, "{out}{err}");
    assert!(out.contains("columns 0..72, rows 0..24"), "{out}");

    // Another camera: the same view inside bigger frames, its own intrinsics.
    let frames = root.join("camera");
    padded_frames(&seq.join("image_2"), &frames);
    let k = Calib::read(&seq.join("calib.txt")).unwrap().intrinsics(2);
    let intrinsics = format!("{},{},{},{}", k.fx, k.fy, k.cx + 9.0, k.cy + 5.0);
    let times = seq.join("times.txt");
    let out_dir = root.join("out");
    let (ok, out, err) = uvo(&[
        "odometry",
        "--frames",
        s(&frames),
        "--checkpoint",
        s(&ck),
        "--out",
        s(&out_dir),
        "--intrinsics",
        &intrinsics,
        "--times",
        s(&times),
    ]);
    assert!(ok, "{out}{err}");
    println!("{out}");
    assert!(out.contains("12 frames of 90x34"), "{out}");
    assert!(out.contains("columns 9..81, rows 5..29"), "{out}");
    assert!(out.contains("median") && out.contains("p99"), "{out}");
    for f in [
        "poses.txt",
        "step_cov.txt",
        "global_cov.txt",
        "poses.tum",
        "poses_cov.tum",
        "odometry.mcap",
        "manifest.json",
    ] {
        assert!(out_dir.join(f).is_file(), "{f} missing");
    }
    // The crop shows the network exactly what the plain frames did.
    for f in [
        "poses.txt",
        "step_cov.txt",
        "global_cov.txt",
        "poses.tum",
        "poses_cov.tum",
    ] {
        assert_eq!(
            std::fs::read(out_dir.join(f)).unwrap(),
            std::fs::read(plain.join(f)).unwrap(),
            "{f}"
        );
    }
    let lines = |f: &str| {
        std::fs::read_to_string(out_dir.join(f))
            .unwrap()
            .lines()
            .count()
    };
    assert_eq!(
        (
            lines("poses.txt"),
            lines("step_cov.txt"),
            lines("global_cov.txt")
        ),
        (12, 11, 12)
    );
    assert_eq!((lines("poses.tum"), lines("poses_cov.tum")), (12, 13));

    // The real clients.
    let gt = root.join("world/poses/00.txt");
    let checker =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/robot_clients/check_outputs.py");
    let run = Command::new("python3")
        .args([
            s(&checker),
            "--out",
            s(&out_dir),
            "--gt",
            s(&gt),
            "--times",
            s(&times),
        ])
        .output()
        .expect("python3 runs (tests/robot_clients/check_outputs.py needs it)");
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        run.status.code() != Some(3),
        "the robotics clients are not installed: {stderr}"
    );
    assert!(
        run.status.success(),
        "the clients disagree with uvo:\n{stdout}\n{stderr}"
    );
    println!("{stdout}");
    let report: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    let evo = report["evo_ape_rmse"].as_f64().unwrap();
    let ours = ate_of_uvo_eval(&gt, &out_dir.join("poses.txt"));
    println!("ATE: evo_ape (SE(3)-aligned) {evo:.9} m, uvo eval --align se3 {ours:.9} m");
    assert!(
        (evo - ours).abs() <= 1e-6 * ours.max(1e-3),
        "evo {evo} vs uvo {ours}"
    );

    // A refused run into the same folder leaves every file of the last one as it was.
    let contents = |dir: &Path| -> Vec<(PathBuf, Vec<u8>)> {
        let mut v: Vec<(PathBuf, Vec<u8>)> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| {
                let p = e.unwrap().path();
                let bytes = std::fs::read(&p).unwrap();
                (p, bytes)
            })
            .collect();
        v.sort();
        v
    };
    let before = contents(&out_dir);
    let narrow = format!(
        "{},{},{},{}",
        2.0 * k.fx,
        2.0 * k.fy,
        k.cx + 9.0,
        k.cy + 5.0
    );
    let (ok, _, err) = uvo(&[
        "odometry",
        "--frames",
        s(&frames),
        "--checkpoint",
        s(&ck),
        "--out",
        s(&out_dir),
        "--intrinsics",
        &narrow,
        "--times",
        s(&times),
    ]);
    assert!(!ok && err.contains("cannot cover"), "{err}");
    assert!(
        before == contents(&out_dir),
        "a refused run changed the output folder"
    );
}

#[test]
fn odometry_refuses_bad_frames_and_cameras_by_name_and_writes_nothing() {
    let root = temp_dir("refuse");
    let frames = root.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    let img = image::RgbImage::from_fn(72, 24, |x, y| {
        image::Rgb([(x * 3) as u8, (y * 9) as u8, 60])
    });
    for i in 0..4 {
        img.save(frames.join(format!("{i:06}.png"))).unwrap();
    }
    let k = Intrinsics::kitti_scaled(72, 24);
    let good = format!("{},{},{},{}", k.fx, k.fy, k.cx, k.cy);
    let out = root.join("out");
    let run = |intrinsics: &str, extra: &[&str]| {
        let mut args = vec![
            "odometry",
            "--frames",
            s(&frames),
            "--out",
            s(&out),
            "--intrinsics",
            intrinsics,
            "--checkpoint",
            "no-such-checkpoint.safetensors",
        ];
        args.extend_from_slice(extra);
        uvo(&args)
    };
    // A narrow camera: both fields of view named.
    let narrow = format!("{},{},{},{}", k.fx * 2.0, k.fy * 2.0, k.cx, k.cy);
    let (ok, _, err) = run(&narrow, &["--fps", "10"]);
    assert!(!ok);
    assert!(
        err.contains("cannot cover") && err.contains("81.6 x 29.3 deg"),
        "{err}"
    );
    // No times.
    let (ok, _, err) = run(&good, &[]);
    assert!(!ok && err.contains("--fps"), "{err}");
    // A frame of another size in mid-sequence.
    image::RgbImage::new(70, 24)
        .save(frames.join("000002.png"))
        .unwrap();
    let (ok, _, err) = run(&good, &["--fps", "10"]);
    assert!(
        !ok && err.contains("000002.png") && err.contains("70x24"),
        "{err}"
    );
    // An unreadable frame.
    std::fs::write(frames.join("000002.png"), b"\x89PNG but not really").unwrap();
    let (ok, _, err) = run(&good, &["--fps", "10"]);
    assert!(!ok && err.contains("000002.png"), "{err}");
    // Everything else right, the checkpoint missing: refused by its option.
    img.save(frames.join("000002.png")).unwrap();
    let (ok, _, err) = run(&good, &["--fps", "10"]);
    assert!(!ok && err.contains("--checkpoint"), "{err}");
    assert!(!out.exists(), "a refused run wrote {}", out.display());
}
