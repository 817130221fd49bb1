//! `uvo train --bn-refresh-batches`: the refresh changes what is validated
//! and kept, never what is trained, and the kept average's running
//! statistics are those of the refresh batches drawn for the run's seed.

use crate::train_support;
use train_support::{micro_world, step_lines, temp_dir};
use uvo::data::cache::CachePolicy;
use uvo::data::kitti::Camera;
use uvo::data::sampler::{SamplerConfig, WindowSource};
use uvo::gpu::Gpu;
use uvo::model::network::{Network, NetworkOptions};
use uvo::model::{Checkpoint, NetworkConfig};
use uvo::train::batch_norm_refresh::BatchNormRefresh;
use uvo::train::{train, TrainOptions};

#[test]
fn a_refresh_changes_the_kept_statistics_and_nothing_trained() {
    let gpu = Gpu::shared().unwrap();
    let root = temp_dir("train-bn-refresh");
    let data = root.join("data");
    micro_world(&data, 3, 12, 7);
    let cfg = NetworkConfig {
        batch_norm: true,
        standardised_targets: true,
        ..NetworkConfig::micro()
    };
    let toml = root.join("micro-bn.toml");
    std::fs::write(&toml, cfg.to_toml_string()).unwrap();
    let options = |out: &str, refresh: usize| {
        let mut o = TrainOptions::new(
            &data,
            vec!["00".into(), "01".into()],
            vec!["02".into()],
            root.join(out),
        );
        o.preset = toml.display().to_string();
        o.steps = Some(4);
        o.batch = 2;
        o.seq_len = 3;
        o.window = 2;
        o.validate_every = 2;
        o.checkpoint_every = 2;
        o.ema_decay = 0.5;
        o.seed = 4;
        o.bn_refresh_batches = refresh;
        o
    };
    let plain = options("plain", 0);
    let refreshed = options("refreshed", 3);
    train(&gpu, &plain).unwrap();
    train(&gpu, &refreshed).unwrap();

    let last = |o: &TrainOptions| Checkpoint::load(&o.out.join("last.safetensors")).unwrap();
    assert!(
        last(&plain) == last(&refreshed),
        "the refresh changed the training"
    );
    let training_lines = |o: &TrainOptions| {
        step_lines(&o.out)
            .into_iter()
            .filter(|l| l.get("validation").is_none())
            .collect::<Vec<_>>()
    };
    assert_eq!(training_lines(&plain), training_lines(&refreshed));

    let average = |o: &TrainOptions| {
        Checkpoint::load(&o.out.join("average.safetensors"))
            .unwrap()
            .params
    };
    let (a, b) = (average(&plain), average(&refreshed));
    assert_eq!(a.tensors, b.tensors, "the same averaged weights");
    assert_ne!(
        a.buffers, b.buffers,
        "the refresh must replace the running statistics"
    );

    let source = WindowSource::load(
        &data,
        &refreshed.train,
        Camera::LeftColour,
        cfg.image_width as u32,
        cfg.image_height as u32,
        &CachePolicy::Off,
        SamplerConfig {
            seq_len: refreshed.seq_len,
            batch: refreshed.batch,
            seed: refreshed.seed,
            jitter: refreshed.jitter,
            mirror_probability: refreshed.mirror_probability,
            reverse_probability: refreshed.reverse_probability,
            ..SamplerConfig::default()
        },
    )
    .unwrap();
    let net = Network::new(
        &gpu,
        &cfg,
        refreshed.batch,
        refreshed.seq_len,
        NetworkOptions {
            backward: true,
            ..Default::default()
        },
    )
    .unwrap();
    net.set_parameters(&a).unwrap();
    let want = BatchNormRefresh::draw(&source, 3, refreshed.seed)
        .unwrap()
        .refreshed(&net, a.clone())
        .unwrap();
    for (name, (got, want)) in b
        .buffer_names
        .iter()
        .zip(b.buffers.iter().zip(&want.buffers))
    {
        let worst = got
            .data
            .iter()
            .zip(&want.data)
            .map(|(x, y)| (x - y).abs() / y.abs().max(1e-3))
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "{name}: relative difference {worst}");
    }
}
