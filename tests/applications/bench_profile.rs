//! `uvo bench --profile` on the `micro` preset (lavapipe in CI): the rows
//! add up to the profiled step, every dispatch of the step is in them, and
//! the trace is Chrome trace-event JSON with the expected events; the same
//! for the streaming step (`--profile --stream`).

use uvo::bench::profile::{profile_stream, profile_training, ProfileOptions, StepProfile};
use uvo::gpu::Gpu;

/// Every dispatch of the step is a row, and the rows are the step's parts:
/// their sum is the profiled step's mean (within 5 %).
fn assert_rows_are_the_step(p: &StepProfile) {
    let calls: usize = p
        .rows
        .iter()
        .filter(|r| !r.grid.is_empty())
        .map(|r| r.calls_per_step)
        .sum();
    assert_eq!(
        calls, p.dispatches_per_step,
        "every dispatch of the step is a row"
    );
    let rel = (p.rows_sum_ms - p.profiled_step_ms).abs() / p.profiled_step_ms;
    assert!(
        rel < 0.05,
        "rows sum {} ms vs profiled step {} ms",
        p.rows_sum_ms,
        p.profiled_step_ms
    );
}

#[test]
fn profile_rows_add_up_and_the_trace_parses() {
    let gpu = Gpu::shared().unwrap();
    let p = profile_training(
        &gpu,
        &ProfileOptions {
            preset: "micro".into(),
            batch: 2,
            seq_len: 3,
            steps: 3,
        },
    )
    .unwrap();
    assert_rows_are_the_step(&p);
    assert!(p
        .rows
        .iter()
        .all(|r| r.ms_per_step >= 0.0 && r.ms_per_step.is_finite()));
    for phase in ["forward", "backward", "optimizer", "host", "loss"] {
        assert!(p.rows.iter().any(|r| r.phase == phase), "no {phase} row");
    }
    assert!(p.plain_step_ms > 0.0 && p.plain_pairs_per_s > 0.0 && p.fma_ceiling_gflops > 0.0);
    // Convolutions count their FLOPs: their rows have a rate, host rows none.
    assert!(p
        .rows
        .iter()
        .any(|r| r.name.starts_with("conv2d_fwd") && r.gflops > 0.0 && r.ceiling_ratio > 0.0));
    assert!(p
        .rows
        .iter()
        .filter(|r| r.phase == "host")
        .all(|r| r.gflops == 0.0));
    // Kernel rows name their layer: the first conv's forward and weight gradient, the LSTM.
    for (phase, layer, kernel) in [
        ("forward", "encoder.conv1", "conv2d_fwd"),
        ("backward", "encoder.conv1", "conv2d_bwd_weight"),
        ("forward", "lstm.l0", "lstm"),
    ] {
        assert!(
            p.rows
                .iter()
                .any(|r| r.phase == phase && r.layer == layer && r.name.starts_with(kernel)),
            "no {phase} row of {layer} / {kernel}: {:?}",
            p.rows
                .iter()
                .map(|r| format!("{} {} {}", r.phase, r.layer, r.name))
                .collect::<Vec<_>>()
        );
    }
    assert!(p
        .rows
        .iter()
        .filter(|r| r.phase == "host")
        .all(|r| r.layer.is_empty()));
    let text = p.to_text(0.01);
    assert!(
        text.contains("rows sum") && text.contains("uninstrumented"),
        "{text}"
    );

    let trace: serde_json::Value = serde_json::from_str(&p.trace_json().unwrap()).unwrap();
    let events = trace["traceEvents"].as_array().unwrap();
    assert!(
        events.len() >= 3 * p.dispatches_per_step,
        "{} events",
        events.len()
    );
    assert!(events
        .iter()
        .all(|e| e["ph"] == "X" && e["dur"].as_f64().unwrap() >= 0.0 && e["name"].is_string()));
    assert!(events
        .iter()
        .any(|e| e["name"] == "upload images and targets"));
    assert!(events.iter().any(|e| e["name"]
        .as_str()
        .unwrap()
        .starts_with("encoder.conv1: conv2d_fwd")));
    let ts: Vec<f64> = events.iter().map(|e| e["ts"].as_f64().unwrap()).collect();
    assert!(ts.windows(2).all(|w| w[0] <= w[1]), "events in time order");
}

#[test]
fn the_streaming_profile_has_every_dispatch_of_the_odometry_step() {
    let gpu = Gpu::shared().unwrap();
    let p = profile_stream(
        &gpu,
        &ProfileOptions {
            preset: "micro".into(),
            batch: 1,
            seq_len: 1,
            steps: 4,
        },
    )
    .unwrap();
    assert!(p.what.starts_with("streaming step"), "{}", p.what);
    assert_eq!((p.batch, p.seq_len), (1, 1));
    assert_rows_are_the_step(&p);
    // Inference only: no loss, backward or optimizer rows.
    assert!(p
        .rows
        .iter()
        .all(|r| r.phase == "forward" || r.phase == "host"));
    for (layer, kernel) in [("encoder.conv1", "conv2d_fwd"), ("lstm.l0", "lstm")] {
        assert!(
            p.rows
                .iter()
                .any(|r| r.layer == layer && r.name.starts_with(kernel)),
            "no row of {layer} / {kernel}"
        );
    }
    for host in ["upload the frame pair", "read back the 12 outputs"] {
        assert!(
            p.rows.iter().any(|r| r.phase == "host" && r.name == host),
            "no {host} row"
        );
    }
    assert!(p.plain_step_ms > 0.0 && p.plain_pairs_per_s > 0.0);
    assert!(p.to_text(0.01).starts_with("streaming step"));
}
