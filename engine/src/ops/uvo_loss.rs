//! The training losses as GPU kernels (`shaders/uvo_loss*.wgsl`): `mse`,
//! `nll`, `mse-composed` and `uvo` over a batch of network outputs
//! `[B, L, 12]` and ground-truth relative poses `[B, L, 4, 4]`, with the
//! parts `L_inc`, `L_comp`, the non-PD counts, and the analytic reverse-mode
//! gradient w.r.t. the outputs. The f64 oracle the tests compare with is `reference::losses`.
//!
//! Forward = `terms` (one invocation per step term and per composed window,
//! each writing its value, non-PD flag and gradient slab) + `reduce_scalars`.
//! Backward = `reduce_grad` (slabs summed per output entry in a fixed
//! order), scaled by the upstream gradient of the loss. Nothing is atomic.
//! A graph [`Op`] (in the network's plan, or alone in a [`crate::graph::LossEvaluator`]);
//! [`UvoLoss::record_forward`] / [`UvoLoss::record_backward`] record the
//! kernels on given buffers.

use super::launch::{check_len, grid_for, word};
use crate::gpu::{Dispatch, Gpu, KernelSpec};
use crate::op::{BackwardCtx, ForwardCtx, Op, Shape};
pub use crate::ops::loss_config::{windows, LossConfig, LossKind};
use anyhow::{bail, Result};

/// `shaders/uvo_loss.wgsl` after the SE(3) and compounding helpers it uses.
pub const TERMS_SHADER: &str = crate::shaders::UVO_LOSS.source;
pub const GRAD_SHADER: &str = crate::shaders::UVO_LOSS_GRAD.source;
pub const SCALARS_SHADER: &str = crate::shaders::UVO_LOSS_SCALARS.source;

/// Longest composed window the kernel keeps intermediates for.
pub const MAX_WINDOW: usize = 8;
const WG: u32 = 64;

/// Length of the `stats` output: `[l_inc, l_comp, nonpd, failed]`.
pub const STATS_LEN: usize = 4;

crate::kernel_params! {
    /// `shaders/uvo_loss.wgsl` (the weights' vec4s: xyz used).
    struct TermsParams {
        batch: u32,
        steps: u32,
        window: u32,
        n_terms: u32,
        slab_w: u32,
        row_threads: u32,
        _pad: [u32; 2],
        weight_rho: [f32; 4],
        weight_phi: [f32; 4],
    }
}

crate::kernel_params! {
    /// `shaders/uvo_loss_scalars.wgsl`
    struct ScalarsParams {
        batch: u32,
        steps: u32,
        n_terms: u32,
        n_windows: u32,
        inc_weight: f32,
        comp_weight: f32,
        composed_weight: f32,
        _pad: u32,
    }
}

crate::kernel_params! {
    /// `shaders/uvo_loss_grad.wgsl`
    struct GradParams {
        batch: u32,
        steps: u32,
        window: u32,
        n_terms: u32,
        slab_w: u32,
        row_threads: u32,
        inc_weight: f32,
        comp_weight: f32,
        composed_weight: f32,
        _pad: [u32; 3],
    }
}

/// A loss of fixed kind and shapes.
#[derive(Clone, Debug)]
pub struct UvoLoss {
    pub cfg: LossConfig,
    pub batch: usize,
    pub steps: usize,
    /// Longest window actually used (min(W, L), or 1 without composition).
    pub window: usize,
    /// Composed windows per batch element.
    pub n_windows: usize,
    /// Terms per batch element: L step terms then the windows.
    pub n_terms: usize,
}

impl UvoLoss {
    pub fn new(cfg: LossConfig, batch: usize, steps: usize) -> Result<UvoLoss> {
        if batch == 0 || steps == 0 {
            bail!(
                "loss {}: batch ({batch}) and steps ({steps}) must be at least 1",
                cfg.kind.name()
            );
        }
        if cfg.kind.composes() && !(2..=MAX_WINDOW).contains(&cfg.window) {
            bail!(
                "loss {}: window {} must be in 2..={MAX_WINDOW}",
                cfg.kind.name(),
                cfg.window
            );
        }
        if !(cfg.axis_weights.iter().all(|w| w.is_finite() && *w >= 0.0)
            && cfg.composed_weight.is_finite())
        {
            bail!(
                "loss {}: weights must be finite and not negative",
                cfg.kind.name()
            );
        }
        let wins = if cfg.kind.composes() {
            windows(steps, cfg.window).len()
        } else {
            0
        };
        let window = if cfg.kind.composes() {
            cfg.window.min(steps)
        } else {
            1
        };
        Ok(UvoLoss {
            cfg,
            batch,
            steps,
            window,
            n_windows: wins,
            n_terms: steps + wins,
        })
    }

