//! The benchmark harness: the timer returns one positive sample per replay,
//! the median is the median, the FMA probe and the report have the fields
//! of issue 9. (No speed is asserted: speed is measured by `uvo bench`.)

use uvo::bench::report::{AdapterSummary, KernelFigure, Report};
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
    let s = Conv2dShape { batch: 1, in_channels: 3, in_h: 9, in_w: 11, out_channels: 5, kernel_h: 3, kernel_w: 3, stride: 1, padding: 1 };
    let b = uvo::bench::cases::ConvBuffers::new(&gpu, &s, 3);
    let d = conv2d::forward(&gpu, &s, &b.x, &b.w, &b.b, &b.y, true).unwrap();
    let t = timer::time(&gpu, &d, 1, 4).unwrap();
    assert_eq!(t.samples_ms.len(), 4);
    assert_eq!(t.wall_ms.len(), 4);
    assert!(t.samples_ms.iter().all(|&v| v > 0.0 && v.is_finite()), "{:?} ({:?})", t.samples_ms, t.clock);
    assert!(timer::time(&gpu, &d, 0, 0).is_err(), "zero replays is an error");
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
        adapter: AdapterSummary { name: "a".into(), backend: "vulkan".into(), device_type: "cpu".into() },
        timing: "wall-clock".into(),
        ceiling_gflops: 100.0,
        kernels: vec![KernelFigure {
            name: "conv2d_fwd".into(),
            shape: "s".into(),
            median_ms: 2.0,
            gflops: 15.0,
            ratio_to_ceiling: 0.15,
            replays: 5,
        }],
        steps: vec![],
    };
    let v: serde_json::Value = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
    for key in ["name", "backend", "device_type"] {
        assert!(v["adapter"][key].is_string(), "adapter.{key}");
    }
    assert!(v["ceiling_gflops"].is_number());
    for key in ["name", "shape"] {
        assert!(v["kernels"][0][key].is_string(), "kernels[0].{key}");
    }
    for key in ["median_ms", "gflops", "ratio_to_ceiling"] {
        assert!(v["kernels"][0][key].is_number(), "kernels[0].{key}");
    }
    assert_eq!(v["steps"], serde_json::json!([]));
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
