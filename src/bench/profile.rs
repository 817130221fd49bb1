//! `uvo bench --profile`: where the time of a training step goes, dispatch
//! by dispatch. The step is the one `uvo train` runs (images and targets
//! uploaded, one plan of forward, loss, backward, Adam and running
//! statistics, then one readback of the loss and the optimizer's scalars);
//! each of its dispatches gets a compute pass of its own with GPU timestamps
//! around it where the adapter has them and they can be trusted (else one
//! submit per dispatch, timed by the host clock; see
//! [`super::timer::clock_of`]). Host phases are rows of their own, and a submit's wall
//! time beyond its kernels ("submit + wait overhead") too, so the rows add up
//! to the profiled step. The same step without the instrumentation is timed
//! in the same run, for the cost of the instrumentation itself.

use super::timer::{clock_of, median, Clock};
use crate::gpu::{Dispatch, Gpu};
use crate::graph::{Part, Phase, TensorId};
use crate::model::compiled::CompiledModel;
use crate::model::network::{Network, NetworkOptions};
use crate::model::{NetworkConfig, Parameters};
use crate::ops::optim::{OptimizerSettings, Schedule};
use crate::ops::uvo_loss::{LossConfig, LossKind};
use anyhow::{ensure, Context as _, Result};
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Instant;

#[derive(Clone, Debug)]
pub struct ProfileOptions {
    pub preset: String,
    pub batch: usize,
    pub seq_len: usize,
    /// Profiled steps after one warm-up step (medians over them).
    pub steps: usize,
}

/// One row: a kernel at one grid in one phase, or a host phase.
#[derive(Clone, Debug, Serialize)]
pub struct ProfileRow {
    /// `forward`, `backward+update` or `host`.
    pub phase: String,
    /// The network layer the dispatches belong to (`encoder.conv1`,
    /// `lstm.l0`, ...; empty for host rows and the optimizer).
    pub layer: String,
    pub name: String,
    /// Workgroup grid of the dispatch (empty for host rows).
    pub grid: String,
    pub calls_per_step: usize,
    pub ms_per_step: f64,
    /// Of the profiled step.
    pub share: f64,
    /// Where the op counts its FLOPs (convolutions, GEMMs), else 0.
    pub gflops: f64,
    /// `gflops` over the adapter's FMA ceiling measured in the same run.
    pub ceiling_ratio: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct StepProfile {
    /// What was profiled: a training step, or a streaming step of `Odometry`.
    pub what: String,
    pub adapter: String,
    pub clock: Clock,
    pub preset: String,
    pub batch: usize,
    pub seq_len: usize,
    pub steps: usize,
    pub dispatches_per_step: usize,
    /// Wall time of the instrumented step: the mean (what the rows add up to) and the median.
    pub profiled_step_ms: f64,
    pub profiled_step_median_ms: f64,
    /// The sum of the rows (each a mean over the profiled steps).
    pub rows_sum_ms: f64,
    /// Median wall time of the same step without instrumentation (as `uvo train` runs it).
    pub plain_step_ms: f64,
    pub plain_pairs_per_s: f64,
    /// The FMA probe's GFLOP/s on this adapter, measured before the steps.
    pub fma_ceiling_gflops: f64,
    pub rows: Vec<ProfileRow>,
    #[serde(skip)]
    pub trace: Vec<TraceEvent>,
}

/// A Chrome trace-event "complete" event (Perfetto, chrome://tracing).
#[derive(Clone, Debug, Serialize)]
pub struct TraceEvent {
    pub name: String,
    pub cat: String,
    pub ph: &'static str,
    /// Microseconds from the start of the first profiled step.
    pub ts: f64,
    pub dur: f64,
    pub pid: u32,
    pub tid: u32,
}

/// Per-dispatch milliseconds of one instrumented run of `dispatches`, and its wall time.
fn time_each(gpu: &Gpu, dispatches: &[Dispatch]) -> Result<(Vec<f64>, f64)> {
    let live: Vec<&Dispatch> = dispatches
        .iter()
        .filter(|d| d.workgroups.iter().all(|&w| w > 0))
        .collect();
    let t0 = Instant::now();
    let mut ms = Vec::with_capacity(live.len());
    match clock_of(gpu) {
        Clock::GpuTimestamps => {
            // Two timestamps a dispatch; a query set holds at most 4096.
            for chunk in live.chunks(2048) {
                let queries = gpu.device.create_query_set(&wgpu::QuerySetDescriptor {
                    label: Some("uvo.profile"),
                    ty: wgpu::QueryType::Timestamp,
                    count: (2 * chunk.len()) as u32,
                });
                let mut enc = gpu
                    .device
                    .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                        label: Some("uvo.profile"),
                    });
                for (i, d) in chunk.iter().enumerate() {
                    let timestamp_writes = wgpu::ComputePassTimestampWrites {
                        query_set: &queries,
                        beginning_of_pass_write_index: Some((2 * i) as u32),
                        end_of_pass_write_index: Some((2 * i + 1) as u32),
                    };
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                        label: Some(d.label),
                        timestamp_writes: Some(timestamp_writes),
                    });
                    pass.set_pipeline(&d.pipeline);
                    pass.set_bind_group(0, &d.bind_group, &[]);
                    pass.dispatch_workgroups(d.workgroups[0], d.workgroups[1], d.workgroups[2]);
                }
                let bytes = (2 * chunk.len() * 8) as u64;
                let resolve = gpu.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("uvo.profile.resolve"),
                    size: bytes,
                    usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                    mapped_at_creation: false,
                });
                enc.resolve_query_set(&queries, 0..(2 * chunk.len()) as u32, &resolve, 0);
                gpu.queue.submit([enc.finish()]);
                let raw = gpu
                    .read_bytes(&resolve, 0, bytes)
                    .context("reading the profile's timestamps")?;
                let ticks: &[u64] = bytemuck::cast_slice(&raw);
                let ns = gpu.queue.get_timestamp_period() as f64;
                ms.extend(
                    ticks
                        .chunks(2)
                        .map(|p| p[1].saturating_sub(p[0]) as f64 * ns * 1e-6),
                );
            }
        }
        Clock::WallClock => {
            for d in &live {
                let t = Instant::now();
                gpu.run(std::slice::from_ref(*d))?;
                ms.push(t.elapsed().as_secs_f64() * 1e3);
            }
        }
    }
    let wall = t0.elapsed().as_secs_f64() * 1e3;
    // Zero-sized dispatches are skipped by `encode` too: they cost nothing.
    let mut out = Vec::with_capacity(dispatches.len());
    let mut it = ms.into_iter();
    for d in dispatches {
        out.push(if d.workgroups.iter().all(|&w| w > 0) {
            it.next().unwrap_or(0.0)
        } else {
            0.0
        });
    }
    Ok((out, wall))
}

