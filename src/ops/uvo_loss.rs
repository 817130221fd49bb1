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
//! Usable standalone ([`UvoLoss::record_forward`] / [`UvoLoss::record_backward`],
//! or [`LossPlan`]) and as a graph [`Op`].

use super::launch::{check_len, grid_for, word};
use crate::gpu::{Dispatch, Gpu, KernelSpec};
use crate::graph::{BackwardCtx, ForwardCtx, Op, Shape};
pub use crate::ops::loss_config::{windows, LossConfig, LossKind};
use anyhow::{bail, Result};

/// `shaders/uvo_loss.wgsl` after the SE(3) and compounding helpers it uses.
pub const TERMS_SHADER: &str = concat!(
    include_str!("../../shaders/se3.wgsl"),
    include_str!("../../shaders/se3_compound.wgsl"),
    include_str!("../../shaders/uvo_loss.wgsl")
);
pub const GRAD_SHADER: &str = include_str!("../../shaders/uvo_loss_grad.wgsl");
pub const SCALARS_SHADER: &str = include_str!("../../shaders/uvo_loss_scalars.wgsl");

/// Longest composed window the kernel keeps intermediates for.
pub const MAX_WINDOW: usize = 8;
const WG: u32 = 64;

/// Length of the `stats` output: `[l_inc, l_comp, nonpd, failed]`.
pub const STATS_LEN: usize = 4;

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
        let p = [
            word(self.batch, "batch")?,
            word(self.steps, "steps")?,
            word(self.window, "window")?,
            word(self.n_terms, "terms")?,
            word(self.window, "slab width")?,
            row,
            0,
            0,
        ];
        let w = self.cfg.axis_weights.map(|v| (v as f32).to_bits());
        let p: Vec<u32> = p
            .into_iter()
            .chain(w[..3].iter().copied())
            .chain([0])
            .chain(w[3..].iter().copied())
            .chain([0])
            .collect();
        let terms = gpu.dispatch(&spec, &p, &[outputs, gt, values, flags, slab], grid)?;
        let spec = KernelSpec::new("uvo_loss_scalars", SCALARS_SHADER, "reduce_scalars");
        let p = [
            word(self.batch, "batch")?,
            word(self.steps, "steps")?,
            word(self.n_terms, "terms")?,
            word(self.n_windows, "windows")?,
            self.inc_weight().to_bits(),
            self.comp_mean_weight().to_bits(),
            self.composed_weight().to_bits(),
            0,
        ];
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
        let p = [
            word(self.batch, "batch")?,
            word(self.steps, "steps")?,
            word(if self.n_windows == 0 { 1 } else { self.window }, "window")?,
            word(self.n_terms, "terms")?,
            word(self.window, "slab width")?,
            row,
            self.inc_weight().to_bits(),
            self.comp_mean_weight().to_bits(),
            self.composed_weight().to_bits(),
            0,
            0,
            0,
        ];
        Ok(vec![gpu.dispatch(
            &spec,
            &p,
            &[slab, up_loss, up_stats, grad],
            grid,
        )?])
    }
}

/// The loss with its own buffers: write `outputs` and `gt`, run `dispatches`
/// (forward then backward with upstream 1), read `loss`, `stats`, `grad`.
pub struct LossPlan {
    pub loss_op: UvoLoss,
    pub outputs: wgpu::Buffer,
    pub gt: wgpu::Buffer,
    pub values: wgpu::Buffer,
    pub flags: wgpu::Buffer,
    pub slab: wgpu::Buffer,
    pub loss: wgpu::Buffer,
    pub stats: wgpu::Buffer,
    pub upstream: wgpu::Buffer,
    pub stats_upstream: wgpu::Buffer,
    pub grad: wgpu::Buffer,
    pub dispatches: Vec<Dispatch>,
}

/// What one run of a [`LossPlan`] gives back.
#[derive(Clone, Debug)]
pub struct LossValues {
    pub loss: f32,
    pub l_inc: f32,
    pub l_comp: f32,
    pub nonpd: u32,
    pub failed: u32,
    pub grad: Vec<f32>,
}

impl LossPlan {
    pub fn new(gpu: &Gpu, loss_op: UvoLoss) -> Result<LossPlan> {
        let buf = |label: &str, n: usize| gpu.storage_buffer(label, (n * 4) as u64);
        let outputs = buf("loss.outputs", loss_op.outputs_len());
        let gt = buf("loss.gt_rel", loss_op.gt_len());
        let values = buf("loss.values", loss_op.values_len());
        let flags = buf("loss.flags", loss_op.values_len());
        let slab = buf("loss.slab", loss_op.slab_len());
        let loss = buf("loss.loss", 1);
        let stats = buf("loss.stats", STATS_LEN);
        let upstream = gpu.upload_f32("loss.upstream", &[1.0]);
        let stats_upstream = gpu.upload_f32("loss.stats_upstream", &[0.0; STATS_LEN]);
        let grad = buf("loss.grad", loss_op.outputs_len());
        let mut dispatches =
            loss_op.record_forward(gpu, &outputs, &gt, &values, &flags, &slab, &loss, &stats)?;
        dispatches.extend(loss_op.record_backward(
            gpu,
            &slab,
            &upstream,
            &stats_upstream,
            &grad,
        )?);
        Ok(LossPlan {
            loss_op,
            outputs,
            gt,
            values,
            flags,
            slab,
            loss,
            stats,
            upstream,
            stats_upstream,
            grad,
            dispatches,
        })
    }

    /// Uploads the inputs, runs forward and backward, reads the results.
    pub fn run(&self, gpu: &Gpu, outputs: &[f32], gt_rel: &[f32]) -> Result<LossValues> {
        if outputs.len() != self.loss_op.outputs_len() || gt_rel.len() != self.loss_op.gt_len() {
            bail!(
                "loss inputs: expected {} outputs and {} gt values, got {} and {}",
                self.loss_op.outputs_len(),
                self.loss_op.gt_len(),
                outputs.len(),
                gt_rel.len()
            );
        }
        gpu.queue
            .write_buffer(&self.outputs, 0, bytemuck::cast_slice(outputs));
        gpu.queue
            .write_buffer(&self.gt, 0, bytemuck::cast_slice(gt_rel));
        gpu.run(&self.dispatches)?;
        let loss = gpu.read_f32(&self.loss, 1)?[0];
        let stats = gpu.read_f32(&self.stats, STATS_LEN)?;
        let grad = gpu.read_f32(&self.grad, self.loss_op.outputs_len())?;
        Ok(LossValues {
            loss,
            l_inc: stats[0],
            l_comp: stats[1],
            nonpd: stats[2] as u32,
            failed: stats[3] as u32,
            grad,
        })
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
