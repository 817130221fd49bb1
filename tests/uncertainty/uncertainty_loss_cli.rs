//! `uvo loss` end to end: safetensors in, the GPU kernels, safetensors out,
//! checked against the f64 reference; bad files refused by name.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use safetensors::{tensor::TensorView, Dtype, SafeTensors};
use std::path::{Path, PathBuf};
use std::process::Command;
use uvo::reference::losses::{self, LossConfig, LossKind};

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("uvo-loss-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn write_input(path: &Path, tensors: &[(&str, Vec<usize>, Vec<f32>)]) {
    let data: Vec<(String, Vec<usize>, Vec<u8>)> = tensors
        .iter()
        .map(|(n, s, v)| (n.to_string(), s.clone(), bytes(v)))
        .collect();
    let views: Vec<(String, TensorView)> = data
        .iter()
        .map(|(n, s, b)| {
            (
                n.clone(),
                TensorView::new(Dtype::F32, s.clone(), b).unwrap(),
            )
        })
        .collect();
    std::fs::write(path, safetensors::serialize(views, None).unwrap()).unwrap();
}

fn run(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_uvo"))
        .arg("loss")
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn read(path: &Path, name: &str) -> (Vec<usize>, Vec<f32>) {
    let b = std::fs::read(path).unwrap();
    let st = SafeTensors::deserialize(&b).unwrap();
    let t = st.tensor(name).unwrap();
    (
        t.shape().to_vec(),
        t.data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect(),
    )
}

#[test]
fn loss_command_matches_the_reference() {
    let d = dir("ok");
    let (batch, steps) = (2, 6);
    let mut rng = ChaCha8Rng::seed_from_u64(60);
    let (out, gt) = losses::random_inputs(&mut rng, batch, steps);
    let out32: Vec<f32> = out.iter().map(|&v| v as f32).collect();
    let gt32: Vec<f32> = gt.iter().map(|&v| v as f32).collect();
    let input = d.join("in.safetensors");
    write_input(
        &input,
        &[
            ("outputs", vec![batch, steps, 12], out32.clone()),
            ("gt_rel", vec![batch, steps, 4, 4], gt32.clone()),
        ],
    );
    let o64: Vec<f64> = out32.iter().map(|&v| v as f64).collect();
    let g64: Vec<f64> = gt32.iter().map(|&v| v as f64).collect();
    for (kind, window) in [(LossKind::Uvo, 4), (LossKind::MseComposed, 5)] {
        let output = d.join(format!("{}.safetensors", kind.name()));
        let (ok, err) = run(&[
            "--loss",
            kind.name(),
            "--window",
            &window.to_string(),
            "--input",
            input.to_str().unwrap(),
            "--output",
            output.to_str().unwrap(),
        ]);
        assert!(ok, "{err}");
        let want = losses::loss(&LossConfig::new(kind, window), &o64, &g64, batch, steps);
        for (name, w) in [
            ("loss", want.loss),
            ("l_inc", want.l_inc),
            ("l_comp", want.l_comp),
        ] {
            let (shape, v) = read(&output, name);
            assert_eq!(shape, vec![1]);
            assert!(
                (v[0] as f64 - w).abs() < 1e-5 * w.abs().max(1.0),
                "{name}: {} vs {w}",
                v[0]
            );
        }
        let (shape, g) = read(&output, "grad_outputs");
        assert_eq!(shape, vec![batch, steps, 12]);
        let scale = want.grad.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        for (a, b) in g.iter().zip(&want.grad) {
            assert!((*a as f64 - b).abs() < 1e-4 * scale, "{a} vs {b}");
        }
    }
}

#[test]
fn bad_loss_inputs_are_refused_by_name() {
    let d = dir("bad");
    let output = d.join("out.safetensors");
    let good_out = vec![0.1f32; 2 * 3 * 12];
    let mut eye = Vec::new();
    for _ in 0..6 {
        eye.extend([
            1.0f32, 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1.,
        ]);
    }
    let cases: Vec<(&str, Vec<(&str, Vec<usize>, Vec<f32>)>, &str)> = vec![
        (
            "missing",
            vec![("outputs", vec![2, 3, 12], good_out.clone())],
            "no tensor \"gt_rel\"",
        ),
        (
            "shape",
            vec![
                ("outputs", vec![2, 3, 11], vec![0.0; 66]),
                ("gt_rel", vec![2, 3, 4, 4], eye.clone()),
            ],
            "expected [B, L, 12]",
        ),
        (
            "gtshape",
            vec![
                ("outputs", vec![2, 3, 12], good_out.clone()),
                ("gt_rel", vec![3, 2, 4, 4], eye.clone()),
            ],
            "expected [2, 3, 4, 4]",
        ),
        (
            "nan",
            vec![
                ("outputs", vec![2, 3, 12], {
                    let mut v = good_out.clone();
                    v[5] = f32::NAN;
                    v
                }),
                ("gt_rel", vec![2, 3, 4, 4], eye.clone()),
            ],
            "element 5 is not finite",
        ),
        (
            "rotation",
            vec![
                ("outputs", vec![2, 3, 12], good_out.clone()),
                ("gt_rel", vec![2, 3, 4, 4], {
                    let mut v = eye.clone();
                    v[16 * 4] = 2.0;
                    v
                }),
            ],
            "gt_rel[1, 1]: rotation block is not a rotation",
        ),
    ];
    for (name, tensors, needle) in cases {
        let input = d.join(format!("{name}.safetensors"));
        write_input(&input, &tensors);
        let (ok, err) = run(&[
            "--loss",
            "uvo",
            "--input",
            input.to_str().unwrap(),
            "--output",
            output.to_str().unwrap(),
        ]);
        assert!(!ok, "{name} accepted");
        assert!(
            err.contains(needle) && err.contains(&format!("{name}.safetensors")),
            "{name}: {err}"
        );
        assert!(!output.exists(), "{name}: output written");
    }
    let garbage = d.join("garbage.safetensors");
    std::fs::write(&garbage, b"not a tensor file").unwrap();
    let (ok, err) = run(&[
        "--loss",
        "uvo",
        "--input",
        garbage.to_str().unwrap(),
        "--output",
        output.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("not a safetensors file"), "{err}");
    let (ok, err) = run(&[
        "--loss",
        "l2",
        "--input",
        garbage.to_str().unwrap(),
        "--output",
        output.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("--loss must be one of"), "{err}");
    let input = d.join("ok.safetensors");
    write_input(
        &input,
        &[
            ("outputs", vec![2, 3, 12], good_out),
            ("gt_rel", vec![2, 3, 4, 4], eye),
        ],
    );
    let (ok, err) = run(&[
        "--loss",
        "uvo",
        "--window",
        "9",
        "--input",
        input.to_str().unwrap(),
        "--output",
        output.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("window 9 must be in 2..=8"), "{err}");
    assert!(!output.exists());
}