/// A batch of images in [-1, 1] and forward steps of 0.7 m, deterministic.
fn synthetic_batch(cfg: &NetworkConfig, batch: usize, seq_len: usize) -> (Vec<f32>, Vec<f32>) {
    let n = batch * (seq_len + 1) * 3 * cfg.image_height * cfg.image_width;
    let images = (0..n)
        .map(|i| ((i.wrapping_mul(2_654_435_761) >> 7) % 2001) as f32 / 1000.0 - 1.0)
        .collect();
    let mut gt = Vec::with_capacity(batch * seq_len * 16);
    for _ in 0..batch * seq_len {
        gt.extend_from_slice(&[
            1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.7, 0.0, 0.0, 0.0, 1.0,
        ]);
    }
    (images, gt)
}

struct Accumulator {
    /// (calls, ms, flops) per (phase, layer, name, grid).
    rows: BTreeMap<(String, String, String, String), (usize, f64, f64)>,
    order: Vec<(String, String, String, String)>,
    trace: Vec<TraceEvent>,
    cursor_us: f64,
}

impl Accumulator {
    fn add(&mut self, phase: &str, name: &str, grid: String, ms: f64) {
        self.add_op(phase, "", name, grid, ms, 0.0);
    }

    fn add_op(&mut self, phase: &str, layer: &str, name: &str, grid: String, ms: f64, flops: f64) {
        let key = (phase.to_string(), layer.to_string(), name.to_string(), grid);
        let e = self.rows.entry(key.clone()).or_insert_with(|| {
            self.order.push(key);
            (0, 0.0, 0.0)
        });
        e.0 += 1;
        e.1 += ms;
        e.2 += flops;
        let label = if layer.is_empty() {
            name.to_string()
        } else {
            format!("{layer}: {name}")
        };
        self.trace.push(TraceEvent {
            name: label,
            cat: phase.to_string(),
            ph: "X",
            ts: self.cursor_us,
            dur: ms * 1e3,
            pid: 1,
            tid: 1,
        });
        self.cursor_us += ms * 1e3;
    }
}

