//! Checkpoints: round trip with optimizer state, refusal of truncated and
//! mismatched files with errors naming the problem, FlowNetS encoder loading.

use std::collections::BTreeMap;
use std::path::PathBuf;
use uvo::model::checkpoint::OptimizerState;
use uvo::model::tensor_file::TensorFile;
use uvo::model::{flownets, Checkpoint, HostTensor, NetworkConfig, Parameters};

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("uvo-model-checkpoint-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn with_optimizer(params: &Parameters) -> Checkpoint {
    let m: Vec<HostTensor> = params.tensors.iter().map(|t| HostTensor::new(t.shape.clone(), t.data.iter().map(|v| v * 0.5).collect())).collect();
    let v: Vec<HostTensor> = params.tensors.iter().map(|t| HostTensor::new(t.shape.clone(), t.data.iter().map(|v| v * v).collect())).collect();
    let slots = BTreeMap::from([("m".to_string(), m), ("v".to_string(), v)]);
    Checkpoint { params: params.clone(), optimizer: Some(OptimizerState { settings_json: "{\"kind\":\"adam\"}".into(), step: 17, slots }) }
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
    assert!(err.contains("head.fc1.weight") && err.contains("[9, 14]"), "{err}");

    let mut f = good.clone();
    f.insert_f32("head.fc3.weight", HostTensor::zeros(vec![1]));
    let err = format!("{:#}", Checkpoint::from_file(&f, &path).unwrap_err());
    assert!(err.contains("head.fc3.weight"), "{err}");

    let mut f = good.clone();
    f.metadata.remove("uvo_config");
    let err = format!("{:#}", Checkpoint::from_file(&f, &path).unwrap_err());
    assert!(err.contains("uvo_config"), "{err}");

    let mut f = good;
    f.metadata.insert("uvo_config".into(), "{\"image_height\": 0}".into());
    assert!(Checkpoint::from_file(&f, &path).is_err());
}

#[test]
fn failed_save_leaves_the_previous_checkpoint_intact() {
    let params = Parameters::init(&NetworkConfig::micro(), 1).unwrap();
    let path = temp("keep.safetensors");
    Checkpoint::new(params.clone()).save(&path).unwrap();
    let before = std::fs::read(&path).unwrap();
    let mut broken = with_optimizer(&params);
    broken.optimizer.as_mut().unwrap().slots.get_mut("m").unwrap().pop();
    assert!(broken.save(&path).is_err());
    assert_eq!(std::fs::read(&path).unwrap(), before);
}

#[test]
fn flownets_encoder_replaces_exactly_the_nine_convolutions() {
    let cfg = NetworkConfig::micro();
    let donor = Parameters::init(&cfg, 99).unwrap();
    let path = temp("flownets.safetensors");
    let mut f = TensorFile::default();
    for (n, t) in donor.names.iter().zip(&donor.tensors).filter(|(n, _)| n.starts_with("encoder.")) {
        f.insert_f32(n.clone(), t.clone());
    }
    f.insert_f32("encoder.conv6_1.weight", HostTensor::zeros(vec![2])); // FlowNetS has more layers: ignored
    f.write(&path).unwrap();
    let mut params = Parameters::init(&cfg, 1).unwrap();
    let fresh = params.clone();
    assert_eq!(flownets::load_encoder(&mut params, &path).unwrap(), 18);
    for (i, n) in params.names.iter().enumerate() {
        let want = if n.starts_with("encoder.") { &donor.tensors[i] } else { &fresh.tensors[i] };
        assert_eq!(&params.tensors[i], want, "{n}");
    }
    let mut wrong = Parameters::init(&NetworkConfig::tiny(), 1).unwrap();
    let err = format!("{:#}", flownets::load_encoder(&mut wrong, &path).unwrap_err());
    assert!(err.contains("encoder.conv1.weight"), "{err}");
}
