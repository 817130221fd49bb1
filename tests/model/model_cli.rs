//! `uvo init` and `uvo forward` end to end through the binary, including
//! the refusals of bad input (clear message, nothing written).

use std::path::{Path, PathBuf};
use std::process::Command;
use uvo::model::tensor_file::TensorFile;
use uvo::model::{Checkpoint, HostTensor, NetworkConfig, Parameters};

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("uvo-model-cli-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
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

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn images(cfg: &NetworkConfig, batch: usize, frames: usize) -> HostTensor {
    let n = batch * frames * 3 * cfg.image_height * cfg.image_width;
    HostTensor::new(
        vec![batch, frames, 3, cfg.image_height, cfg.image_width],
        (0..n)
            .map(|i| ((i * 37) % 101) as f32 / 50.0 - 1.0)
            .collect(),
    )
}

#[test]
fn init_writes_the_seeded_preset_checkpoint() {
    let d = dir();
    let ck = d.join("init.safetensors");
    let (ok, msg) = uvo(&["init", "--preset", "micro", "--seed", "4", "--out", s(&ck)]);
    assert!(ok, "{msg}");
    let loaded = Checkpoint::load(&ck).unwrap();
    assert_eq!(
        loaded.params,
        Parameters::init(&NetworkConfig::micro(), 4).unwrap()
    );
    let (ok, msg) = uvo(&[
        "init",
        "--preset",
        "huge",
        "--out",
        s(&d.join("never.safetensors")),
    ]);
    assert!(!ok && msg.contains("huge"), "{msg}");
    assert!(!d.join("never.safetensors").exists());
}

#[test]
fn forward_writes_outputs_and_named_gradients() {
    let d = dir();
    let cfg = NetworkConfig::micro();
    let ck = d.join("fwd.safetensors");
    Checkpoint::new(Parameters::init(&cfg, 2).unwrap())
        .save(&ck)
        .unwrap();
    let x = d.join("x.safetensors");
    let mut f = TensorFile::default();
    f.insert_f32("images", images(&cfg, 2, 3));
    f.insert_f32(
        "grad_outputs",
        HostTensor::new(
            vec![2, 2, 12],
            (0..48).map(|i| (i as f32 * 0.37).sin()).collect(),
        ),
    );
    f.write(&x).unwrap();
    let y = d.join("y.safetensors");
    let (ok, msg) = uvo(&[
        "forward",
        "--checkpoint",
        s(&ck),
        "--input",
        s(&x),
        "--output",
        s(&y),
        "--grad",
    ]);
    assert!(ok, "{msg}");
    let out = TensorFile::read(&y).unwrap();
    let o = out.f32("outputs", &y).unwrap();
    assert_eq!(o.shape, vec![2, 2, 12]);
    assert!(o.data.iter().all(|v| v.is_finite()));
    for name in Parameters::init(&cfg, 0).unwrap().names {
        assert!(out.tensors.contains_key(&name), "gradient {name} missing");
    }
    // Without --grad only the outputs, and the same outputs.
    let y2 = d.join("y2.safetensors");
    let (ok, msg) = uvo(&[
        "forward",
        "--checkpoint",
        s(&ck),
        "--input",
        s(&x),
        "--output",
        s(&y2),
    ]);
    assert!(ok, "{msg}");
    let out2 = TensorFile::read(&y2).unwrap();
    assert_eq!(out2.tensors.len(), 1);
    assert_eq!(out2.f32("outputs", &y2).unwrap(), o);
}

#[test]
fn forward_refuses_bad_inputs_without_touching_the_output() {
    let d = dir();
    let cfg = NetworkConfig::micro();
    let ck = d.join("bad.safetensors");
    Checkpoint::new(Parameters::init(&cfg, 2).unwrap())
        .save(&ck)
        .unwrap();
    let y = d.join("keep.safetensors");
    std::fs::write(&y, b"previous").unwrap();
    let run = |input: &TensorFile, extra: &[&str]| {
        let x = d.join("in.safetensors");
        input.write(&x).unwrap();
        let mut args = vec![
            "forward",
            "--checkpoint",
            s(&ck),
            "--input",
            s(&x),
            "--output",
            s(&y),
        ];
        args.extend(extra);
        uvo(&args)
    };
    let mut wrong_size = TensorFile::default();
    wrong_size.insert_f32("images", images(&NetworkConfig::tiny(), 1, 2));
    let (ok, msg) = run(&wrong_size, &[]);
    assert!(
        !ok && msg.contains("images") && msg.contains("24, 40"),
        "{msg}"
    );
    let mut one_frame = TensorFile::default();
    one_frame.insert_f32("images", images(&cfg, 1, 1));
    let (ok, msg) = run(&one_frame, &[]);
    assert!(!ok && msg.contains("images"), "{msg}");
    let mut no_grad = TensorFile::default();
    no_grad.insert_f32("images", images(&cfg, 1, 2));
    let (ok, msg) = run(&no_grad, &["--grad"]);
    assert!(!ok && msg.contains("grad_outputs"), "{msg}");
    let (ok, msg) = run(&TensorFile::default(), &[]);
    assert!(!ok && msg.contains("missing tensor \"images\""), "{msg}");
    let bytes = std::fs::read(&ck).unwrap();
    std::fs::write(&ck, &bytes[..bytes.len() / 2]).unwrap();
    let (ok, msg) = run(&no_grad, &[]);
    assert!(!ok && msg.contains("bad.safetensors"), "{msg}");
    assert_eq!(std::fs::read(&y).unwrap(), b"previous");
}