impl Accumulator {
    fn new() -> Self {
        Accumulator {
            rows: BTreeMap::new(),
            order: Vec::new(),
            trace: Vec::new(),
            cursor_us: 0.0,
        }
    }

    /// One row per dispatch of `plan` (timed `ms`), in its phase and layer.
    fn add_dispatches(&mut self, compiled: &CompiledModel, phases: &[&str], ms: &[f64]) {
        for (i, (d, &t)) in compiled.plan.dispatches().iter().zip(ms).enumerate() {
            let g = d.workgroups;
            self.add_op(
                phases[i],
                &compiled.dispatch_layers()[i],
                d.label,
                format!("{}x{}x{}", g[0], g[1], g[2]),
                t,
                d.flops,
            );
        }
    }

    /// The rows, each a mean over `steps` profiled steps, slowest first.
    fn rows_per_step(&self, steps: usize, mean_profiled: f64, ceiling: f64) -> Vec<ProfileRow> {
        let n = steps as f64;
        let mut rows: Vec<ProfileRow> = self
            .order
            .iter()
            .map(|k| {
                let (calls, ms, flops) = self.rows[k];
                let gflops = if ms > 0.0 {
                    flops / (ms * 1e-3) * 1e-9
                } else {
                    0.0
                };
                ProfileRow {
                    phase: k.0.clone(),
                    layer: k.1.clone(),
                    name: k.2.clone(),
                    grid: k.3.clone(),
                    calls_per_step: calls / steps,
                    ms_per_step: ms / n,
                    share: ms / n / mean_profiled,
                    gflops,
                    ceiling_ratio: gflops / ceiling,
                }
            })
            .collect();
        rows.sort_by(|a, b| b.ms_per_step.total_cmp(&a.ms_per_step));
        rows
    }
}

/// Each dispatch's phase: the loss's own, else the plan's.
fn dispatch_phases(network: &Network) -> Vec<&'static str> {
    let nodes = network.graph.graph.nodes();
    network
        .compiled()
        .plan
        .dispatch_origins()
        .iter()
        .map(|origin| match (origin.phase, origin.node) {
            (Phase::Forward | Phase::Backward, Some(n)) if nodes[n].op.name() == "uvo_loss" => {
                "loss"
            }
            (Phase::Forward, _) => "forward",
            (Phase::Backward, _) => "backward",
            (Phase::Optimizer, _) => "optimizer",
            (Phase::AfterUpdate, _) => "batch-norm running statistics",
        })
        .collect()
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// What a profiled step does beside its dispatches.
struct StepHost<'a> {
    what: &'static str,
    /// The step as it runs uninstrumented, in one submit (its wall time in ms).
    plain: &'a dyn Fn() -> Result<f64>,
    upload_row: &'static str,
    upload: &'a dyn Fn() -> Result<()>,
    readback_row: &'static str,
    reads: &'a [TensorId],
}

