//! Checkpoints: round trip with optimizer state, refusal of truncated and
//! mismatched files with errors naming the problem, FlowNetS encoder loading.

use std::collections::BTreeMap;
use std::path::PathBuf;
use uvo::model::checkpoint::OptimizerState;
use uvo::model::tensor_file::{StoredTensor, TensorFile};
use uvo::model::{flownets, Checkpoint, HostTensor, NetworkConfig, Parameters};

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("uvo-model-checkpoint-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn with_optimizer(params: &Parameters) -> Checkpoint {
    let m: Vec<HostTensor> = params
        .tensors
        .iter()
        .map(|t| HostTensor::new(t.shape.clone(), t.data.iter().map(|v| v * 0.5).collect()))
        .collect();
    let v: Vec<HostTensor> = params
        .tensors
        .iter()
        .map(|t| HostTensor::new(t.shape.clone(), t.data.iter().map(|v| v * v).collect()))
        .collect();
    let slots = BTreeMap::from([("m".to_string(), m), ("v".to_string(), v)]);
    Checkpoint {
        params: params.clone(),
        optimizer: Some(OptimizerState {
            settings_json: "{\"kind\":\"adam\"}".into(),
            step: 17,
            slots,
        }),
        recalibration: None,
    }
}

#[test]
fn round_trip_keeps_parameters_config_and_optimizer_state() {
    let params = Parameters::init(&NetworkConfig::micro(), 11).unwrap();
    let ck = with_optimizer(&params);
    let path = temp("round.safetensors");
    ck.save(&path).unwrap();
    let back = Checkpoint::load(&path).unwrap();
    assert_eq!(back, ck);
    let f = TensorFile::read(&path).unwrap();
    let cfg: serde_json::Value = serde_json::from_str(&f.metadata["uvo_config"]).unwrap();
    assert_eq!(cfg["image_height"], 24);
    assert_eq!(cfg["image_width"], 40);
    assert!(f.tensors.contains_key("optim.m.lstm.weight_hh_l1"));
    assert!(f.tensors.contains_key("optim.step"));
}

