//! Burn's wgpu backend on the kernel shapes of `uvo bench` (the `tiny`
//! encoder at 64x208, batch 8, and paper conv4_1 512->512 3x3 at 8x26,
//! batch 8) and the 1024^3 matmul; prints one JSON object with the median
//! time and GFLOP/s of each, in the shape of `uvo bench`'s `"kernels"`.
//!
//! Backward passes go through Burn's autodiff: a replay runs the forward
//! and the backward with only the input (data gradient) or only the weight
//! (weight gradient) tracked, and the backward's time is that replay's
//! median minus the forward's median on the same backend.

use burn::tensor::module::conv2d;
use burn::tensor::ops::ConvOptions;
use burn::tensor::{Device, DeviceKind, Distribution, Tensor};
use serde_json::{json, Value};
use std::time::Instant;


/// FlowNetS encoder layers: name, kernel, stride (padding = kernel / 2).
const LAYERS: [(&str, usize, usize); 9] = [
    ("conv1", 7, 2),
    ("conv2", 5, 2),
    ("conv3", 5, 2),
    ("conv3_1", 3, 1),
    ("conv4", 3, 2),
    ("conv4_1", 3, 1),
    ("conv5", 3, 2),
    ("conv5_1", 3, 1),
    ("conv6", 3, 2),
];
const TINY_WIDTHS: [usize; 9] = [16, 32, 64, 64, 128, 128, 128, 128, 256];
const TINY_HW: (usize, usize) = (64, 208);

#[derive(Clone, Debug)]
struct Conv {
    label: String,
    n: usize,
    ci: usize,
    h: usize,
    w: usize,
    co: usize,
    k: usize,
    s: usize,
}

impl Conv {
    fn p(&self) -> usize {
        self.k / 2
    }
    fn out_hw(&self) -> (usize, usize) {
        ((self.h + 2 * self.p() - self.k) / self.s + 1, (self.w + 2 * self.p() - self.k) / self.s + 1)
    }
    fn flops(&self) -> f64 {
        let (ho, wo) = self.out_hw();
        2.0 * (self.n * self.co * ho * wo * self.ci * self.k * self.k) as f64
    }
    /// The same wording as uvo's `bench::cases::describe`, so rows match.
    fn describe(&self) -> String {
        let (ho, wo) = self.out_hw();
        format!(
            "N={} Ci={} {}x{} -> Co={} {}x{}, k={}x{} s={} p={} ({})",
            self.n, self.ci, self.h, self.w, self.co, ho, wo, self.k, self.k, self.s, self.p(), self.label
        )
    }
    fn options(&self) -> ConvOptions<2> {
        ConvOptions::new([self.s, self.s], [self.p(), self.p()], [1, 1], 1)
    }
}

fn tiny_encoder(n: usize) -> Vec<Conv> {
    let (mut c, (mut h, mut w)) = (6, TINY_HW);
    let mut out = Vec::new();
    for (&(name, k, s), &co) in LAYERS.iter().zip(&TINY_WIDTHS) {
        let l = Conv { label: format!("tiny {name}"), n, ci: c, h, w, co, k, s };
        (c, (h, w)) = (co, l.out_hw());
        out.push(l);
    }
    out
}

fn paper_conv4_1(n: usize) -> Conv {
    Conv { label: "paper conv4_1".into(), n, ci: 512, h: 8, w: 26, co: 512, k: 3, s: 1 }
}

/// The cases of `uvo bench` (and of `uvo bench --quick`).
fn conv_cases(quick: bool) -> Vec<Conv> {
    if quick {
        let t = tiny_encoder(2);
        vec![t[0].clone(), t[3].clone(), t[5].clone(), paper_conv4_1(1)]
    } else {
        let mut v = tiny_encoder(8);
        v.push(paper_conv4_1(8));
        v
    }
}

