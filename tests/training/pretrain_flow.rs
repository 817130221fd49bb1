//! `uvo pretrain-flow` end to end on a tiny world of translating textures
//! whose flow files the test writes: a few steps with a finite loss, an
//! encoder file that `load_encoder` reads into a `micro` network, a resumed
//! run bit-identical to an uninterrupted one, bad input refused naming the
//! option or file, and a learning check that could fail.

use crate::flow_support;
use flow_support::{temp_dir, translating_sequence};
use uvo::gpu::Gpu;
use uvo::model::flow_checkpoint::load_flow_checkpoint;
use uvo::model::flownets::load_encoder;
use uvo::model::{NetworkConfig, Parameters};
use uvo::train::flow_pretrain::{encoder_path, last_path, pretrain_flow, FlowPretrainOptions};

fn micro_world(root: &std::path::Path) {
    translating_sequence(root, "00", 5, 40, 24, (2, 1), 1);
    translating_sequence(root, "01", 5, 40, 24, (-1, 2), 2);
    translating_sequence(root, "02", 3, 40, 24, (1, -1), 3);
}

fn options(data: &std::path::Path, out: std::path::PathBuf) -> FlowPretrainOptions {
    let mut o =
        FlowPretrainOptions::new(data, vec!["00".into(), "01".into()], vec!["02".into()], out);
    o.preset = "micro".into();
    o.steps = 6;
    o.batch = 3;
    o.lr = 1e-3;
    o.warmup_steps = 2;
    o.checkpoint_every = 2;
    o.validate_every = 3;
    o.seed = 4;
    o
}

/// The metrics lines without the timing fields.
fn lines(run: &std::path::Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            let o = v.as_object_mut().unwrap();
            o.remove("seconds");
            o.remove("pairs_per_s");
            v
        })
        .collect()
}

#[test]
fn pretrain_flow_runs_writes_a_loadable_encoder_and_resumes_bit_identically() {
    let gpu = Gpu::shared().unwrap();
    let root = temp_dir("pretrain-flow");
    let data = root.join("data");
    micro_world(&data);

    let whole = pretrain_flow(&gpu, &options(&data, root.join("whole"))).unwrap();
    assert_eq!(
        (whole.step, whole.applied, whole.interrupted),
        (6, 6, false)
    );
    assert!(
        whole.losses.iter().all(|(_, l)| l.is_finite() && *l > 0.0),
        "{:?}",
        whole.losses
    );
    let v = whole.last_validation.clone().expect("validated at the end");
    assert_eq!(v.pairs, 2);
    assert!(v.epe.is_finite() && v.zero_flow_epe > 1.0, "{v:?}");

    let log = lines(&root.join("whole"));
    assert_eq!(log.len(), 6 + 2, "six step lines and two validation lines");
    let first = &log[0];
    for key in ["loss", "pairs_seen", "lr", "grad_norm"] {
        assert!(
            first.get(key).is_some(),
            "metrics line lacks {key}: {first}"
        );
    }
    assert_eq!(first["pairs_seen"], 3);
    assert!(
        first["epe_px"]["flow2"]
            .as_f64()
            .is_some_and(f64::is_finite),
        "{first}"
    );
    assert!(
        log[3]["validation"]["zero_flow_epe"].as_f64().is_some(),
        "{}",
        log[3]
    );

    // The encoder file loads into a fresh micro network for `uvo train --init-encoder`.
    let mut p = Parameters::init(&NetworkConfig::micro(), 0).unwrap();
    assert_eq!(
        load_encoder(&mut p, &encoder_path(&root.join("whole"))).unwrap(),
        18
    );
    let ck =
        load_flow_checkpoint(&last_path(&root.join("whole")), &NetworkConfig::micro()).unwrap();
    assert_eq!(
        p.get("encoder.conv3_1.weight"),
        ck.params.get("encoder.conv3_1.weight")
    );
    assert_eq!(ck.optimizer.as_ref().unwrap().step, 6);

    let mut half = options(&data, root.join("split"));
    half.stop_after = Some(4);
    let h = pretrain_flow(&gpu, &half).unwrap();
    assert_eq!((h.step, h.interrupted), (4, true));
    let mut rest = options(&data, root.join("split"));
    rest.resume = true;
    let r = pretrain_flow(&gpu, &rest).unwrap();
    assert_eq!((r.step, r.applied, r.interrupted), (6, 6, false));
    let a = load_flow_checkpoint(&last_path(&root.join("whole")), &NetworkConfig::micro()).unwrap();
    let b = load_flow_checkpoint(&last_path(&root.join("split")), &NetworkConfig::micro()).unwrap();
    assert!(
        a == b,
        "the resumed run's parameters or Adam state differ from the uninterrupted run's"
    );
    assert_eq!(lines(&root.join("whole")), lines(&root.join("split")));
    let losses: Vec<(u64, f32)> = h.losses.iter().chain(&r.losses).copied().collect();
    assert_eq!(losses, whole.losses);

    // Resuming with other options, or starting over a finished run, is refused.
    let mut other = options(&data, root.join("split"));
    other.resume = true;
    other.batch = 2;
    let err = format!("{:#}", pretrain_flow(&gpu, &other).unwrap_err());
    assert!(err.contains("batch"), "{err}");
    let err = format!(
        "{:#}",
        pretrain_flow(&gpu, &options(&data, root.join("whole"))).unwrap_err()
    );
    assert!(err.contains("--resume"), "{err}");
}