/// Times `o.steps` steps of `network` after one plain warm-up, each once
/// plain and once dispatch by dispatch (the upload, every dispatch, the
/// submit overhead and the readback as rows), and builds the profile.
fn profile_steps(
    gpu: &Arc<Gpu>,
    network: &Network,
    o: &ProfileOptions,
    host: StepHost,
) -> Result<StepProfile> {
    let ceiling = super::ceiling::measure(gpu, 5)?.gflops;
    let compiled = network.compiled();
    let plan = &compiled.plan;
    let phases = dispatch_phases(network);
    (host.plain)()?;
    let mut plain = Vec::with_capacity(o.steps);
    let mut profiled = Vec::with_capacity(o.steps);
    let mut acc = Accumulator::new();
    for _ in 0..o.steps {
        plain.push((host.plain)()?);
        let step = Instant::now();
        let t = Instant::now();
        (host.upload)()?;
        acc.add("host", host.upload_row, String::new(), ms_since(t));
        let (ms, wall) = time_each(gpu, plan.dispatches())?;
        acc.add_dispatches(compiled, &phases, &ms);
        // One instrumented run of the whole step: its overhead is no phase's own.
        acc.add(
            "host",
            "submit + wait overhead (host and driver, beyond the kernels)",
            String::new(),
            (wall - ms.iter().sum::<f64>()).max(0.0),
        );
        let t = Instant::now();
        plan.step_part(Part::ReadBack, &[], host.reads)?;
        acc.add("host", host.readback_row, String::new(), ms_since(t));
        profiled.push(ms_since(step));
    }
    let mean_profiled = profiled.iter().sum::<f64>() / o.steps as f64;
    let rows = acc.rows_per_step(o.steps, mean_profiled, ceiling);
    let rows_sum_ms = rows.iter().map(|r| r.ms_per_step).sum();
    let plain_step_ms = median(&plain);
    Ok(StepProfile {
        what: host.what.into(),
        adapter: gpu.info.name.clone(),
        clock: clock_of(gpu),
        preset: o.preset.clone(),
        batch: o.batch,
        seq_len: o.seq_len,
        steps: o.steps,
        dispatches_per_step: plan.dispatch_count(),
        profiled_step_ms: mean_profiled,
        profiled_step_median_ms: median(&profiled),
        rows_sum_ms,
        plain_step_ms,
        plain_pairs_per_s: (o.batch * o.seq_len) as f64 / (plain_step_ms * 1e-3),
        fma_ceiling_gflops: ceiling,
        rows,
        trace: acc.trace,
    })
}

pub fn profile_training(gpu: &Arc<Gpu>, o: &ProfileOptions) -> Result<StepProfile> {
    ensure!(o.batch >= 1 && o.seq_len >= 2 && o.steps >= 1, "--batch must be at least 1, --seq-len at least 2 (the consistency loss needs a window), --profile-steps at least 1");
    let cfg = NetworkConfig::from_preset_or_file(&o.preset)
        .with_context(|| format!("--preset {}", o.preset))?;
    let settings = OptimizerSettings {
        clip_norm: 5.0,
        schedule: Schedule {
            warmup_steps: 0,
            total_steps: 1_000_000,
            final_fraction: 1.0,
        },
        ..OptimizerSettings::adam(1e-4)
    };
    let network = Network::training(
        gpu,
        &cfg,
        o.batch,
        o.seq_len,
        LossConfig::new(LossKind::Uvo, 5.min(o.seq_len)),
        settings,
    )?;
    network.set_parameters(&Parameters::init(&cfg, 1)?)?;
    let (images, gt) = synthetic_batch(&cfg, o.batch, o.seq_len);
    let loss = network
        .graph
        .loss
        .as_ref()
        .context("a network with a loss")?;
    let upload = || -> Result<()> {
        network.write_images(&images)?;
        network.write_targets(&gt)
    };
    // The plain step, as the trainer runs it.
    let plain = || -> Result<f64> {
        let t = Instant::now();
        upload()?;
        network.train_step()?;
        Ok(ms_since(t))
    };
    profile_steps(
        gpu,
        &network,
        o,
        StepHost {
            what: "training step",
            plain: &plain,
            upload_row: "upload images and targets",
            upload: &upload,
            readback_row: "read back the loss, its parts and the optimizer scalars",
            reads: &[loss.loss, loss.stats],
        },
    )
}

/// Profiles the step a robot makes per frame: the network of
/// [`crate::infer::Odometry`] (batch 1, one step, the LSTM state carried on
/// the device, batch norm folded), the frame pair uploaded, the forward's
/// dispatches one by one, the 12 outputs read back. The uninstrumented
/// step is the same upload, forward and readback in one submit, as
/// `Odometry::step` runs it (which adds the frame's normalisation and the
/// compounding on the host: microseconds). `o.batch` and `o.seq_len` are
/// taken as 1.
pub fn profile_stream(gpu: &Arc<Gpu>, o: &ProfileOptions) -> Result<StepProfile> {
    ensure!(o.steps >= 1, "--reps must be at least 1");
    let o = &ProfileOptions {
        batch: 1,
        seq_len: 1,
        ..o.clone()
    };
    let cfg = NetworkConfig::from_preset_or_file(&o.preset)
        .with_context(|| format!("--preset {}", o.preset))?;
    let network = Network::new(
        gpu,
        &cfg,
        1,
        1,
        NetworkOptions {
            carry_state: true,
            ..NetworkOptions::default()
        },
    )?;
    network.set_parameters(&Parameters::init(&cfg, 1)?)?;
    let (images, _) = synthetic_batch(&cfg, 1, 1);
    let out = std::cell::RefCell::new([0.0f32; 12]);
    let upload = || network.write_images(&images);
    let plain = || -> Result<f64> {
        let t = Instant::now();
        upload()?;
        network.forward_into(&mut *out.borrow_mut())?;
        Ok(ms_since(t))
    };
    profile_steps(
        gpu,
        &network,
        o,
        StepHost {
            what: "streaming step (Odometry: batch 1, the LSTM state carried)",
            plain: &plain,
            upload_row: "upload the frame pair",
            upload: &upload,
            readback_row: "read back the 12 outputs",
            reads: &[network.graph.outputs],
        },
    )
}