    pub fn outputs_len(&self) -> usize {
        self.batch * self.steps * 12
    }
    pub fn gt_len(&self) -> usize {
        self.batch * self.steps * 16
    }
    /// Per-term values and flags: `[B, n_terms]` each.
    pub fn values_len(&self) -> usize {
        self.batch * self.n_terms
    }
    /// Per-term gradient slabs: `[B, n_terms, window, 12]`.
    pub fn slab_len(&self) -> usize {
        self.batch * self.n_terms * self.window * 12
    }

    fn inc_weight(&self) -> f32 {
        1.0 / (self.batch * self.steps) as f32
    }
    fn comp_mean_weight(&self) -> f32 {
        if self.n_windows == 0 {
            0.0
        } else {
            1.0 / (self.batch * self.n_windows) as f32
        }
    }
    fn composed_weight(&self) -> f32 {
        if self.cfg.kind == LossKind::MseComposed {
            self.cfg.composed_weight as f32
        } else {
            1.0
        }
    }

    /// Dispatches of the forward: reads `outputs` `[B,L,12]` and `gt`
    /// `[B,L,4,4]`, fills `values`, `flags`, `slab` (kept for the backward),
    /// writes `loss` `[1]` and `stats` `[4]`.
    #[allow(clippy::too_many_arguments)]
    pub fn record_forward(
        &self,
        gpu: &Gpu,
        outputs: &wgpu::Buffer,
        gt: &wgpu::Buffer,
        values: &wgpu::Buffer,
        flags: &wgpu::Buffer,
        slab: &wgpu::Buffer,
        loss: &wgpu::Buffer,
        stats: &wgpu::Buffer,
    ) -> Result<Vec<Dispatch>> {
        check_len(outputs, self.outputs_len(), "loss outputs")?;
        check_len(gt, self.gt_len(), "loss gt_rel")?;
        check_len(values, self.values_len(), "loss values")?;
        check_len(flags, self.values_len(), "loss flags")?;
        check_len(slab, self.slab_len(), "loss gradient slabs")?;
        check_len(loss, 1, "loss value")?;
        check_len(stats, STATS_LEN, "loss stats")?;
        let (grid, row) = grid_for(gpu, self.values_len(), WG)?;
        let spec = KernelSpec::new("uvo_loss", TERMS_SHADER, "terms")
            .with("KIND", self.cfg.kind.id() as f64)
            .with("WG", WG as f64);
        let w = self.cfg.axis_weights.map(|v| v as f32);
        let p = TermsParams {
            batch: word(self.batch, "batch")?,
            steps: word(self.steps, "steps")?,
            window: word(self.window, "window")?,
            n_terms: word(self.n_terms, "terms")?,
            slab_w: word(self.window, "slab width")?,
            row_threads: row,
            _pad: [0; 2],
            weight_rho: [w[0], w[1], w[2], 0.0],
            weight_phi: [w[3], w[4], w[5], 0.0],
        };
        let terms = gpu.dispatch(&spec, &p, &[outputs, gt, values, flags, slab], grid)?;
        let spec = KernelSpec::new("uvo_loss_scalars", SCALARS_SHADER, "reduce_scalars");
        let p = ScalarsParams {
            batch: word(self.batch, "batch")?,
            steps: word(self.steps, "steps")?,
            n_terms: word(self.n_terms, "terms")?,
            n_windows: word(self.n_windows, "windows")?,
            inc_weight: self.inc_weight(),
            comp_weight: self.comp_mean_weight(),
            composed_weight: self.composed_weight(),
            _pad: 0,
        };
        let scalars = gpu.dispatch(&spec, &p, &[values, flags, loss, stats], [1, 1, 1])?;
        Ok(vec![terms, scalars])
    }

