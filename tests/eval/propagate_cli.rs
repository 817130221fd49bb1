//! `uvo propagate` end to end: output shape and values, and every kind of
//! bad input refused with file and line named, leaving no output file.

use std::path::{Path, PathBuf};
use std::process::Command;
use uvo::lie::compound::{propagate, Order};
use uvo::lie::covariance_file::{format_covariances, from_upper_triangle};
use uvo::lie::pose_file;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("uvo-propagate-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

const POSES: &str = "\
1 0 0 0 0 1 0 0 0 0 1 0
1 0 0 0.5 0 1 0 0 0 0 1 1
0 -1 0 1 1 0 0 0 0 0 1 2
0 -1 0 1 1 0 0 1 0 0 1 3
";
const COV_DIAG: &str = "\
1e-4 2e-4 3e-4 1e-6 2e-6 3e-6
1e-4 1e-4 1e-4 1e-6 1e-6 1e-6
2e-4 1e-4 1e-4 4e-6 1e-6 1e-6
";

fn run(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_uvo"))
        .arg("propagate")
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn write(d: &Path, name: &str, text: &str) -> String {
    let p = d.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_string_lossy().into_owned()
}

#[test]
fn propagates_a_trajectory_to_file_and_stdout() {
    let d = dir("ok");
    let p = write(&d, "P.txt", POSES);
    let c = write(&d, "C.txt", COV_DIAG);
    let out = d.join("out.txt");
    let (ok, _, err) = run(&["--poses", &p, "--cov", &c, "--out", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    let text = std::fs::read_to_string(&out).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 4);
    assert!(lines.iter().all(|l| l.split_whitespace().count() == 21));
    assert!(lines[0]
        .split_whitespace()
        .all(|v| v.parse::<f64>().unwrap() == 0.0));
    // Same numbers as the library, printed the same way.
    let poses = pose_file::parse_poses(POSES, Path::new("P")).unwrap();
    let covs = uvo::lie::covariance_file::parse_covariances(COV_DIAG, Path::new("C"), 3).unwrap();
    assert_eq!(
        text,
        format_covariances(&propagate(&poses, &covs, Order::Fourth))
    );
    let (ok, stdout, _) = run(&["--poses", &p, "--cov", &c]);
    assert!(ok);
    assert_eq!(stdout, text, "stdout equals the file");
    // Order 2 differs from order 4 and its line 1 is the first covariance (P_0 = I).
    let (ok, second, _) = run(&["--poses", &p, "--cov", &c, "--order", "2"]);
    assert!(ok);
    assert_ne!(second, text);
    let l1: Vec<f64> = second
        .lines()
        .nth(1)
        .unwrap()
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let m = from_upper_triangle(&l1);
    assert!(
        (m[(0, 0)] - 1e-4).abs() < 1e-13 && (m[(5, 5)] - 3e-6).abs() < 1e-15 && m[(0, 1)] == 0.0
    );
    // A full 21-number line gives the same result as its diagonal form.
    let full: String = COV_DIAG
        .lines()
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            let m = nalgebra::Matrix6::from_diagonal(&nalgebra::Vector6::from_column_slice(&v));
            uvo::lie::covariance_file::upper_triangle(&m)
                .iter()
                .map(|x| format!("{x:e}"))
                .collect::<Vec<_>>()
                .join(" ")
                + "\n"
        })
        .collect();
    let c21 = write(&d, "C21.txt", &full);
    let (ok, stdout, _) = run(&["--poses", &p, "--cov", &c21]);
    assert!(ok);
    assert_eq!(stdout, text);
}

fn expect_refused(case: &str, poses: &str, cov: &str, needle: &str) {
    let d = dir(case);
    let p = write(&d, "P.txt", poses);
    let c = write(&d, "C.txt", cov);
    let out = d.join("out.txt");
    let (ok, stdout, err) = run(&["--poses", &p, "--cov", &c, "--out", out.to_str().unwrap()]);
    assert!(!ok, "{case}: accepted");
    assert!(
        err.contains(needle),
        "{case}: message {err:?} lacks {needle:?}"
    );
    assert!(err.starts_with("uvo: error:"), "{case}: {err}");
    assert!(stdout.is_empty());
    assert!(!out.exists(), "{case}: partial output written");
    assert!(
        std::fs::read_dir(&d).unwrap().count() == 2,
        "{case}: stray files left"
    );
}

#[test]
fn bad_inputs_are_refused_naming_file_and_line() {
    expect_refused(
        "lines",
        POSES,
        "1 1 1 1 1 1\n1 1 1 1 1 1\n",
        "C.txt: expected 3 covariance lines",
    );
    expect_refused(
        "fields",
        POSES,
        "1 1 1 1 1 1\n1 1 1 1 1\n1 1 1 1 1 1\n",
        "C.txt:2: expected 6 numbers",
    );
    expect_refused(
        "nan",
        POSES,
        "1 1 1 1 1 1\n1 1 1 1 1 1\n1 1 NaN 1 1 1\n",
        "C.txt:3: field 3 is not finite",
    );
    expect_refused(
        "inf",
        POSES,
        "1 1 1 1 1 inf\n1 1 1 1 1 1\n1 1 1 1 1 1\n",
        "C.txt:1: field 6 is not finite",
    );
    expect_refused(
        "negative",
        POSES,
        "1 1 1 1 1 1\n1 -1 1 1 1 1\n1 1 1 1 1 1\n",
        "C.txt:2: covariance is not positive semi-definite",
    );
    // Upper triangle with an off-diagonal larger than the diagonal: indefinite.
    let indefinite = "1 5 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1";
    expect_refused(
        "indefinite",
        POSES,
        &format!("1 1 1 1 1 1\n1 1 1 1 1 1\n{indefinite}\n"),
        "C.txt:3: covariance is not positive semi-definite",
    );
    let bad_rot = POSES.replace("0 -1 0 1 1 0 0 1", "0 -1 0 1 1 0.5 0 1");
    expect_refused(
        "rotation",
        &bad_rot,
        COV_DIAG,
        "P.txt:4: rotation block is not a rotation",
    );
    let short_pose = POSES.replace("0 0 1 2\n", "0 0 2\n");
    expect_refused(
        "pose-fields",
        &short_pose,
        COV_DIAG,
        "P.txt:3: expected 12 numbers",
    );
    // Finite, but their products overflow f64: no NaN lines written.
    expect_refused(
        "overflow",
        POSES,
        "1e300 1e300 1e300 1e300 1e300 1e300\n1e300 1e300 1e300 1e300 1e300 1e300\n1 1 1 1 1 1\n",
        "C.txt: the compounded covariance overflows f64",
    );
    expect_refused(
        "pose-nan",
        &POSES.replace("0.5", "nan"),
        COV_DIAG,
        "P.txt:2: field 4 is not finite",
    );
}

#[test]
fn a_refused_input_keeps_an_existing_output_file() {
    let d = dir("keep");
    let p = write(&d, "P.txt", POSES);
    let c = write(&d, "C.txt", "1 1 1\n");
    let out = write(&d, "out.txt", "previous\n");
    let (ok, _, _) = run(&["--poses", &p, "--cov", &c, "--out", &out]);
    assert!(!ok);
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "previous\n");
    let (ok, _, err) = run(&[
        "--poses",
        &p,
        "--cov",
        &write(&d, "C2.txt", COV_DIAG),
        "--order",
        "3",
    ]);
    assert!(!ok && err.contains("--order must be 2 or 4"));
}