impl StepProfile {
    /// The Chrome trace-event JSON of the profiled steps.
    pub fn trace_json(&self) -> Result<String> {
        Ok(serde_json::to_string(
            &serde_json::json!({ "traceEvents": self.trace, "displayTimeUnit": "ms" }),
        )?)
    }

    /// The table: the rows of at least `min_share` of the step, the rest summed per phase.
    pub fn to_text(&self, min_share: f64) -> String {
        let mut s = format!(
            "{} of {} at batch {} x {} pairs on {} ({}; {} steps after a warm-up, {} dispatches a step)\n",
            self.what,
            self.preset,
            self.batch,
            self.seq_len,
            self.adapter,
            self.clock.name(),
            self.steps,
            self.dispatches_per_step
        );
        s += &format!(
            "{:<30} {:<58} {:>12} {:>6} {:>10} {:>7} {:>9} {:>8}\n",
            "phase",
            "layer: kernel / host part",
            "grid",
            "calls",
            "ms/step",
            "share",
            "GFLOP/s",
            "ceiling"
        );
        let mut rest: BTreeMap<&str, (usize, f64)> = BTreeMap::new();
        for r in &self.rows {
            if r.share >= min_share {
                let (gf, ratio) = if r.gflops > 0.0 {
                    (
                        format!("{:.2}", r.gflops),
                        format!("{:.1}%", 100.0 * r.ceiling_ratio),
                    )
                } else {
                    (String::new(), String::new())
                };
                let name = if r.layer.is_empty() {
                    r.name.clone()
                } else {
                    format!("{}: {}", r.layer, r.name)
                };
                s += &format!(
                    "{:<30} {:<58} {:>12} {:>6} {:>10.3} {:>6.1}% {:>9} {:>8}\n",
                    r.phase,
                    name,
                    r.grid,
                    r.calls_per_step,
                    r.ms_per_step,
                    100.0 * r.share,
                    gf,
                    ratio
                );
            } else {
                let e = rest.entry(r.phase.as_str()).or_default();
                e.0 += r.calls_per_step;
                e.1 += r.ms_per_step;
            }
        }
        for (phase, (calls, ms)) in rest {
            s += &format!(
                "{:<30} {:<58} {:>12} {:>6} {:>10.3} {:>6.1}%\n",
                phase,
                format!("(other rows, each under {:.1} %)", 100.0 * min_share),
                "",
                calls,
                ms,
                100.0 * ms / self.rows_sum_ms.max(1e-12)
            );
        }
        let mut phases: BTreeMap<&str, f64> = BTreeMap::new();
        for r in &self.rows {
            *phases.entry(r.phase.as_str()).or_default() += r.ms_per_step;
        }
        s += "by phase:";
        for (p, ms) in &phases {
            s += &format!(
                "  {p} {ms:.2} ms ({:.1} %)",
                100.0 * ms / self.rows_sum_ms.max(1e-12)
            );
        }
        s += &format!(
            "\nrows sum {:.2} ms/step; profiled step {:.2} ms (mean; median {:.2}); the same step uninstrumented {:.2} ms (median, {:.1} frame pairs/s); FMA ceiling {:.1} GFLOP/s\n",
            self.rows_sum_ms, self.profiled_step_ms, self.profiled_step_median_ms, self.plain_step_ms, self.plain_pairs_per_s, self.fma_ceiling_gflops
        );
        s
    }
}
