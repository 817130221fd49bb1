//! Optimizers on the GPU: Adam (optionally AdamW) and SGD with momentum,
//! weight decay, deterministic global-norm gradient clipping and a warm-up +
//! cosine learning-rate schedule. The state (moments, step counter, learning
//! rate) lives in GPU buffers, so a step is a fixed list of dispatches with
//! nothing read back; [`Optimizer::state`] / [`Optimizer::load_state`] move it
//! to and from checkpoints. The tests check it against `reference::optim`.

use super::launch::{check_len, grid_for, tree_workgroup, word};
use super::optimizer_state::OptimizerState;
use crate::gpu::{Dispatch, Gpu, KernelSpec};
use crate::tensor::{Tensor, TensorRef};
use crate::HostTensor;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

const NORM: &str = crate::shaders::OPTIM_NORM.source;
const STEP: &str = crate::shaders::OPTIM_STEP.source;
const UPDATE: &str = crate::shaders::OPTIM_UPDATE.source;
const WG: u32 = 256;
/// Elements per invocation of the update kernels (`PER` in the WGSL).
const PER_INVOCATION: usize = 8;

crate::kernel_params! {
    /// `shaders/optim_norm.wgsl`
    struct NormParams { n: u32, slot: u32, _pad: [u32; 2] }
}

crate::kernel_params! {
    /// `shaders/optim_step.wgsl`
    struct StepParams {
        count: u32,
        warmup_steps: u32,
        total_steps: u32,
        _p0: u32,
        lr: f32,
        final_fraction: f32,
        clip_norm: f32,
        beta1: f32,
        beta2: f32,
        _p1: [u32; 3],
    }
}

crate::kernel_params! {
    /// `shaders/optim_update.wgsl`
    struct UpdateParams {
        n: u32,
        row_threads: u32,
        weight_decay: f32,
        beta1: f32,
        beta2: f32,
        eps: f32,
        _pad: [u32; 2],
    }
}

/// Slots of the per-step scalars buffer (see `shaders/optim_step.wgsl`).
pub const SCALAR_STEP: usize = 0;
pub const SCALAR_LR: usize = 1;
pub const SCALAR_CLIP_SCALE: usize = 2;
pub const SCALAR_GRAD_NORM: usize = 3;
/// 1 when the last step was skipped because its gradient was not finite.
pub const SCALAR_SKIPPED: usize = 6;
/// Length of the per-step scalars buffer.
pub const SCALARS: usize = 7;

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Method {
    Adam { beta1: f32, beta2: f32, eps: f32 },
    Sgd { momentum: f32 },
}

/// Linear warm-up over `warmup_steps`, then cosine decay to
/// `final_fraction * lr` at `total_steps` (constant afterwards);
/// `total_steps = 0` keeps the rate constant after the warm-up.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Schedule {
    pub warmup_steps: u32,
    pub total_steps: u32,
    pub final_fraction: f32,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimizerSettings {
    pub method: Method,
    pub lr: f32,
    pub weight_decay: f32,
    /// AdamW-style `p -= lr * wd * p` instead of L2 added to the gradient.
    pub decoupled_weight_decay: bool,
    /// Global gradient-norm limit; 0 turns clipping off.
    pub clip_norm: f32,
    pub schedule: Schedule,
}

impl OptimizerSettings {
    /// Adam with PyTorch's default betas and eps, constant rate, no clipping.
    pub fn adam(lr: f32) -> Self {
        Self {
            method: Method::Adam {
                beta1: 0.9,
                beta2: 0.999,
                eps: 1e-8,
            },
            lr,
            weight_decay: 0.0,
            decoupled_weight_decay: false,
            clip_norm: 0.0,
            schedule: Schedule {
                warmup_steps: 0,
                total_steps: 0,
                final_fraction: 1.0,
            },
        }
    }

    pub fn sgd(lr: f32, momentum: f32) -> Self {
        Self {
            method: Method::Sgd { momentum },
            ..Self::adam(lr)
        }
    }

    pub fn validate(&self) -> Result<()> {
        let bad = |what: &str, v: f32| anyhow::anyhow!("optimizer field {what}: invalid value {v}");
        if !(self.lr.is_finite() && self.lr >= 0.0) {
            return Err(bad("lr", self.lr));
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return Err(bad("weight_decay", self.weight_decay));
        }
        if !(self.clip_norm.is_finite() && self.clip_norm >= 0.0) {
            return Err(bad("clip_norm", self.clip_norm));
        }
        if !(0.0..=1.0).contains(&self.schedule.final_fraction) {
            return Err(bad("schedule.final_fraction", self.schedule.final_fraction));
        }
        match self.method {
            Method::Adam { beta1, beta2, eps } => {
                if !(0.0..1.0).contains(&beta1) {
                    return Err(bad("beta1", beta1));
                }
                if !(0.0..1.0).contains(&beta2) {
                    return Err(bad("beta2", beta2));
                }
                if !(eps > 0.0 && eps.is_finite()) {
                    return Err(bad("eps", eps));
                }
            }
            Method::Sgd { momentum } => {
                if !(0.0..1.0).contains(&momentum) {
                    return Err(bad("momentum", momentum));
                }
            }
        }
        Ok(())
    }

