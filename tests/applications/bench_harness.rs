//! The benchmark harness: the timer returns one positive sample per replay,
//! the median is the median, the FMA probe and the report have the fields
//! of issue 9, network steps are timed into `"steps"` (on the micro preset,
//! so in seconds) and `uvo bench` resolves its networks before timing.
//! (No speed is asserted: speed is measured by `uvo bench`.)

use uvo::bench::report::{AdapterSummary, KernelFigure, Report, StepFigure};
use uvo::bench::steps::{self, SizeOverrides, StepSize};
use uvo::bench::{ceiling, timer};
use uvo::gpu::Gpu;
use uvo::ops::conv2d::{self, fit_workgroup, Conv2dShape};

#[test]
fn median_of_odd_and_even_counts() {
    assert_eq!(timer::median(&[3.0, 1.0, 2.0]), 2.0);
    assert_eq!(timer::median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
    assert!(timer::median(&[]).is_nan());
}

#[test]
fn timer_gives_one_positive_sample_per_replay() {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let s = Conv2dShape {
        batch: 1,
        in_channels: 3,
        in_h: 9,
        in_w: 11,
        out_channels: 5,
        kernel_h: 3,
        kernel_w: 3,
        stride: 1,
        padding: 1,
    };
    let b = uvo::bench::cases::ConvBuffers::new(&gpu, &s, 3);
    let d = conv2d::forward(
        &gpu,
        &s,
        &b.x,
        &b.w,
        &b.b,
        &b.y,
        true,
        &conv2d::Launch::TUNED,
    )
    .unwrap();
    let t = timer::time(&gpu, &d, 1, 4).unwrap();
    assert_eq!(t.samples_ms.len(), 4);
    assert_eq!(t.wall_ms.len(), 4);
    assert!(
        t.samples_ms.iter().all(|&v| v > 0.0 && v.is_finite()),
        "{:?} ({:?})",
        t.samples_ms,
        t.clock
    );
    assert!(
        timer::time(&gpu, &d, 0, 0).is_err(),
        "zero replays is an error"
    );
}

#[test]
fn fma_probe_reports_a_finite_ceiling() {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let c = ceiling::measure(&gpu, 1).unwrap();
    assert!(c.gflops.is_finite() && c.gflops > 0.0, "{}", c.gflops);
}

#[test]
fn report_json_has_the_issue_9_fields() {
    let r = Report {
        adapter: AdapterSummary {
            name: "a".into(),
            backend: "vulkan".into(),
            device_type: "cpu".into(),
        },
        timing: "wall-clock".into(),
        conv_tiles: "rules".into(),
        conv_operands: "textures".into(),
        ceiling_gflops: 100.0,
        kernels: vec![KernelFigure {
            name: "conv2d_fwd".into(),
            shape: "s".into(),
            median_ms: 2.0,
            gflops: 15.0,
            ratio_to_ceiling: 0.15,
            replays: 5,
        }],
        steps: vec![StepFigure {
            preset: "tiny".into(),
            train_ms_per_pair: 80.0,
            infer_ms_per_pair: 25.0,
            batch: 8,
            pairs_per_sequence: 5,
            reps: 3,
            parameters: 1000,
            train_peak_bytes: 64_000,
            infer_peak_bytes: 1024,
        }],
        stream: vec![],
    };
    let v: serde_json::Value = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
    for key in ["name", "backend", "device_type"] {
        assert!(v["adapter"][key].is_string(), "adapter.{key}");
    }
    assert!(v["ceiling_gflops"].is_number());
    assert_eq!(v["conv_operands"], "textures");
    for key in ["name", "shape"] {
        assert!(v["kernels"][0][key].is_string(), "kernels[0].{key}");
    }
    for key in ["median_ms", "gflops", "ratio_to_ceiling"] {
        assert!(v["kernels"][0][key].is_number(), "kernels[0].{key}");
    }
    assert_step_fields(&v["steps"][0]);
    assert_eq!(v["steps"][0]["preset"], "tiny");
}

fn assert_step_fields(step: &serde_json::Value) {
    assert!(step["preset"].is_string(), "steps[].preset in {step}");
    for key in ["train_ms_per_pair", "infer_ms_per_pair"] {
        let ms = step[key]
            .as_f64()
            .unwrap_or_else(|| panic!("steps[].{key} in {step}"));
        assert!(ms > 0.0 && ms.is_finite(), "steps[].{key} = {ms}");
    }
    for key in [
        "batch",
        "pairs_per_sequence",
        "reps",
        "parameters",
        "train_peak_bytes",
        "infer_peak_bytes",
    ] {
        assert!(
            step[key].as_u64().is_some_and(|n| n > 0),
            "steps[].{key} in {step}"
        );
    }
    // Training holds the parameters, their gradients and two Adam moments
    // besides what inference holds.
    let (train, infer, params) = (
        step["train_peak_bytes"].as_u64().unwrap(),
        step["infer_peak_bytes"].as_u64().unwrap(),
        step["parameters"].as_u64().unwrap(),
    );
    assert!(
        train >= infer + 3 * 4 * params,
        "train {train} B vs infer {infer} B with {params} parameters"
    );
}

#[test]
fn network_steps_fill_the_report() {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let networks = steps::cases(&["micro".to_string()], SizeOverrides::default(), true).unwrap();
    let stream = vec![uvo::bench::stream::StreamCase {
        preset: "micro".into(),
        config: networks[0].config.clone(),
        frames: 3,
    }];
    let opts = uvo::bench::Options {
        quick: true,
        kernels: false,
        steps: networks,
        stream,
    };
    let mut heard = Vec::new();
    let report = uvo::bench::run(&gpu, &opts, |p| {
        heard.push(match p {
            uvo::bench::Progress::Kernel(_) => "kernel",
            uvo::bench::Progress::StepStart(_) => "start",
            uvo::bench::Progress::Step(_) => "step",
            uvo::bench::Progress::StreamStart(_) => "stream start",
            uvo::bench::Progress::Stream(_) => "stream",
        })
    })
    .unwrap();
    assert_eq!(heard, ["start", "step", "stream start", "stream"]);
    let v: serde_json::Value = serde_json::to_value(&report).unwrap();
    assert_eq!(v["stream"][0]["preset"], "micro");
    assert_eq!(v["stream"][0]["frames"], 3);
    assert_eq!(v["kernels"], serde_json::json!([]));
    assert!(v["ceiling_gflops"].as_f64().is_some_and(|g| g > 0.0));
    let all = v["steps"].as_array().unwrap();
    assert_eq!(all.len(), 1);
    assert_step_fields(&all[0]);
    assert_eq!(all[0]["preset"], "micro");
    assert_eq!(
        (
            all[0]["batch"].as_u64(),
            all[0]["pairs_per_sequence"].as_u64(),
            all[0]["reps"].as_u64()
        ),
        (Some(1), Some(2), Some(1))
    );
    let micro = uvo::model::Parameters::init(&uvo::model::NetworkConfig::micro(), 0)
        .unwrap()
        .count();
    assert_eq!(all[0]["parameters"].as_u64(), Some(micro as u64));
}

#[test]
fn network_sizes_default_per_preset_and_follow_overrides() {
    assert_eq!(
        StepSize::default_for("tiny", false),
        StepSize {
            batch: 8,
            steps: 5,
            reps: 3
        }
    );
    assert_eq!(StepSize::default_for("paper", false).batch, 2);
    assert_eq!(StepSize::default_for("paper", true), StepSize::QUICK);
    let presets = ["tiny".to_string(), "paper".to_string()];
    let c = steps::cases(&presets, SizeOverrides::default(), false).unwrap();
    assert_eq!(
        c.iter().map(|c| c.preset.as_str()).collect::<Vec<_>>(),
        ["tiny", "paper"]
    );
    assert_eq!(c[1].config, uvo::model::NetworkConfig::paper());
    let c = steps::cases(
        &presets,
        SizeOverrides {
            batch: Some(3),
            steps: None,
            reps: Some(2),
        },
        false,
    )
    .unwrap();
    assert_eq!(
        c[0].size,
        StepSize {
            batch: 3,
            steps: 5,
            reps: 2
        }
    );
    assert_eq!(
        c[1].size,
        StepSize {
            batch: 3,
            steps: 5,
            reps: 2
        }
    );
    let e = steps::cases(
        &["tiny".to_string(), "tinny".to_string()],
        SizeOverrides::default(),
        false,
    )
    .unwrap_err();
    assert!(format!("{e:#}").contains("tinny"), "{e:#}");
    let e = steps::cases(
        &presets,
        SizeOverrides {
            batch: Some(0),
            ..Default::default()
        },
        false,
    )
    .unwrap_err();
    assert!(format!("{e:#}").contains("--batch"), "{e:#}");
}

fn uvo_bench(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_uvo"))
        .arg("bench")
        .args(args)
        .output()
        .expect("run uvo")
}

#[test]
fn uvo_bench_json_carries_the_steps() {
    let out = uvo_bench(&["--json", "--quick", "--no-kernels", "--presets", "micro"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_slice(&out.stdout).expect("stdout is one JSON object");
    assert_eq!(v["kernels"], serde_json::json!([]));
    assert_eq!(v["steps"].as_array().map(|a| a.len()), Some(1));
    assert_step_fields(&v["steps"][0]);
}

#[test]
fn uvo_bench_refuses_an_unknown_network_before_timing() {
    let out = uvo_bench(&["--json", "--presets", "tiny,nope"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("nope") && err.contains("--presets"), "{err}");
    assert!(
        out.stdout.is_empty(),
        "nothing timed: {}",
        String::from_utf8_lossy(&out.stdout)
    );
}

#[test]
fn workgroup_fits_the_columns() {
    // 6656 positions of 8 per lane fill 64-lane workgroups exactly.
    assert_eq!(fit_workgroup(6656, 8, 8, 64), 64);
    // 208 positions: 64 x 8 would idle 60 % of the lanes; 32 x 8 idles 19 %,
    // as do 16 and 8, so the largest least wasteful one.
    assert_eq!(fit_workgroup(208, 8, 8, 64), 32);
    // Never below the minimum.
    assert_eq!(fit_workgroup(3, 8, 64, 64), 64);
}

#[test]
fn streaming_times_every_frame_of_the_micro_network() {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let case = uvo::bench::stream::StreamCase {
        preset: "micro".into(),
        config: uvo::model::NetworkConfig::micro(),
        frames: 7,
    };
    let f = uvo::bench::stream::measure(&gpu, &case).unwrap();
    assert_eq!((f.preset.as_str(), f.frames), ("micro", 7));
    assert!(
        f.median_ms > 0.0 && f.median_ms <= f.p99_ms && f.p99_ms <= f.max_ms,
        "{f:?}"
    );
    assert!(f.startup_ms > 0.0 && f.first_ms > 0.0, "{f:?}");
    let zero = uvo::bench::stream::StreamCase { frames: 0, ..case };
    assert!(uvo::bench::stream::measure(&gpu, &zero).is_err());
    // In the report's JSON as issue 28 names it.
    let v = serde_json::to_value(&f).unwrap();
    for key in ["median_ms", "p99_ms", "frames"] {
        assert!(v[key].is_number(), "{key}");
    }
}
