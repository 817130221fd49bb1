//! Timing a recorded list of dispatches: each replay is its own submit +
//! wait (as a plan step runs), after warm-up; the figure is the median.
//! When the adapter has timestamp queries the time is the GPU's own, from
//! the start to the end of the compute pass; otherwise wall time around
//! submit + wait.

use crate::gpu::{Dispatch, Gpu};
use anyhow::{ensure, Context as _, Result};
use serde::Serialize;
use std::time::Instant;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Clock {
    GpuTimestamps,
    WallClock,
}

impl Clock {
    pub fn name(&self) -> &'static str {
        match self {
            Clock::GpuTimestamps => "gpu-timestamps",
            Clock::WallClock => "wall-clock",
        }
    }
}

#[derive(Clone, Debug)]
pub struct Timing {
    pub clock: Clock,
    /// Milliseconds per replay, in replay order.
    pub samples_ms: Vec<f64>,
    /// Wall milliseconds per replay (submit to wait), for comparison.
    pub wall_ms: Vec<f64>,
}

impl Timing {
    pub fn median_ms(&self) -> f64 {
        median(&self.samples_ms)
    }
}

pub fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// The clock of [`time`] and of the per-dispatch profile: the adapter's
/// timestamps where it has them, except on CPU adapters, where the host
/// clock (one submit and wait per replay, or per dispatch in the profile) is
/// the default. Measured on lavapipe (Mesa 22.3): a pass's timestamps read
/// about 0 ms around kernels that take tens of milliseconds (a 1024^3 GEMM
/// read 0.03 ms against 25 ms of wall time, the FMA probe 16 TFLOP/s), the
/// work landing in the submit's wait. `UVO_CLOCK=host` or `gpu` chooses.
pub fn clock_of(gpu: &Gpu) -> Clock {
    let has_timestamps = gpu.features.contains(wgpu::Features::TIMESTAMP_QUERY);
    let cpu = gpu.info.device_type == wgpu::DeviceType::Cpu;
    match std::env::var("UVO_CLOCK").as_deref() {
        Ok("host") => Clock::WallClock,
        Ok("gpu") if has_timestamps => Clock::GpuTimestamps,
        _ if has_timestamps && !cpu => Clock::GpuTimestamps,
        _ => Clock::WallClock,
    }
}

/// At most this many timed replays per call (two timestamps each must fit
/// in one query set).
pub const MAX_REPLAYS: usize = 1024;

/// Runs `dispatches` `warmup` times untimed, then `replays` times timed.
pub fn time(gpu: &Gpu, dispatches: &[Dispatch], warmup: usize, replays: usize) -> Result<Timing> {
    ensure!(
        (1..=MAX_REPLAYS).contains(&replays),
        "timed replays must be 1..={MAX_REPLAYS}, got {replays}"
    );
    for _ in 0..warmup {
        gpu.run(dispatches)?;
    }
    let clock = clock_of(gpu);
    let queries = match clock {
        Clock::GpuTimestamps => Some(gpu.device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("uvo.bench.timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count: (2 * replays) as u32,
        })),
        Clock::WallClock => None,
    };
    let mut wall_ms = Vec::with_capacity(replays);
    for i in 0..replays {
        let mut enc = gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("uvo.bench"),
            });
        {
            let timestamp_writes = queries.as_ref().map(|q| wgpu::ComputePassTimestampWrites {
                query_set: q,
                beginning_of_pass_write_index: Some((2 * i) as u32),
                end_of_pass_write_index: Some((2 * i + 1) as u32),
            });
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("uvo.bench.pass"),
                timestamp_writes,
            });
            for d in dispatches {
                if d.workgroups.contains(&0) {
                    continue;
                }
                pass.set_pipeline(&d.pipeline);
                pass.set_bind_group(0, &d.bind_group, &[]);
                pass.dispatch_workgroups(d.workgroups[0], d.workgroups[1], d.workgroups[2]);
            }
        }
        let t0 = Instant::now();
        gpu.queue.submit([enc.finish()]);
        gpu.wait()?;
        wall_ms.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    let samples_ms = match &queries {
        Some(q) => read_timestamps(gpu, q, replays)?,
        None => wall_ms.clone(),
    };
    Ok(Timing {
        clock,
        samples_ms,
        wall_ms,
    })
}

fn read_timestamps(gpu: &Gpu, q: &wgpu::QuerySet, replays: usize) -> Result<Vec<f64>> {
    let bytes = (2 * replays * 8) as u64;
    let resolve = gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("uvo.bench.resolve"),
        size: bytes,
        usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let mut enc = gpu
        .device
        .create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("uvo.bench.resolve"),
        });
    enc.resolve_query_set(q, 0..(2 * replays) as u32, &resolve, 0);
    gpu.queue.submit([enc.finish()]);
    let raw = gpu
        .read_bytes(&resolve, 0, bytes)
        .context("reading timestamps")?;
    let ticks: &[u64] = bytemuck::cast_slice(&raw);
    let ns_per_tick = gpu.queue.get_timestamp_period() as f64;
    Ok(ticks
        .chunks(2)
        .map(|p| p[1].saturating_sub(p[0]) as f64 * ns_per_tick * 1e-6)
        .collect())
}