    /// Names of the per-parameter state tensors, as stored in checkpoints.
    pub fn slot_names(&self) -> &'static [&'static str] {
        match self.method {
            Method::Adam { .. } => &["m", "v"],
            Method::Sgd { .. } => &["momentum"],
        }
    }

    /// Learning rate at `step` (1-based), as the GPU computes it: linear
    /// warm-up, then cosine to `final_fraction * lr`.
    pub fn lr_at(&self, step: u64) -> f64 {
        let lr = self.lr as f64;
        let sc = &self.schedule;
        let (step, warm) = (step as f64, sc.warmup_steps as f64);
        if sc.warmup_steps > 0 && step < warm {
            return lr * step / warm;
        }
        if sc.total_steps > sc.warmup_steps {
            let progress = ((step - warm) / (sc.total_steps - sc.warmup_steps) as f64).min(1.0);
            let lo = lr * sc.final_fraction as f64;
            return lo + (lr - lo) * 0.5 * (1.0 + (std::f64::consts::PI * progress).cos());
        }
        lr
    }
}

/// One optimizer bound to a fixed list of parameter and gradient buffers.
pub struct Optimizer {
    pub settings: OptimizerSettings,
    /// `slots[s][p]`: state `s` of parameter `p`.
    slots: Vec<Vec<Tensor>>,
    scalars: Tensor,
    /// Squared norm of each gradient tensor, summed in order by `begin_step`.
    _partials: Tensor,
    dispatches: Vec<Dispatch>,
}

impl Optimizer {
    /// Records the update of `params` (updated in place) from `grads`; the
    /// state starts at zero, step 0.
    pub fn new(
        gpu: &Gpu,
        settings: OptimizerSettings,
        params: &[TensorRef],
        grads: &[TensorRef],
    ) -> Result<Self> {
        settings.validate()?;
        if params.len() != grads.len() || params.is_empty() {
            bail!(
                "optimizer: {} parameters but {} gradients",
                params.len(),
                grads.len()
            );
        }
        for (i, (p, g)) in params.iter().zip(grads).enumerate() {
            if p.shape != g.shape {
                bail!(
                    "optimizer: parameter {i} has shape {:?}, its gradient {:?}",
                    p.shape,
                    g.shape
                );
            }
        }
        let slot_count = settings.slot_names().len();
        let slots: Vec<Vec<Tensor>> = (0..slot_count)
            .map(|_| {
                params
                    .iter()
                    .map(|p| Tensor::zeros(gpu, "optim.slot", p.shape))
                    .collect()
            })
            .collect();
        let scalars = Tensor::zeros(gpu, "optim.scalars", &[SCALARS]);
        let partials = Tensor::zeros(gpu, "optim.partials", &[params.len()]);

        let mut dispatches = Vec::new();
        let norm = KernelSpec::new("optim_norm", NORM, "sum_squares_slot")
            .with("WG", tree_workgroup(gpu, WG) as f64);
        for (i, g) in grads.iter().enumerate() {
            let p = NormParams {
                n: word(g.numel(), "gradient size")?,
                slot: i as u32,
                _pad: [0; 2],
            };
            dispatches.push(gpu.dispatch(&norm, &p, &[g.buffer, &partials.buffer], [1, 1, 1])?);
        }
        let (beta1, beta2, eps) = match settings.method {
            Method::Adam { beta1, beta2, eps } => (beta1, beta2, eps),
            Method::Sgd { momentum } => (momentum, 0.0, 0.0),
        };
        let s = &settings.schedule;
        let step_params = StepParams {
            count: params.len() as u32,
            warmup_steps: s.warmup_steps,
            total_steps: s.total_steps,
            _p0: 0,
            lr: settings.lr,
            final_fraction: s.final_fraction,
            clip_norm: settings.clip_norm,
            beta1,
            beta2,
            _p1: [0; 3],
        };
        dispatches.push(gpu.dispatch(
            &KernelSpec::new("optim_step", STEP, "begin_step"),
            &step_params,
            &[&partials.buffer, &scalars.buffer],
            [1, 1, 1],
        )?);
        let entry = match settings.method {
            Method::Adam { .. } => "adam",
            Method::Sgd { .. } => "sgd_momentum",
        };
        let update = KernelSpec::new("optim_update", UPDATE, entry)
            .with("WG", WG as f64)
            .with("DECOUPLED", settings.decoupled_weight_decay as u8 as f64);
        for (i, (p, g)) in params.iter().zip(grads).enumerate() {
            let n = p.numel();
            check_len(p.buffer, n, "optimizer parameter")?;
            let (grid, row_threads) = grid_for(gpu, n.div_ceil(PER_INVOCATION), WG)?;
            let update_params = UpdateParams {
                n: word(n, "parameter size")?,
                row_threads,
                weight_decay: settings.weight_decay,
                beta1,
                beta2,
                eps,
                _pad: [0; 2],
            };
            let mut bufs = vec![p.buffer, g.buffer, &scalars.buffer];
            bufs.extend(slots.iter().map(|s| &s[i].buffer));
            dispatches.push(gpu.dispatch(&update, &update_params, &bufs, grid)?);
        }
        Ok(Self {
            settings,
            slots,
            scalars,
            _partials: partials,
            dispatches,
        })
    }

