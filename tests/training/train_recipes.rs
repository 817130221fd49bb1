//! Training recipes beyond the spec's defaults: the squared loss with every
//! axis standardised by the training targets' spread, and fine-tuning from a
//! whole trained network (`--init-model`) with a fresh optimiser, the mean
//! warm-up, and a run started from another loss's warm-up (`--from-warmup`).

use crate::train_support;
use train_support::{micro_world, step_lines, temp_dir};
use uvo::gpu::Gpu;
use uvo::model::tensor_file::TensorFile;
use uvo::model::{Checkpoint, NetworkConfig};
use uvo::ops::loss_config::LossKind;
use uvo::train::{train, AxisWeights, TrainOptions};

fn options(data: &std::path::Path, out: std::path::PathBuf, preset: &str) -> TrainOptions {
    let mut o = TrainOptions::new(data, vec!["00".into(), "01".into()], vec![], out);
    o.preset = preset.into();
    o.steps = Some(3);
    o.batch = 2;
    o.seq_len = 4;
    o.window = 3;
    o.lr = 1e-3;
    o.warmup_steps = 1;
    o.checkpoint_every = 3;
    o.seed = 5;
    o
}

/// Five steps of `loss` after a mean warm-up of two, validated on sequence
/// 02 at every step.
fn validated_warmup_run(
    data: &std::path::Path,
    out: std::path::PathBuf,
    preset: &str,
    loss: LossKind,
) -> TrainOptions {
    let mut o = options(data, out, preset);
    o.val = vec!["02".into()];
    o.validate_every = 1;
    o.steps = Some(5);
    o.mean_warmup = 2;
    o.loss = loss;
    o
}

fn config_of(run: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(run.join("config.json")).unwrap()).unwrap()
}

/// The micro network with standardised targets, as a preset file in `root`.
fn standardised_micro(root: &std::path::Path) -> String {
    let cfg = NetworkConfig {
        standardised_targets: true,
        ..NetworkConfig::micro()
    };
    let toml = root.join("micro-standardised.toml");
    std::fs::write(&toml, cfg.to_toml_string()).unwrap();
    toml.display().to_string()
}

fn err_of(opts: &TrainOptions) -> String {
    format!("{:#}", train(&Gpu::shared().unwrap(), opts).unwrap_err())
}

#[test]
fn standardised_weights_are_the_inverse_variances_of_the_training_targets() {
    let gpu = Gpu::shared().unwrap();
    let root = temp_dir("train-standardised");
    let data = root.join("data");
    micro_world(&data, 2, 12, 3);
    // A network with standardised targets stores the same spread it is trained against.
    let mut o = options(&data, root.join("run"), &standardised_micro(&root));
    o.loss = LossKind::Mse;
    o.axis_weights = AxisWeights::Standardised;
    let out = train(&gpu, &o).unwrap();
    assert_eq!(out.applied, 3);
    assert!(out.losses.iter().all(|(_, l)| l.is_finite() && *l > 0.0));

    let weights: Vec<f64> = config_of(&root.join("run"))["loss_axis_weights"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_f64().unwrap())
        .collect();
    let ck = Checkpoint::load(&root.join("run/last.safetensors")).unwrap();
    let std = &ck.params.buffer("head.target_std").unwrap().data;
    for i in 0..6 {
        let want = 1.0 / (std[i] as f64 * std[i] as f64);
        assert!(
            (weights[i] - want).abs() <= 1e-5 * want,
            "axis {i}: weight {} vs 1/std^2 {want}",
            weights[i]
        );
    }
    // Forward translation spreads far more than the lateral one: the weights differ.
    assert!(weights[0] > 10.0 * weights[2], "{weights:?}");

    // The DeepVO default is left out of config.json, so older runs resume.
    let mut d = options(&data, root.join("deepvo"), "micro");
    d.loss = LossKind::Mse;
    train(&gpu, &d).unwrap();
    let c = config_of(&root.join("deepvo"));
    assert!(
        c["options"].get("axis_weights").is_none(),
        "{}",
        c["options"]
    );
    assert_eq!(
        c["loss_axis_weights"],
        serde_json::json!([1.0, 1.0, 1.0, 100.0, 100.0, 100.0])
    );
    // Resuming with other weights is refused by name.
    let mut again = options(&data, root.join("deepvo"), "micro");
    again.loss = LossKind::Mse;
    again.axis_weights = AxisWeights::Standardised;
    again.resume = true;
    again.steps = Some(4);
    let e = err_of(&again);
    assert!(e.contains("axis_weights"), "{e}");

    // Targets that do not move on an axis give it no weight: refused by name.
    let straight = root.join("straight");
    micro_world(&straight, 2, 12, 3);
    for name in ["00", "01"] {
        let lines: String = (0..12)
            .map(|i| format!("1 0 0 0 0 1 0 0 0 0 1 {}\n", 0.5 * i as f64))
            .collect();
        std::fs::write(straight.join("poses").join(format!("{name}.txt")), lines).unwrap();
    }
    let mut s = options(&straight, root.join("straight-run"), "micro");
    s.loss = LossKind::Mse;
    s.axis_weights = AxisWeights::Standardised;
    let e = err_of(&s);
    assert!(
        e.contains("do not spread on rho_x") && e.contains("--axis-weights deepvo"),
        "{e}"
    );
}

