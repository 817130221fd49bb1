//! A micro training run interrupted after 3 of 6 steps and resumed gives
//! the same parameters, optimizer state and per-step log as an
//! uninterrupted run (same adapter, same seed).

use crate::train_support;
use train_support::{micro_world, step_lines, temp_dir};
use uvo::gpu::Gpu;
use uvo::model::tensor_file::TensorFile;
use uvo::model::Checkpoint;
use uvo::ops::loss_config::LossKind;
use uvo::train::{train, TrainOptions};

fn options(data: &std::path::Path, out: std::path::PathBuf) -> TrainOptions {
    let mut o = TrainOptions::new(data, vec!["00".into(), "01".into()], vec!["02".into()], out);
    o.preset = "micro".into();
    o.loss = LossKind::Uvo;
    o.steps = Some(6);
    o.batch = 2;
    o.seq_len = 4;
    o.window = 3;
    o.lr = 1e-3;
    o.warmup_steps = 2;
    o.checkpoint_every = 2;
    o.validate_every = 3;
    o.seed = 11;
    o
}

#[test]
fn resumed_run_equals_uninterrupted_run() {
    let gpu = Gpu::shared().unwrap();
    let root = temp_dir("train-resume");
    let data = root.join("data");
    micro_world(&data, 3, 12, 5);

    let whole = train(&gpu, &options(&data, root.join("whole"))).unwrap();
    assert_eq!(
        (whole.step, whole.applied, whole.interrupted),
        (6, 6, false)
    );
    assert!(whole.losses.iter().all(|(_, l)| l.is_finite()));

    let mut first = options(&data, root.join("split"));
    first.stop_after = Some(3);
    let half = train(&gpu, &first).unwrap();
    assert_eq!((half.step, half.interrupted), (3, true));
    let mut again = options(&data, root.join("split"));
    again.resume = true;
    let rest = train(&gpu, &again).unwrap();
    assert_eq!((rest.step, rest.applied, rest.interrupted), (6, 6, false));

    let a = Checkpoint::load(&root.join("whole/last.safetensors")).unwrap();
    let b = Checkpoint::load(&root.join("split/last.safetensors")).unwrap();
    assert_eq!(a.optimizer.as_ref().unwrap().step, 6);
    assert!(
        a == b,
        "resumed parameters or optimizer state differ from the uninterrupted run"
    );
    let (la, lb) = (
        step_lines(&root.join("whole")),
        step_lines(&root.join("split")),
    );
    assert_eq!(la.len(), 6 + 2, "6 step lines and 2 validation lines");
    assert_eq!(la, lb);
    // The uninterrupted run's losses, resumed or not, are the same bits.
    let losses: Vec<(u64, f32)> = half.losses.iter().chain(&rest.losses).copied().collect();
    assert_eq!(losses, whole.losses);
    assert!(root.join("whole/best.safetensors").is_file());
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("whole/config.json")).unwrap())
            .unwrap();
    let revision = config["git_revision"].as_str().unwrap_or_default();
    assert!(!revision.is_empty());
    // Recorded when the library was built, from the checkout it was built in.
    let head = std::process::Command::new("git")
        .args(["-C", env!("CARGO_MANIFEST_DIR"), "rev-parse", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    match head {
        Some(head) => assert!(
            revision.starts_with(&head),
            "recorded {revision}, the checkout is at {head}"
        ),
        None => assert_eq!(revision, "unknown"),
    }
    assert_eq!(config["network"]["lstm_hidden"], 13);

    // Resuming a finished run with other options is refused.
    let mut other = options(&data, root.join("split"));
    other.resume = true;
    other.lr = 2e-3;
    let err = format!("{:#}", train(&gpu, &other).unwrap_err());
    assert!(err.contains("lr"), "{err}");
    // How often it validates may change (validation changes no trained number).
    let mut sparser = options(&data, root.join("split"));
    sparser.resume = true;
    sparser.validate_every = 0;
    train(&gpu, &sparser).unwrap();
    // Starting over in a folder that holds a run is refused (nothing is overwritten).
    let err = format!(
        "{:#}",
        train(&gpu, &options(&data, root.join("whole"))).unwrap_err()
    );
    assert!(err.contains("--resume"), "{err}");
}

#[test]
fn resumed_run_with_batch_norm_and_standardised_targets_equals_uninterrupted_run() {
    let gpu = Gpu::shared().unwrap();
    let root = temp_dir("train-resume-recipe");
    let data = root.join("data");
    micro_world(&data, 3, 12, 5);
    let cfg = uvo::model::NetworkConfig {
        batch_norm: true,
        standardised_targets: true,
        ..uvo::model::NetworkConfig::micro()
    };
    let toml = root.join("micro-recipe.toml");
    std::fs::write(&toml, cfg.to_toml_string()).unwrap();
    let opts = |out: &str| {
        let mut o = options(&data, root.join(out));
        o.preset = toml.display().to_string();
        o
    };

    let whole = train(&gpu, &opts("whole")).unwrap();
    assert_eq!((whole.step, whole.applied), (6, 6));
    assert!(whole.losses.iter().all(|(_, l)| l.is_finite()));
    let mut first = opts("split");
    first.stop_after = Some(3);
    train(&gpu, &first).unwrap();
    let mut again = opts("split");
    again.resume = true;
    train(&gpu, &again).unwrap();

    let a = Checkpoint::load(&root.join("whole/last.safetensors")).unwrap();
    let b = Checkpoint::load(&root.join("split/last.safetensors")).unwrap();
    assert!(
        a == b,
        "resumed parameters, buffers or optimizer state differ from the uninterrupted run"
    );
    assert_eq!(
        step_lines(&root.join("whole")),
        step_lines(&root.join("split"))
    );
    let p = &a.params;
    assert_eq!(p.config, cfg);
    assert_eq!(
        p.batches_tracked, 6,
        "every applied step updates the running statistics"
    );
    assert!(
        p.buffer("encoder.conv2.bn.running_var")
            .unwrap()
            .data
            .iter()
            .all(|&v| v != 1.0),
        "running statistics moved"
    );
    // The target statistics come from the training poses, with mirroring
    // (probability 0.5 by default) centring x translation exactly.
    let mean = &p.buffer("head.target_mean").unwrap().data;
    let std = &p.buffer("head.target_std").unwrap().data;
    assert!(
        mean[0].abs() < 1e-6 && mean[2].abs() > 1e-4 && std.iter().all(|&s| s > 0.0 && s != 1.0),
        "mean {mean:?}, std {std:?}"
    );
    let init = Checkpoint::load(&root.join("whole/best.safetensors")).unwrap();
    assert_eq!(
        init.params.buffer("head.target_std"),
        p.buffer("head.target_std"),
        "kept through training"
    );
}

#[test]
fn resumed_run_with_a_weight_average_equals_uninterrupted_run() {
    let gpu = Gpu::shared().unwrap();
    let root = temp_dir("train-resume-ema");
    let data = root.join("data");
    micro_world(&data, 3, 12, 5);
    let with_average = |out: &str| {
        let mut o = options(&data, root.join(out));
        o.ema_decay = 0.9;
        o
    };

    let whole = train(&gpu, &with_average("whole")).unwrap();
    assert_eq!((whole.step, whole.interrupted), (6, false));
    let mut first = with_average("split");
    first.stop_after = Some(3);
    assert!(train(&gpu, &first).unwrap().interrupted);
    assert!(
        !root.join("split/average.safetensors").exists(),
        "the average is written once the run is finished"
    );
    let mut again = with_average("split");
    again.resume = true;
    assert_eq!(train(&gpu, &again).unwrap().step, 6);

    // Every tensor, the average's included (the metadata differs: it holds the seconds run).
    for file in [
        "last.safetensors",
        "average.safetensors",
        "best.safetensors",
    ] {
        let a = TensorFile::read(&root.join("whole").join(file)).unwrap();
        let b = TensorFile::read(&root.join("split").join(file)).unwrap();
        assert!(a.tensors == b.tensors, "{file} of the resumed run differs");
    }
    let last_file = TensorFile::read(&root.join("whole/last.safetensors")).unwrap();
    assert!(last_file.tensors.contains_key("ema.updates"));
    let lines = step_lines(&root.join("whole"));
    assert_eq!(lines, step_lines(&root.join("split")));
    // Each validation scores the average and, beside it, the raw weights.
    let validations: Vec<_> = lines
        .iter()
        .filter(|l| l.get("validation").is_some())
        .collect();
    assert_eq!(validations.len(), 2);
    for v in validations {
        let (avg, raw) = (&v["validation"], &v["validation_raw"]);
        assert!(raw.is_object(), "no validation_raw in {v}");
        assert_ne!(
            avg["step_translation_error_m"],
            raw["step_translation_error_m"]
        );
    }
    // The average is not the last weights, and readers of the checkpoint
    // pass over the average it carries.
    let last = Checkpoint::load(&root.join("whole/last.safetensors")).unwrap();
    let average = Checkpoint::load(&root.join("whole/average.safetensors")).unwrap();
    assert!(average.optimizer.is_none());
    assert_eq!(last.params.names, average.params.names);
    assert_ne!(last.params.tensors, average.params.tensors);
    assert_eq!(last.params.buffers, average.params.buffers);

    // A run without the average cannot be resumed with one.
    let mut plain = options(&data, root.join("plain"));
    plain.stop_after = Some(2);
    train(&gpu, &plain).unwrap();
    let mut switched = with_average("plain");
    switched.resume = true;
    let err = format!("{:#}", train(&gpu, &switched).unwrap_err());
    assert!(err.contains("ema_decay"), "{err}");
}