    /// The dispatches of one step (norms, scalars, updates), in order;
    /// append them after the backward in a plan.
    pub fn shader_sources() -> [(&'static str, &'static str); 3] {
        [
            ("optim_norm", NORM),
            ("optim_step", STEP),
            ("optim_update", UPDATE),
        ]
    }

    pub fn step_dispatches(&self) -> &[Dispatch] {
        &self.dispatches
    }

    /// Runs one step now (submit + wait).
    pub fn step(&self, gpu: &Gpu) -> Result<()> {
        gpu.run(&self.dispatches)
    }

    /// The buffer of the per-step scalars ([`SCALAR_STEP`], [`SCALAR_LR`],
    /// [`SCALAR_GRAD_NORM`], [`SCALAR_SKIPPED`], ...), for kernels that follow
    /// the update (the batch-norm running statistics) and readbacks.
    pub fn scalars_buffer(&self) -> &wgpu::Buffer {
        &self.scalars.buffer
    }

    /// Reads the per-step scalars (step, lr, clip scale, grad norm, ...).
    pub fn scalars(&self, gpu: &Gpu) -> Result<Vec<f32>> {
        self.scalars.download(gpu)
    }

    pub fn step_count(&self, gpu: &Gpu) -> Result<u64> {
        Ok(self.scalars(gpu)?[SCALAR_STEP] as u64)
    }

    /// Copies the state to the host for a checkpoint.
    pub fn state(&self, gpu: &Gpu) -> Result<OptimizerState> {
        let mut slots = BTreeMap::new();
        for (name, tensors) in self.settings.slot_names().iter().zip(&self.slots) {
            let host = tensors
                .iter()
                .map(|t| Ok(HostTensor::new(t.shape.clone(), t.download(gpu)?)))
                .collect::<Result<Vec<_>>>()?;
            slots.insert(name.to_string(), host);
        }
        Ok(OptimizerState {
            settings_json: serde_json::to_string(&self.settings)?,
            step: self.step_count(gpu)?,
            slots,
        })
    }

    /// Restores a checkpoint's state (moments and step count); the settings
    /// stay those this optimizer was built with, but the method must match.
    pub fn load_state(&self, gpu: &Gpu, state: &OptimizerState) -> Result<()> {
        for (name, tensors) in self.settings.slot_names().iter().zip(&self.slots) {
            let host = state.slots.get(*name).with_context(|| {
                format!(
                    "checkpoint optimizer state has no slot {name:?} (saved by another optimizer?)"
                )
            })?;
            if host.len() != tensors.len() {
                bail!(
                    "checkpoint optimizer slot {name}: {} tensors, optimizer has {}",
                    host.len(),
                    tensors.len()
                );
            }
            for (i, (h, t)) in host.iter().zip(tensors).enumerate() {
                if h.shape != t.shape {
                    bail!(
                        "checkpoint optimizer slot {name} tensor {i}: shape {:?}, parameter {:?}",
                        h.shape,
                        t.shape
                    );
                }
                t.write(gpu, &h.data)?;
            }
        }
        if state.step > (1 << 24) {
            bail!(
                "checkpoint optimizer step {} exceeds the exactly countable 2^24",
                state.step
            );
        }
        let mut scalars = vec![0.0f32; SCALARS];
        scalars[SCALAR_STEP] = state.step as f32;
        self.scalars.write(gpu, &scalars)
    }
}
