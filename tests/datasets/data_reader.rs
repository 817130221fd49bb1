//! The KITTI reader: bad inputs give errors naming the file (and line),
//! never a panic; sequences without poses stay readable; the frame cache
//! is used and rebuilt when the source or the size changes.

use crate::data_support;
use data_support::{temp_dir, write_sequence};
use uvo::data::cache::{cache_path, load_frames, CachePolicy};
use uvo::data::frames::{normalise_into, FLOWNET_MEAN};
use uvo::data::kitti::{Camera, KittiSequence};
use uvo::data::sampler::{SamplerConfig, WindowSource};

fn err_text<T>(r: anyhow::Result<T>) -> String {
    match r {
        Ok(_) => panic!("expected an error"),
        Err(e) => format!("{e:#}"),
    }
}

#[test]
fn reads_what_was_written() {
    let root = temp_dir("reader-ok");
    let poses = write_sequence(&root, "00", 5, 20, 12, 1);
    let seq = KittiSequence::open(&root, "00", Camera::LeftColour).unwrap();
    assert_eq!((seq.len(), seq.width, seq.height), (5, 20, 12));
    let read = seq.poses.as_ref().unwrap();
    for (a, b) in read.iter().zip(&poses) {
        assert!((a.t - b.t).norm() < 1e-7 && (a.r - b.r).norm() < 1e-7);
    }
    assert_eq!(seq.times.as_ref().unwrap()[3], 0.3);
    assert!(seq.calib.is_some());
    let rel = seq.relative_poses().unwrap();
    assert_eq!(rel.len(), 4);
}

#[test]
fn missing_image_names_the_file() {
    let root = temp_dir("reader-missing");
    write_sequence(&root, "00", 5, 8, 8, 2);
    std::fs::remove_file(root.join("sequences/00/image_2/000002.png")).unwrap();
    let e = err_text(KittiSequence::open(&root, "00", Camera::LeftColour));
    assert!(e.contains("000002.png") && e.contains("missing"), "{e}");
}

#[test]
fn missing_sequence_and_camera_folder_are_errors() {
    let root = temp_dir("reader-noseq");
    write_sequence(&root, "00", 3, 8, 8, 3);
    let e = err_text(KittiSequence::open(&root, "07", Camera::LeftColour));
    assert!(e.contains("sequences/07"), "{e}");
    let e = err_text(KittiSequence::open(&root, "00", Camera::LeftGrey));
    assert!(e.contains("image_0"), "{e}");
}

#[test]
fn unreadable_image_names_the_file() {
    let root = temp_dir("reader-garbage");
    write_sequence(&root, "00", 4, 8, 8, 4);
    std::fs::write(
        root.join("sequences/00/image_2/000001.png"),
        b"not a png at all",
    )
    .unwrap();
    let seq = KittiSequence::open(&root, "00", Camera::LeftColour).unwrap();
    let e = err_text(load_frames(&seq, 8, 8, &CachePolicy::Off));
    assert!(
        e.contains("000001.png") && e.contains("cannot decode"),
        "{e}"
    );
}

#[test]
fn differently_sized_image_names_the_file() {
    let root = temp_dir("reader-size");
    write_sequence(&root, "00", 4, 10, 6, 5);
    image::RgbImage::new(11, 6)
        .save(root.join("sequences/00/image_2/000003.png"))
        .unwrap();
    let seq = KittiSequence::open(&root, "00", Camera::LeftColour).unwrap();
    let e = err_text(load_frames(&seq, 10, 6, &CachePolicy::Off));
    assert!(
        e.contains("000003.png") && e.contains("11x6") && e.contains("10x6"),
        "{e}"
    );
}

#[test]
fn short_pose_file_names_the_file() {
    let root = temp_dir("reader-short");
    write_sequence(&root, "00", 5, 8, 8, 6);
    let path = root.join("poses/00.txt");
    let text = std::fs::read_to_string(&path).unwrap();
    let short: String = text.lines().take(4).map(|l| format!("{l}\n")).collect();
    std::fs::write(&path, short).unwrap();
    let e = err_text(KittiSequence::open(&root, "00", Camera::LeftColour));
    assert!(
        e.contains("poses/00.txt") && e.contains("4 poses for 5 images"),
        "{e}"
    );
}

