//! Tile choice of the conv2d kernels: the measured rules of
//! [`conv2d::default_tiles`], or (with `UVO_AUTOTUNE=on`) a small autotune
//! at first use per adapter, kernel and shape: every tile of [`candidates`]
//! (each one tested against the f64 reference in tests/engine/conv2d.rs) is timed
//! on scratch buffers and the fastest kept, in memory and in a JSON file
//! (`$UVO_AUTOTUNE_CACHE`, else `$XDG_CACHE_HOME/uvo/autotune-<adapter>.json`,
//! else `~/.cache/uvo/...`), so later runs reuse it.
//!
//! Off by default: a tuned tile changes the summation order, so two
//! machines (or a first and a second run) would train to results that differ
//! in the last bits, and CI would spend minutes tuning the tests' odd shapes.

use super::conv2d::{self, default_tiles, max_tn, Conv2dShape, Kernel, Launch, Tiles};
use crate::gpu::{allocated, Dispatch, Gpu};
use anyhow::{Context as _, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

/// How tiles are chosen, from `UVO_AUTOTUNE` (`off`/unset: rules; `on`: tune).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Mode {
    Rules,
    Tune { cache: PathBuf },
}

impl Mode {
    pub fn from_env(gpu: &Gpu) -> Result<Mode> {
        let v = std::env::var("UVO_AUTOTUNE").unwrap_or_default();
        match v.trim() {
            "" | "off" | "0" => Ok(Mode::Rules),
            "on" | "1" => Ok(Mode::Tune {
                cache: cache_path(&gpu.info.name)?,
            }),
            other => anyhow::bail!("UVO_AUTOTUNE={other:?}: expected on or off"),
        }
    }
}

fn cache_path(adapter: &str) -> Result<PathBuf> {
    if let Ok(p) = std::env::var("UVO_AUTOTUNE_CACHE") {
        return Ok(PathBuf::from(p));
    }
    let base = match std::env::var("XDG_CACHE_HOME") {
        Ok(d) if !d.is_empty() => PathBuf::from(d),
        _ => PathBuf::from(
            std::env::var("HOME")
                .context("UVO_AUTOTUNE=on: neither XDG_CACHE_HOME nor HOME is set")?,
        )
        .join(".cache"),
    };
    let name: String = adapter
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect();
    Ok(base.join("uvo").join(format!("autotune-{name}.json")))
}

/// The tiles the autotune chooses among: the rule's tile and its
/// neighbours in register block (4x8 / 8x8 / 8x4 outputs, in channels x
/// positions), workgroup size and, for the weight gradient, split-K factor.
pub fn candidates(gpu: &Gpu, s: &Conv2dShape, kernel: Kernel) -> Vec<Tiles> {
    let d = default_tiles(gpu, s, kernel);
    let max_wg = 64
        .min(gpu.limits.max_compute_invocations_per_workgroup)
        .min(gpu.limits.max_compute_workgroup_size_x);
    let mut out = vec![d];
    let mut push = |t: Tiles| {
        if t.wg >= 1 && t.wg <= max_wg && t.tn <= max_tn(kernel) && !out.contains(&t) {
            out.push(t);
        }
    };
    match kernel {
        Kernel::Forward | Kernel::BackwardData => {
            push(Tiles { tm4: 1, ..d });
            push(Tiles { tn: 4, ..d });
            push(Tiles {
                tm4: 1,
                tn: 16,
                ..d
            });
            push(Tiles { tm4: 4, tn: 4, ..d });
            push(Tiles { tm4: 3, tn: 8, ..d });
        }
        Kernel::BackwardWeight => {
            push(Tiles { tm4: 1, ..d });
            push(Tiles { tn: 2, ..d });
            push(Tiles { tm4: 4, tn: 1, ..d });
            push(Tiles { tm4: 3, tn: 2, ..d });
            let auto = conv2d::choose_splits(s, 1) as u32;
            for splits in [1, (auto / 2).max(1), auto * 2] {
                push(Tiles { splits, ..d });
            }
        }
    }
    push(Tiles { wg: d.wg * 2, ..d });
    push(Tiles {
        wg: (d.wg / 2).max(1),
        ..d
    });
    out
}