    /// Dispatch of the backward: `grad` `[B,L,12]` from the slabs of the
    /// forward and the upstream gradients of the two outputs, `up_loss`
    /// `[1]` and `up_stats` `[4]` (stats 0 and 1 are `l_inc`, `l_comp`, so
    /// their gradient is exact too; the counts have none).
    pub fn record_backward(
        &self,
        gpu: &Gpu,
        slab: &wgpu::Buffer,
        up_loss: &wgpu::Buffer,
        up_stats: &wgpu::Buffer,
        grad: &wgpu::Buffer,
    ) -> Result<Vec<Dispatch>> {
        check_len(slab, self.slab_len(), "loss gradient slabs")?;
        check_len(up_loss, 1, "loss upstream gradient")?;
        check_len(up_stats, STATS_LEN, "loss stats upstream gradient")?;
        check_len(grad, self.outputs_len(), "loss gradient")?;
        let (grid, row) = grid_for(gpu, self.outputs_len(), WG)?;
        let spec =
            KernelSpec::new("uvo_loss_grad", GRAD_SHADER, "reduce_grad").with("WG", WG as f64);
        let p = GradParams {
            batch: word(self.batch, "batch")?,
            steps: word(self.steps, "steps")?,
            window: word(if self.n_windows == 0 { 1 } else { self.window }, "window")?,
            n_terms: word(self.n_terms, "terms")?,
            slab_w: word(self.window, "slab width")?,
            row_threads: row,
            inc_weight: self.inc_weight(),
            comp_weight: self.comp_mean_weight(),
            composed_weight: self.composed_weight(),
            _pad: [0; 3],
        };
        Ok(vec![gpu.dispatch(
            &spec,
            &p,
            &[slab, up_loss, up_stats, grad],
            grid,
        )?])
    }
}

/// As a graph op: inputs `outputs [B, L, 12]` and `gt_rel [B, L, 4, 4]` (no
/// gradient); outputs `loss [1]` and `stats [4]` (`[l_inc, l_comp, nonpd,
/// failed]`, for logging; a gradient reaching it is honoured); saved: values,
/// flags (u32 bits), slabs. The backward reads only the slabs.
impl Op for UvoLoss {
    fn name(&self) -> &'static str {
        "uvo_loss"
    }

    fn output_shapes(&self, inputs: &[Shape]) -> Result<Vec<Shape>> {
        let (b, l) = (self.batch, self.steps);
        if inputs.len() != 2 || inputs[0] != vec![b, l, 12] || inputs[1] != vec![b, l, 4, 4] {
            bail!("uvo_loss: expected inputs [{b}, {l}, 12] and [{b}, {l}, 4, 4], got {inputs:?}");
        }
        Ok(vec![vec![1], vec![STATS_LEN]])
    }

    fn saved_shapes(&self, _inputs: &[Shape]) -> Vec<Shape> {
        vec![
            vec![self.values_len()],
            vec![self.values_len()],
            vec![self.slab_len()],
        ]
    }

    fn differentiable_input(&self, i: usize) -> bool {
        i == 0
    }

    fn backward_uses_input(&self, _i: usize) -> bool {
        false
    }

    fn backward_uses_output(&self, _i: usize) -> bool {
        false
    }

    fn forward(&self, ctx: &ForwardCtx) -> Result<Vec<Dispatch>> {
        let (i, o, s) = (ctx.inputs, ctx.outputs, ctx.saved);
        self.record_forward(
            ctx.gpu,
            i[0].buffer,
            i[1].buffer,
            s[0].buffer,
            s[1].buffer,
            s[2].buffer,
            o[0].buffer,
            o[1].buffer,
        )
    }

    fn backward(&self, ctx: &BackwardCtx) -> Result<Vec<Dispatch>> {
        match &ctx.grad_inputs[0] {
            Some(g) => self.record_backward(
                ctx.gpu,
                ctx.saved[2].buffer,
                ctx.grad_outputs[0].buffer,
                ctx.grad_outputs[1].buffer,
                g.buffer,
            ),
            None => Ok(Vec::new()),
        }
    }
}