#[test]
fn nan_and_malformed_pose_lines_name_file_and_line() {
    let root = temp_dir("reader-nan");
    write_sequence(&root, "00", 5, 8, 8, 7);
    let path = root.join("poses/00.txt");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let good = lines.clone();
    let mut fields: Vec<&str> = good[2].split_whitespace().collect();
    fields[3] = "NaN";
    lines[2] = fields.join(" ");
    std::fs::write(&path, lines.join("\n")).unwrap();
    let e = err_text(KittiSequence::open(&root, "00", Camera::LeftColour));
    assert!(e.contains("00.txt:3"), "{e}");

    let mut lines = good.clone();
    let fields: Vec<&str> = good[1].split_whitespace().take(11).collect();
    lines[1] = fields.join(" ");
    std::fs::write(&path, lines.join("\n")).unwrap();
    let e = err_text(KittiSequence::open(&root, "00", Camera::LeftColour));
    assert!(e.contains("00.txt:2") && e.contains("expected 12"), "{e}");

    let mut lines = good.clone();
    lines[4] = lines[4].replacen(' ', " x", 1);
    std::fs::write(&path, lines.join("\n")).unwrap();
    let e = err_text(KittiSequence::open(&root, "00", Camera::LeftColour));
    assert!(e.contains("00.txt:5") && e.contains("not a number"), "{e}");
}

#[test]
fn malformed_times_and_calib_name_file_and_line() {
    let root = temp_dir("reader-times");
    write_sequence(&root, "00", 3, 8, 8, 8);
    std::fs::write(root.join("sequences/00/times.txt"), "0.0\n0.1 0.2\n0.3\n").unwrap();
    let e = err_text(KittiSequence::open(&root, "00", Camera::LeftColour));
    assert!(e.contains("times.txt:2"), "{e}");
    std::fs::write(root.join("sequences/00/times.txt"), "0.0\n0.1\n").unwrap();
    let e = err_text(KittiSequence::open(&root, "00", Camera::LeftColour));
    assert!(
        e.contains("times.txt") && e.contains("2 time stamps for 3 images"),
        "{e}"
    );
    std::fs::remove_file(root.join("sequences/00/times.txt")).unwrap();
    std::fs::write(root.join("sequences/00/calib.txt"), "P0: 1 2 3\n").unwrap();
    let e = err_text(KittiSequence::open(&root, "00", Camera::LeftColour));
    assert!(e.contains("calib.txt:1") && e.contains("P0"), "{e}");
}

#[test]
fn sequence_without_poses_reads_for_inference_but_not_training() {
    let root = temp_dir("reader-noposes");
    write_sequence(&root, "11", 4, 8, 8, 9);
    std::fs::remove_file(root.join("poses/11.txt")).unwrap();
    let seq = KittiSequence::open(&root, "11", Camera::LeftColour).unwrap();
    assert!(seq.poses.is_none());
    assert_eq!(
        load_frames(&seq, 8, 8, &CachePolicy::Off).unwrap().frames,
        4
    );
    let e = err_text(seq.relative_poses());
    assert!(e.contains("poses/11.txt"), "{e}");
    let cfg = SamplerConfig {
        seq_len: 2,
        batch: 1,
        ..SamplerConfig::default()
    };
    let e = err_text(WindowSource::load(
        &root,
        &["11".into()],
        Camera::LeftColour,
        8,
        8,
        &CachePolicy::Off,
        cfg,
    ));
    assert!(e.contains("poses/11.txt"), "{e}");
}