/// Records one conv2d kernel with tiles `t` on the given buffers.
pub struct Bound<'a> {
    pub x: &'a wgpu::Buffer,
    pub w: &'a wgpu::Buffer,
    pub b: &'a wgpu::Buffer,
    pub y: &'a wgpu::Buffer,
    pub dz: &'a wgpu::Buffer,
    pub dx: &'a wgpu::Buffer,
    pub dw: &'a wgpu::Buffer,
    pub db: &'a wgpu::Buffer,
}

impl Bound<'_> {
    pub fn record(
        &self,
        gpu: &Gpu,
        s: &Conv2dShape,
        kernel: Kernel,
        t: &Tiles,
    ) -> Result<Vec<Dispatch>> {
        match kernel {
            Kernel::Forward => conv2d::forward(
                gpu,
                s,
                self.x,
                self.w,
                self.b,
                self.y,
                true,
                &Launch::tiles(*t),
            ),
            Kernel::BackwardData => {
                conv2d::backward_data(gpu, s, self.dz, self.w, self.dx, &Launch::tiles(*t))
            }
            Kernel::BackwardWeight => conv2d::backward_weight(
                gpu,
                s,
                self.x,
                self.dz,
                self.dw,
                self.db,
                &Launch::tiles(*t),
            ),
        }
    }
}

/// Buffers of one shape's operands to time its kernels on (contents
/// unset: the timing does not depend on them).
pub struct Scratch {
    x: wgpu::Buffer,
    w: wgpu::Buffer,
    b: wgpu::Buffer,
    y: wgpu::Buffer,
    dz: wgpu::Buffer,
    dx: wgpu::Buffer,
    dw: wgpu::Buffer,
    db: wgpu::Buffer,
}

impl Scratch {
    pub fn new(gpu: &Gpu, s: &Conv2dShape) -> Scratch {
        let buf = |label: &str, n: usize| gpu.storage_buffer(label, (n * 4) as u64);
        Scratch {
            x: buf("tune.x", s.input_len()),
            w: buf("tune.w", s.weight_len()),
            b: buf("tune.b", s.out_channels),
            y: buf("tune.y", s.output_len()),
            dz: buf("tune.dz", s.output_len()),
            dx: buf("tune.dx", s.input_len()),
            dw: buf("tune.dw", s.weight_len()),
            db: buf("tune.db", s.out_channels),
        }
    }

    pub fn bound(&self) -> Bound<'_> {
        Bound {
            x: &self.x,
            w: &self.w,
            b: &self.b,
            y: &self.y,
            dz: &self.dz,
            dx: &self.dx,
            dw: &self.dw,
            db: &self.db,
        }
    }
}

#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
struct Entry {
    wg: u32,
    tm4: u32,
    tn: u32,
    splits: u32,
    median_ms: f64,
}

#[derive(Serialize, Deserialize, Debug, Default)]
struct CacheFile {
    adapter: String,
    entries: BTreeMap<String, Entry>,
}

fn key(kernel: Kernel, s: &Conv2dShape) -> String {
    format!(
        "{kernel:?} N={} Ci={} {}x{} Co={} k={}x{} s={} p={}",
        s.batch,
        s.in_channels,
        s.in_h,
        s.in_w,
        s.out_channels,
        s.kernel_h,
        s.kernel_w,
        s.stride,
        s.padding
    )
}