#[test]
fn init_model_starts_from_the_model_with_a_fresh_optimiser() {
    let gpu = Gpu::shared().unwrap();
    let root = temp_dir("train-init-model");
    let data = root.join("data");
    micro_world(&data, 2, 12, 3);
    train(&gpu, &options(&data, root.join("first"), "micro")).unwrap();
    let first = Checkpoint::load(&root.join("first/last.safetensors")).unwrap();

    // One step at a vanishing learning rate: the parameters are the model's.
    let mut o = options(&data, root.join("tuned"), "micro");
    o.init_model = Some(root.join("first/last.safetensors"));
    o.loss = LossKind::Nll;
    o.steps = Some(1);
    o.lr = 1e-12;
    train(&gpu, &o).unwrap();
    let tuned = Checkpoint::load(&root.join("tuned/last.safetensors")).unwrap();
    assert_eq!(
        tuned.optimizer.as_ref().unwrap().step,
        1,
        "a fresh optimiser"
    );
    let fresh = uvo::model::Parameters::init(&first.params.config, 5).unwrap();
    let (mut from_model, mut from_init) = (0.0f32, 0.0f32);
    for (name, t) in tuned.params.names.iter().zip(&tuned.params.tensors) {
        let m = first.params.get(name).unwrap();
        let i = fresh.get(name).unwrap();
        for ((a, b), c) in t.data.iter().zip(&m.data).zip(&i.data) {
            from_model = from_model.max((a - b).abs());
            from_init = from_init.max((a - c).abs());
        }
    }
    assert!(
        from_model < 1e-6,
        "tuned parameters moved {from_model} from the model"
    );
    assert!(
        from_init > 1e-3,
        "tuned parameters equal a fresh initialisation"
    );

    // Another network, or both initialisations at once: refused by name.
    let wide = NetworkConfig {
        fc_width: NetworkConfig::micro().fc_width + 1,
        ..NetworkConfig::micro()
    };
    let toml = root.join("wide.toml");
    std::fs::write(&toml, wide.to_toml_string()).unwrap();
    let mut o = options(&data, root.join("wide"), &toml.display().to_string());
    o.init_model = Some(root.join("first/last.safetensors"));
    let e = err_of(&o);
    assert!(
        e.contains("--init-model") && e.contains("another network config"),
        "{e}"
    );
    assert!(
        !root.join("wide").exists(),
        "nothing written for a refused model"
    );
    let mut o = options(&data, root.join("both"), "micro");
    o.init_model = Some(root.join("first/last.safetensors"));
    o.init_encoder = Some(root.join("first/last.safetensors"));
    assert!(err_of(&o).contains("not both"));
    let mut o = options(&data, root.join("nll-weights"), "micro");
    o.loss = LossKind::Uvo;
    o.axis_weights = AxisWeights::Standardised;
    assert!(err_of(&o).contains("--axis-weights"));
}