#[test]
fn cache_is_used_and_rebuilt_on_change() {
    let root = temp_dir("reader-cache");
    write_sequence(&root, "00", 3, 12, 8, 10);
    let seq = KittiSequence::open(&root, "00", Camera::LeftColour).unwrap();
    let policy = CachePolicy::InSequence;
    let first = load_frames(&seq, 6, 4, &policy).unwrap();
    let file = cache_path(&seq, &policy, 6, 4).unwrap();
    assert!(file.exists(), "cache written at {}", file.display());
    // A cache whose pixels were tampered with but whose header matches is
    // trusted (proves the second load reads the cache, not the PNGs).
    let mut bytes = std::fs::read(&file).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 0xff;
    std::fs::write(&file, &bytes).unwrap();
    let second = load_frames(&seq, 6, 4, &policy).unwrap();
    assert_ne!(first.rgb, second.rgb);
    assert_eq!(
        first.rgb[..first.rgb.len() - 1],
        second.rgb[..second.rgb.len() - 1]
    );
    // A changed source image changes the fingerprint: rebuilt from PNGs.
    image::RgbImage::from_pixel(12, 8, image::Rgb([9, 9, 9]))
        .save(root.join("sequences/00/image_2/000001.png"))
        .unwrap();
    let seq = KittiSequence::open(&root, "00", Camera::LeftColour).unwrap();
    let third = load_frames(&seq, 6, 4, &policy).unwrap();
    assert!(third.frame(1).iter().all(|&v| v == 9));
    assert_eq!(third.frame(0), first.frame(0));
    // Another size is another cache file.
    let other = load_frames(&seq, 12, 8, &policy).unwrap();
    assert_eq!(other.frame_bytes(), 12 * 8 * 3);
    assert!(cache_path(&seq, &policy, 12, 8).unwrap().exists());
}

#[test]
fn normalisation_is_flownet_mean_subtraction_channels_first() {
    let rgb = [255u8, 0, 128, 0, 255, 64];
    let mut out = [0f32; 6];
    normalise_into(&rgb, &mut out);
    let expect = [
        1.0 - FLOWNET_MEAN[0],
        0.0 - FLOWNET_MEAN[0],
        0.0 - FLOWNET_MEAN[1],
        1.0 - FLOWNET_MEAN[1],
        128.0 / 255.0 - FLOWNET_MEAN[2],
        64.0 / 255.0 - FLOWNET_MEAN[2],
    ];
    for (a, b) in out.iter().zip(expect) {
        assert!((a - b).abs() < 1e-6, "{a} vs {b}");
    }
}

#[test]
fn downscaling_averages_area() {
    // A 2-pixel checker shrunk 4x averages to mid grey (bilinear without
    // area support would alias towards black or white).
    let img = image::RgbImage::from_fn(16, 16, |x, y| {
        if (x + y) % 2 == 0 {
            image::Rgb([255; 3])
        } else {
            image::Rgb([0; 3])
        }
    });
    let small = uvo::data::frames::resize_rgb(&img, 4, 4);
    for p in small.pixels() {
        assert!((p[0] as i32 - 128).abs() <= 16, "{:?}", p);
    }
}

#[test]
fn numbers_are_written_as_c_printf_e() {
    use uvo::lie::c_format::format_c_exp;
    assert_eq!(format_c_exp(718.856, 12), "7.188560000000e+02");
    assert_eq!(format_c_exp(0.0, 6), "0.000000e+00");
    assert_eq!(format_c_exp(-0.001, 3), "-1.000e-03");
    assert_eq!(format_c_exp(1.5e-120, 2), "1.50e-120");
    assert_eq!(format_c_exp(-0.0, 3), "0.000e+00");
}

#[test]
fn pose_files_are_written_as_c_printf_e_and_read_back() {
    use uvo::lie::pose_file::{format_poses, parse_poses};
    use uvo::lie::{se3, Pose};
    let p = se3::exp(&nalgebra::Vector6::new(
        1.5, -0.25, 1234.5678, 0.1, -0.2, 0.3,
    ));
    let text = format_poses(&[Pose::identity(), p]);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(
        lines[0],
        "1.000000000e+00 0.000000000e+00 0.000000000e+00 0.000000000e+00 \
         0.000000000e+00 1.000000000e+00 0.000000000e+00 0.000000000e+00 \
         0.000000000e+00 0.000000000e+00 1.000000000e+00 0.000000000e+00"
    );
    for field in lines[1].split(' ') {
        // d.ddddddddde[+-]XX, as C's %.9e
        let (mantissa, exp) = field.split_once('e').expect(field);
        assert_eq!(mantissa.trim_start_matches('-').len(), 11, "{field}");
        assert!(exp.starts_with('+') || exp.starts_with('-'), "{field}");
        assert_eq!(exp.len(), 3, "{field}");
    }
    let back = parse_poses(&text, std::path::Path::new("mem.txt")).unwrap();
    let (a, b) = (back[1].to_kitti_row(), p.to_kitti_row());
    for k in 0..12 {
        assert!(
            (a[k] - b[k]).abs() <= 1e-9 * b[k].abs().max(1.0),
            "{k}: {} vs {}",
            a[k],
            b[k]
        );
    }
}