/// Median wall time of `d` over a few replays after one warm-up run (the
/// pipelines were compiled when recorded).
pub fn time_ms(gpu: &Gpu, d: &[Dispatch], replays: usize) -> Result<f64> {
    gpu.run(d)?;
    let mut ms = Vec::with_capacity(replays);
    for _ in 0..replays {
        let t = Instant::now();
        gpu.run(d)?;
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    ms.sort_by(|a, b| a.total_cmp(b));
    Ok(ms[ms.len() / 2])
}

/// The autotune's choices: in memory, backed by one JSON file per adapter.
pub struct Tuner {
    path: PathBuf,
    adapter: String,
    entries: Mutex<Option<BTreeMap<String, Entry>>>,
}

impl Tuner {
    pub fn new(path: &Path, adapter: &str) -> Tuner {
        Tuner {
            path: path.to_path_buf(),
            adapter: adapter.to_string(),
            entries: Mutex::new(None),
        }
    }

    /// The cached choice for this kernel and shape, if any.
    pub fn cached(&self, kernel: Kernel, s: &Conv2dShape) -> Option<Tiles> {
        let mut g = self.entries.lock().expect("tuner poisoned");
        let entries = g.get_or_insert_with(|| self.read());
        entries.get(&key(kernel, s)).map(|e| Tiles {
            wg: e.wg,
            tm4: e.tm4,
            tn: e.tn,
            splits: e.splits,
        })
    }

    /// An unreadable or foreign cache is ignored (and rewritten): it only
    /// ever saves time.
    fn read(&self) -> BTreeMap<String, Entry> {
        let Ok(text) = std::fs::read_to_string(&self.path) else {
            return BTreeMap::new();
        };
        match serde_json::from_str::<CacheFile>(&text) {
            Ok(f) if f.adapter == self.adapter => f.entries,
            _ => BTreeMap::new(),
        }
    }

    /// Times every candidate on scratch buffers and keeps the fastest.
    /// The scratch is freed on return and not counted in
    /// [`allocated`]'s figures (it is not part of what is being recorded).
    pub fn tune(
        &self,
        gpu: &Gpu,
        s: &Conv2dShape,
        kernel: Kernel,
        replays: usize,
    ) -> Result<Tiles> {
        if let Some(t) = self.cached(kernel, s) {
            return Ok(t);
        }
        let (best, ms) = allocated::uncounted(|| -> Result<(Tiles, f64)> {
            let scratch = Scratch::new(gpu, s);
            let bound = scratch.bound();
            let mut best: Option<(Tiles, f64)> = None;
            for t in candidates(gpu, s, kernel) {
                let d = bound
                    .record(gpu, s, kernel, &t)
                    .with_context(|| format!("autotune: recording {kernel:?} with {t:?}"))?;
                let ms = time_ms(gpu, &d, replays)?;
                if best.is_none_or(|(_, b)| ms < b) {
                    best = Some((t, ms));
                }
            }
            Ok(best.expect("at least the rule's tile"))
        })?;
        let mut g = self.entries.lock().expect("tuner poisoned");
        let entries = g.get_or_insert_with(|| self.read());
        entries.insert(
            key(kernel, s),
            Entry {
                wg: best.wg,
                tm4: best.tm4,
                tn: best.tn,
                splits: best.splits,
                median_ms: ms,
            },
        );
        let file = CacheFile {
            adapter: self.adapter.clone(),
            entries: entries.clone(),
        };
        drop(g);
        // The cache's folder (under the user's cache directory) may not exist yet.
        if let Some(dir) = self.path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        // A rename over the old file, so a reader never sees half a cache.
        crate::files::write_atomic(&self.path, serde_json::to_string_pretty(&file)?.as_bytes())?;
        Ok(best)
    }
}

/// The process's tuner, opened on first use when `UVO_AUTOTUNE=on`.
fn process_tuner(gpu: &Gpu) -> Result<Option<&'static Tuner>> {
    static TUNER: std::sync::OnceLock<std::result::Result<Option<Tuner>, String>> =
        std::sync::OnceLock::new();
    let t = TUNER.get_or_init(|| match Mode::from_env(gpu) {
        Ok(Mode::Rules) => Ok(None),
        Ok(Mode::Tune { cache }) => Ok(Some(Tuner::new(&cache, &gpu.info.name))),
        Err(e) => Err(format!("{e:#}")),
    });
    match t {
        Ok(t) => Ok(t.as_ref()),
        Err(e) => Err(anyhow::anyhow!("{e}")),
    }
}

/// The tiles conv2d records `kernel` with for shape `s` on this adapter.
pub fn tiles(gpu: &Gpu, s: &Conv2dShape, kernel: Kernel) -> Result<Tiles> {
    match process_tuner(gpu)? {
        None => Ok(default_tiles(gpu, s, kernel)),
        Some(t) => t.tune(gpu, s, kernel, 3),
    }
}