fn sync(device: &Device) {
    device.sync().expect("device sync");
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Two warm-up runs (Burn autotunes and compiles on first use), then about
/// a second of replays (5 to 50, 3 when quick), as `uvo bench` does. `f`
/// syncs the device itself while its results are alive (a lazy backend
/// could otherwise skip work whose result is dropped unread).
fn time(quick: bool, f: &dyn Fn()) -> (f64, usize) {
    for _ in 0..2 {
        f();
    }
    let t0 = Instant::now();
    f();
    let first = t0.elapsed().as_secs_f64() * 1e3;
    let replays = if quick { 3 } else { ((1000.0 / first.max(1e-3)) as usize).clamp(5, 50) };
    let mut ms = Vec::with_capacity(replays);
    for _ in 0..replays {
        let t = Instant::now();
        f();
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    (median(ms), replays)
}

fn figure(name: &str, shape: String, median_ms: f64, replays: usize, flops: f64, note: Option<&str>) -> Value {
    // A backward taken as a difference of two noisy medians can come out at
    // or below zero; such a figure is reported as null, not as a speed.
    let gflops = (median_ms > 0.0).then(|| flops / (median_ms * 1e6));
    let mut v = json!({"name": name, "shape": shape, "median_ms": median_ms, "gflops": gflops, "replays": replays});
    if let Some(n) = note {
        v["note"] = json!(n);
    }
    eprintln!("  {:<18} {:>10.3} ms {:>8.2} GFLOP/s  {}", name, median_ms, gflops.unwrap_or(f64::NAN), v["shape"].as_str().unwrap_or(""));
    v
}

fn conv_figures(device: &Device, c: &Conv, quick: bool, out: &mut Vec<Value>) {
    let dist = Distribution::Uniform(-1.0, 1.0);
    // Tensors of an autodiff device (the plain forward is timed on it too,
    // so that the backward's figure is the difference of like with like).
    let ad = device.clone().autodiff();
    let x = Tensor::<4>::random([c.n, c.ci, c.h, c.w], dist, &ad);
    let w = Tensor::<4>::random([c.co, c.ci, c.k, c.k], dist, &ad);
    let b = Tensor::<1>::random([c.co], dist, &ad);
    let opts = c.options();

    let (fwd, r) = time(quick, &|| {
        let y = conv2d(x.clone(), w.clone(), Some(b.clone()), opts.clone());
        sync(&ad);
        drop(y);
    });
    out.push(figure("conv2d_fwd", c.describe(), fwd, r, c.flops(), None));

    let (fwd_bwd_data, r) = time(quick, &|| {
        let xt = x.clone().require_grad();
        let y = conv2d(xt.clone(), w.clone(), Some(b.clone()), opts.clone());
        let grads = y.backward();
        let dx = xt.grad(&grads).expect("input tracked");
        sync(&ad);
        drop(dx);
    });
    out.push(figure(
        "conv2d_bwd_data",
        c.describe(),
        fwd_bwd_data - fwd,
        r,
        c.flops(),
        Some("median of forward + backward (input tracked) minus the forward median"),
    ));

    let (fwd_bwd_weight, r) = time(quick, &|| {
        let wt = w.clone().require_grad();
        let y = conv2d(x.clone(), wt.clone(), Some(b.clone()), opts.clone());
        let grads = y.backward();
        let dw = wt.grad(&grads).expect("weight tracked");
        sync(&ad);
        drop(dw);
    });
    out.push(figure(
        "conv2d_bwd_weight",
        c.describe(),
        fwd_bwd_weight - fwd,
        r,
        c.flops(),
        Some("median of forward + backward (weight tracked) minus the forward median"),
    ));
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let device = Device::wgpu(DeviceKind::DefaultDevice);
    let mut kernels = Vec::new();
    for c in conv_cases(quick) {
        conv_figures(&device, &c, quick, &mut kernels);
    }
    let n = if quick { 256 } else { 1024 };
    let dist = Distribution::Uniform(-1.0, 1.0);
    let a = Tensor::<2>::random([n, n], dist, &device);
    let b = Tensor::<2>::random([n, n], dist, &device);
    let (ms, r) = time(quick, &|| {
        let c = a.clone().matmul(b.clone());
        sync(&device);
        drop(c);
    });
    kernels.push(figure("gemm", format!("M=N=K={n} (C = A B, row-major)"), ms, r, 2.0 * (n * n * n) as f64, None));
    let report = json!({
        "library": "burn (wgpu backend, Autodiff for the backward passes)",
        "device": format!("{device:?}"),
        "timing": "wall-clock (submit to sync)",
        "kernels": kernels,
    });
    println!("{}", serde_json::to_string_pretty(&report).expect("json"));
}