#[test]
fn mean_warmup_trains_the_standardised_squared_error_then_the_chosen_loss() {
    let gpu = Gpu::shared().unwrap();
    let root = temp_dir("train-mean-warmup");
    let data = root.join("data");
    micro_world(&data, 2, 12, 3);
    let preset = standardised_micro(&root);
    let steps = |run: &str| -> Vec<(f64, f64)> {
        std::fs::read_to_string(root.join(run).join("metrics.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
            .filter(|v| v.get("loss").is_some())
            .map(|v| (v["loss"].as_f64().unwrap(), v["l_comp"].as_f64().unwrap()))
            .collect()
    };

    // The warm-up is the standardised squared loss, step for step.
    let mut mse = options(&data, root.join("mse"), &preset);
    mse.loss = LossKind::Mse;
    mse.axis_weights = AxisWeights::Standardised;
    mse.steps = Some(4);
    train(&gpu, &mse).unwrap();
    let mut warm = options(&data, root.join("warm"), &preset);
    warm.loss = LossKind::Uvo;
    warm.mean_warmup = 2;
    warm.steps = Some(4);
    warm.checkpoint_every = 1;
    train(&gpu, &warm).unwrap();
    let (a, b) = (steps("mse"), steps("warm"));
    assert_eq!(a[..2], b[..2], "the first two steps are the warm-up's");
    // Then the uvo loss: an NLL with a composed-window part.
    assert!(b[2..].iter().all(|(_, comp)| *comp != 0.0), "{b:?}");
    assert!(a.iter().all(|(_, comp)| *comp == 0.0));
    let c = config_of(&root.join("warm"));
    assert_eq!(c["options"]["mean_warmup"], 2);
    assert!(c["mean_warmup_axis_weights"].is_array());

    // Interrupted in the warm-up and resumed across its end: the same bits.
    let mut split = options(&data, root.join("split"), &preset);
    split.loss = LossKind::Uvo;
    split.mean_warmup = 2;
    split.steps = Some(4);
    split.checkpoint_every = 1;
    split.stop_after = Some(1);
    train(&gpu, &split).unwrap();
    split.stop_after = None;
    split.resume = true;
    train(&gpu, &split).unwrap();
    assert_eq!(steps("split"), b);
    let whole = Checkpoint::load(&root.join("warm/last.safetensors")).unwrap();
    let resumed = Checkpoint::load(&root.join("split/last.safetensors")).unwrap();
    assert_eq!(whole, resumed);
}

/// A run started from another loss's warm-up (`--from-warmup`) is the run
/// trained from scratch: same parameters, optimizer state, best checkpoint
/// and log; a source of other options is refused naming the option.
#[test]
fn a_run_from_another_runs_warmup_equals_the_run_from_scratch() {
    let gpu = Gpu::shared().unwrap();
    let root = temp_dir("train-from-warmup");
    let data = root.join("data");
    micro_world(&data, 3, 12, 5);
    let preset = standardised_micro(&root);
    let with = |out: &str, loss: LossKind| TrainOptions {
        ema_decay: 0.9,
        ..validated_warmup_run(&data, root.join(out), &preset, loss)
    };
    let mut mse = with("mse", LossKind::Mse);
    mse.axis_weights = AxisWeights::Standardised;
    train(&gpu, &mse).unwrap();
    assert!(root.join("mse/warmup.safetensors").is_file());
    train(&gpu, &with("scratch", LossKind::Uvo)).unwrap();
    let mut forked = with("forked", LossKind::Uvo);
    forked.from_warmup = Some(root.join("mse"));
    let outcome = train(&gpu, &forked).unwrap();
    assert_eq!(outcome.step, 5);

    for file in [
        "last.safetensors",
        "best.safetensors",
        "average.safetensors",
    ] {
        let a = TensorFile::read(&root.join("scratch").join(file)).unwrap();
        let b = TensorFile::read(&root.join("forked").join(file)).unwrap();
        assert!(
            a.tensors == b.tensors,
            "{file} differs from the run trained from scratch"
        );
    }
    assert_eq!(
        step_lines(&root.join("scratch")),
        step_lines(&root.join("forked"))
    );
    // The best is a checkpoint of the run's own loss, never of the warm-up.
    for line in step_lines(&root.join("scratch")) {
        if line.get("validation").is_some() {
            let step = line["step"].as_u64().unwrap();
            if step <= 2 {
                assert_eq!(line["best"], false, "step {step} is in the warm-up");
            }
            if step == 3 {
                assert_eq!(line["best"], true, "the first validation after the warm-up");
            }
        }
    }
    assert_eq!(config_of(&root.join("scratch"))["options"]["loss"], "uvo");
    let (a, b) = (
        config_of(&root.join("scratch")),
        config_of(&root.join("forked")),
    );
    assert_eq!(a["options"]["steps"], b["options"]["steps"]);
    assert!(
        b["options"].get("from_warmup").is_none(),
        "not a decisive option"
    );

    // The forked run resumes like any other.
    let mut more = with("forked", LossKind::Uvo);
    more.resume = true;
    assert_eq!(train(&gpu, &more).unwrap().step, 5);

    let mut other_lr = with("other-lr", LossKind::Nll);
    other_lr.lr = 5e-4;
    other_lr.from_warmup = Some(root.join("mse"));
    let err = err_of(&other_lr);
    assert!(err.contains("lr") && err.contains("--from-warmup"), "{err}");
    assert!(!root.join("other-lr/last.safetensors").exists());
    let mut no_snapshot = with("none", LossKind::Nll);
    no_snapshot.from_warmup = Some(root.join("scratch-missing"));
    assert!(err_of(&no_snapshot).contains("warmup.safetensors"));
}

/// `--select-after N` keeps as best only validations after step N (all are
/// logged); it may differ from the warm-up source's, and one that leaves
/// no validation to keep is refused by name.
#[test]
fn select_after_keeps_the_best_among_the_later_validations() {
    let gpu = Gpu::shared().unwrap();
    let root = temp_dir("train-select-after");
    let data = root.join("data");
    micro_world(&data, 3, 12, 5);
    let preset = standardised_micro(&root);
    let with =
        |out: &str, loss: LossKind| validated_warmup_run(&data, root.join(out), &preset, loss);
    let mut mse = with("mse", LossKind::Mse);
    mse.axis_weights = AxisWeights::Standardised;
    train(&gpu, &mse).unwrap();
    let mut late = with("late", LossKind::Uvo);
    late.select_after = 3;
    late.from_warmup = Some(root.join("mse"));
    train(&gpu, &late).unwrap();
    let mut validated = Vec::new();
    for line in step_lines(&root.join("late")) {
        if line.get("validation").is_some() {
            validated.push((line["step"].as_u64().unwrap(), line["best"] == true));
        }
    }
    assert_eq!(validated.len(), 5, "every validation logged: {validated:?}");
    assert!(
        validated.iter().all(|(s, best)| *s > 3 || !best),
        "{validated:?}"
    );
    assert_eq!(validated[3], (4, true), "the first validation after step 3");
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("late/last.json")).unwrap())
            .unwrap();
    assert!(state["best_step"].as_u64().unwrap() > 3, "{state}");
    assert_eq!(config_of(&root.join("late"))["options"]["select_after"], 3);
    // Left out of config.json when 0, so runs from before the option resume.
    assert!(config_of(&root.join("mse"))["options"]
        .get("select_after")
        .is_none());

    let mut none_left = with("none-left", LossKind::Uvo);
    none_left.select_after = 5;
    let e = err_of(&none_left);
    assert!(
        e.contains("--select-after 5") && e.contains("--steps is 5"),
        "{e}"
    );
    assert!(!root.join("none-left").exists(), "nothing written");
}