#[test]
fn bad_input_is_refused_naming_the_option_or_file() {
    let gpu = Gpu::shared().unwrap();
    let root = temp_dir("pretrain-flow-bad");
    let data = root.join("data");
    micro_world(&data);
    let err_of = |o: &FlowPretrainOptions| format!("{:#}", pretrain_flow(&gpu, o).unwrap_err());

    // A sequence without flow files: the message says how to make them.
    let seq = data.join("sequences/03/image_2");
    std::fs::create_dir_all(&seq).unwrap();
    for f in ["000000.png", "000001.png"] {
        std::fs::copy(data.join("sequences/00/image_2").join(f), seq.join(f)).unwrap();
    }
    let mut o = options(&data, root.join("a"));
    o.train = vec!["03".into()];
    let err = err_of(&o);
    assert!(
        err.contains("--train") && err.contains("uvo synth --flow") && err.contains("000001.png"),
        "{err}"
    );

    // One flow file missing in the middle of a sequence: that file is named.
    std::fs::remove_file(data.join("sequences/01/flow/000003.png")).unwrap();
    let mut o = options(&data, root.join("b"));
    o.train = vec!["01".into()];
    let err = err_of(&o);
    assert!(err.contains("sequences/01/flow/000003.png"), "{err}");

    // A flow file of the wrong size.
    let small = uvo::data::flow::FlowField {
        width: 4,
        height: 3,
        u: vec![0.0; 12],
        v: vec![0.0; 12],
        valid: vec![true; 12],
    };
    uvo::data::flow::write_flow_png(&data.join("sequences/00/flow/000002.png"), &small).unwrap();
    let err = err_of(&options(&data, root.join("c")));
    assert!(
        err.contains("sequences/00/flow/000002.png") && err.contains("4x3"),
        "{err}"
    );

    let mut o = options(&data, root.join("d"));
    o.preset = "small".into();
    let err = err_of(&o);
    assert!(err.contains("--resize"), "{err}");
    let mut o = options(&data, root.join("e"));
    o.val = vec!["99".into()];
    assert!(err_of(&o).contains("--val"));
    let mut o = options(&data, root.join("f"));
    o.batch = 0;
    assert!(err_of(&o).contains("--batch"));
    let mut o = options(&data, root.join("g"));
    o.mirror_probability = 1.5;
    assert!(err_of(&o).contains("--mirror"));
    let mut o = options(&data, root.join("h"));
    o.preset = "nope".into();
    assert!(err_of(&o).contains("--preset"));
    let mut o = options(&data, root.join("i"));
    o.resume = true;
    assert!(err_of(&o).contains("--resume"));
}

#[test]
fn a_translation_is_learned_from_the_frames_well_below_the_zero_flow_baseline() {
    // Every pair moves by (3, 1) pixels; validation on a texture never seen.
    // Zero flow scores sqrt(10) = 3.16 px. Half the training pairs are
    // mirrored (moving by (-3, 1)), so a constant output (the decoder's
    // biases alone) cannot do better than about 3 px on the unmirrored
    // held-out pairs: going below half the baseline takes reading the motion
    // from the frames. A wrong gradient or sign stays at the baseline or above.
    let gpu = Gpu::shared().unwrap();
    let root = temp_dir("pretrain-flow-learn");
    let data = root.join("data");
    translating_sequence(&data, "00", 9, 40, 24, (3, 1), 11);
    translating_sequence(&data, "01", 9, 40, 24, (3, 1), 12);
    translating_sequence(&data, "02", 5, 40, 24, (3, 1), 13);
    let mut o = options(&data, root.join("run"));
    o.steps = 80;
    o.batch = 4;
    o.lr = 2e-3;
    o.warmup_steps = 5;
    o.mirror_probability = 0.5;
    o.validate_every = 0;
    o.checkpoint_every = 100;
    let out = pretrain_flow(&gpu, &o).unwrap();
    let v = out.last_validation.unwrap();
    eprintln!(
        "after 80 steps: held-out EPE {:.3} px, zero flow {:.3} px; losses {:?}",
        v.epe, v.zero_flow_epe, out.losses
    );
    assert!((v.zero_flow_epe - 10f64.sqrt()).abs() < 1e-6, "{v:?}");
    assert!(
        v.epe < 0.5 * v.zero_flow_epe,
        "held-out EPE {} is not clearly below the zero-flow baseline {}",
        v.epe,
        v.zero_flow_epe
    );
}

#[test]
fn resize_scales_images_and_flow_vectors_to_the_network() {
    // 80x48 frames moving by (4, 2) px are the micro network's 40x24 moving
    // by (2, 1): zero flow scores sqrt(5) px on the held-out pair.
    let gpu = Gpu::shared().unwrap();
    let root = temp_dir("pretrain-flow-resize");
    let data = root.join("data");
    translating_sequence(&data, "00", 3, 80, 48, (4, 2), 21);
    translating_sequence(&data, "01", 2, 80, 48, (4, 2), 22);
    let mut o = FlowPretrainOptions::new(
        &data,
        vec!["00".into()],
        vec!["01".into()],
        root.join("run"),
    );
    o.preset = "micro".into();
    o.steps = 1;
    o.batch = 2;
    o.resize = true;
    let v = pretrain_flow(&gpu, &o).unwrap().last_validation.unwrap();
    assert!((v.zero_flow_epe - 5f64.sqrt()).abs() < 1e-6, "{v:?}");
    assert!(
        v.pixels > 0 && v.pixels < 40 * 24,
        "the border leaving the frame is invalid: {v:?}"
    );
}