#[test]
fn truncated_file_is_refused_and_names_the_file() {
    let params = Parameters::init(&NetworkConfig::micro(), 1).unwrap();
    let path = temp("trunc.safetensors");
    Checkpoint::new(params).save(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    for cut in [4, 100, bytes.len() - 1] {
        std::fs::write(&path, &bytes[..cut]).unwrap();
        let err = format!("{:#}", Checkpoint::load(&path).unwrap_err());
        assert!(err.contains("trunc.safetensors"), "{err}");
    }
}

#[test]
fn mismatched_files_are_refused_with_the_tensor_named() {
    let params = Parameters::init(&NetworkConfig::micro(), 1).unwrap();
    let good = Checkpoint::new(params).to_file().unwrap();
    let path = temp("bad.safetensors");

    let mut f = good.clone();
    f.tensors.remove("lstm.bias_hh_l1");
    let err = format!("{:#}", Checkpoint::from_file(&f, &path).unwrap_err());
    assert!(err.contains("lstm.bias_hh_l1"), "{err}");

    let mut f = good.clone();
    f.insert_f32("head.fc1.weight", HostTensor::zeros(vec![9, 14]));
    let err = format!("{:#}", Checkpoint::from_file(&f, &path).unwrap_err());
    assert!(
        err.contains("head.fc1.weight") && err.contains("[9, 14]"),
        "{err}"
    );

    let mut f = good.clone();
    f.insert_f32("head.fc3.weight", HostTensor::zeros(vec![1]));
    let err = format!("{:#}", Checkpoint::from_file(&f, &path).unwrap_err());
    assert!(err.contains("head.fc3.weight"), "{err}");

    let mut f = good.clone();
    f.metadata.remove("uvo_config");
    let err = format!("{:#}", Checkpoint::from_file(&f, &path).unwrap_err());
    assert!(err.contains("uvo_config"), "{err}");

    let mut f = good;
    f.metadata
        .insert("uvo_config".into(), "{\"image_height\": 0}".into());
    assert!(Checkpoint::from_file(&f, &path).is_err());
}

#[test]
fn failed_save_leaves_the_previous_checkpoint_intact() {
    let params = Parameters::init(&NetworkConfig::micro(), 1).unwrap();
    let path = temp("keep.safetensors");
    Checkpoint::new(params.clone()).save(&path).unwrap();
    let before = std::fs::read(&path).unwrap();
    let mut broken = with_optimizer(&params);
    broken
        .optimizer
        .as_mut()
        .unwrap()
        .slots
        .get_mut("m")
        .unwrap()
        .pop();
    assert!(broken.save(&path).is_err());
    assert_eq!(std::fs::read(&path).unwrap(), before);
}

#[test]
fn flownets_encoder_replaces_exactly_the_nine_convolutions() {
    let cfg = NetworkConfig::micro();
    let donor = Parameters::init(&cfg, 99).unwrap();
    let path = temp("flownets.safetensors");
    let mut f = TensorFile::default();
    for (n, t) in donor
        .names
        .iter()
        .zip(&donor.tensors)
        .filter(|(n, _)| n.starts_with("encoder."))
    {
        f.insert_f32(n.clone(), t.clone());
    }
    f.insert_f32("encoder.conv6_1.weight", HostTensor::zeros(vec![2])); // FlowNetS has more layers: ignored
    f.write(&path).unwrap();
    let mut params = Parameters::init(&cfg, 1).unwrap();
    let fresh = params.clone();
    assert_eq!(flownets::load_encoder(&mut params, &path).unwrap(), 18);
    for (i, n) in params.names.iter().enumerate() {
        let want = if n.starts_with("encoder.") {
            &donor.tensors[i]
        } else {
            &fresh.tensors[i]
        };
        assert_eq!(&params.tensors[i], want, "{n}");
    }
    let mut wrong = Parameters::init(&NetworkConfig::tiny(), 1).unwrap();
    let err = format!(
        "{:#}",
        flownets::load_encoder(&mut wrong, &path).unwrap_err()
    );
    assert!(err.contains("encoder.conv1.weight"), "{err}");
}

fn recipe_config() -> NetworkConfig {
    NetworkConfig {
        batch_norm: true,
        standardised_targets: true,
        ..NetworkConfig::micro()
    }
}

/// Parameters with buffers away from their initial values.
fn recipe_params(seed: u64) -> Parameters {
    let mut p = Parameters::init(&recipe_config(), seed).unwrap();
    for (k, t) in p.buffers.iter_mut().enumerate() {
        t.data
            .iter_mut()
            .enumerate()
            .for_each(|(i, v)| *v += 0.01 * (k + i) as f32);
    }
    p.batches_tracked = 42;
    p
}

#[test]
fn batch_norm_buffers_and_target_statistics_round_trip_under_pytorch_names() {
    let params = recipe_params(3);
    let ck = with_optimizer(&params);
    let path = temp("recipe.safetensors");
    ck.save(&path).unwrap();
    let back = Checkpoint::load(&path).unwrap();
    assert_eq!(back, ck);
    let f = TensorFile::read(&path).unwrap();
    match &f.tensors["encoder.conv4_1.bn.num_batches_tracked"] {
        StoredTensor::I64 { shape, data } => {
            assert_eq!((shape.as_slice(), data.as_slice()), (&[][..], &[42i64][..]))
        }
        other => panic!("num_batches_tracked stored as {other:?}"),
    }
    for name in [
        "encoder.conv1.bn.weight",
        "encoder.conv1.bn.bias",
        "encoder.conv1.bn.running_mean",
        "encoder.conv1.bn.running_var",
        "head.target_mean",
        "head.target_std",
    ] {
        assert!(f.tensors.contains_key(name), "{name}");
    }
    assert!(!f.tensors.contains_key("encoder.conv1.bias"));
    // Buffers get no optimizer state: Adam never sees them.
    assert!(!f
        .tensors
        .keys()
        .any(|k| k.starts_with("optim.") && (k.contains("running_") || k.contains("target_"))));

    let mut missing = f.clone();
    missing.tensors.remove("head.target_std");
    let err = format!("{:#}", Checkpoint::from_file(&missing, &path).unwrap_err());
    assert!(
        err.contains("head.target_std") && err.contains("recipe.safetensors"),
        "{err}"
    );
    let mut negative = f.clone();
    negative.insert_f32(
        "encoder.conv2.bn.running_var",
        HostTensor::new(vec![6], vec![1.0, -1.0, 1.0, 1.0, 1.0, 1.0]),
    );
    let err = format!("{:#}", Checkpoint::from_file(&negative, &path).unwrap_err());
    assert!(err.contains("encoder.conv2.bn.running_var"), "{err}");
}

#[test]
fn a_checkpoint_written_before_the_recipe_options_loads_unchanged() {
    let params = Parameters::init(&NetworkConfig::micro(), 4).unwrap();
    let mut f = with_optimizer(&params).to_file().unwrap();
    // The config JSON as written before the fields existed.
    let mut cfg: serde_json::Value = serde_json::from_str(&f.metadata["uvo_config"]).unwrap();
    let obj = cfg.as_object_mut().unwrap();
    assert!(obj.remove("batch_norm").is_some() && obj.remove("standardised_targets").is_some());
    f.metadata
        .insert("uvo_config".into(), serde_json::to_string(&cfg).unwrap());
    let back = Checkpoint::from_file(&f, &temp("old.safetensors")).unwrap();
    assert_eq!(back, with_optimizer(&params));
    assert!(
        back.params.buffers.is_empty()
            && !back.params.config.batch_norm
            && !back.params.config.standardised_targets
    );
}

#[test]
fn flownets_encoder_with_batch_norm_loads_or_folds_and_a_mismatch_is_refused() {
    let donor = recipe_params(5);
    let path = temp("flownets-bn.safetensors");
    let mut f = TensorFile::default();
    for (n, t) in donor
        .names
        .iter()
        .zip(&donor.tensors)
        .chain(donor.buffer_names.iter().zip(&donor.buffers))
        .filter(|(n, _)| n.starts_with("encoder."))
    {
        f.insert_f32(n.clone(), t.clone());
    }
    f.tensors.insert(
        "encoder.conv1.bn.num_batches_tracked".into(),
        StoredTensor::I64 {
            shape: vec![],
            data: vec![7],
        },
    );
    f.write(&path).unwrap();

    // A batch-norm config takes weights, scale, shift and running statistics.
    let mut params = Parameters::init(&recipe_config(), 1).unwrap();
    assert_eq!(flownets::load_encoder(&mut params, &path).unwrap(), 45);
    for (n, t) in params
        .names
        .iter()
        .zip(&params.tensors)
        .chain(params.buffer_names.iter().zip(&params.buffers))
    {
        if n.starts_with("encoder.") {
            let want = donor.get(n).or_else(|| donor.buffer(n)).unwrap();
            assert_eq!(t, want, "{n}");
        }
    }
    assert_eq!(params.batches_tracked, 7);
    assert_eq!(
        params.buffer("head.target_std").unwrap().data,
        vec![1.0; 6],
        "the head's buffers are not the encoder's"
    );

    // A plain config folds the file's inference-mode batch norm into its convs.
    let mut plain = Parameters::init(&NetworkConfig::micro(), 1).unwrap();
    assert_eq!(flownets::load_encoder(&mut plain, &path).unwrap(), 45);
    let folded = donor.folded().unwrap();
    for (n, t) in plain
        .names
        .iter()
        .zip(&plain.tensors)
        .filter(|(n, _)| n.starts_with("encoder."))
    {
        assert_eq!(t, folded.get(n).unwrap(), "{n}");
    }

    // A batch-norm config refuses a plain encoder file.
    let plain_file = temp("flownets-plain.safetensors");
    let mut g = TensorFile::default();
    for (n, t) in plain
        .names
        .iter()
        .zip(&plain.tensors)
        .filter(|(n, _)| n.starts_with("encoder."))
    {
        g.insert_f32(n.clone(), t.clone());
    }
    g.write(&plain_file).unwrap();
    let err = format!(
        "{:#}",
        flownets::load_encoder(&mut params, &plain_file).unwrap_err()
    );
    assert!(
        err.contains("batch_norm") && err.contains("flownets-plain.safetensors"),
        "{err}"
    );
}
