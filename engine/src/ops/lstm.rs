//! One LSTM layer as a graph [`Op`] (PyTorch semantics, gate order i, f, g, o,
//! batch-first): the input projection of all steps in one GEMM, then per
//! step one dispatch that fuses the recurrent product with the gate and cell
//! update; backprop through time in reverse with the saved gates, then the
//! weight gradients as two GEMMs over all steps at once (`ops::gemm`).
//!
//! Inputs: `x [B,T,In]`, `w_ih [4H,In]`, `w_hh [4H,H]`, `b_ih [4H]`, `b_hh [4H]`,
//! `h0 [B,H]`, `c0 [B,H]` (zeros or a carried state). Outputs: `y [B,T,H]`,
//! `h_last [B,H]`, `c_last [B,H]`. Reference: `uvo::reference::lstm`.

use super::conv2d_operands::{Packed, Store};
use super::elementwise::{self, Binary};
use super::gemm::{gemm, GemmShape};
use super::reduce::column_sum;
use crate::gpu::kernel::{grid_1d, Binding};
use crate::gpu::{Dispatch, Gpu, KernelSpec};
use crate::op::{BackwardCtx, ForwardCtx, Op, Shape};
use crate::shaders::{self, Source};
use anyhow::{bail, Result};

const WG: u32 = 64;

crate::kernel_params! {
    /// `shaders/lstm_*.wgsl` (all four share it): `t` is the time step.
    struct LstmParams { batch: u32, steps: u32, hidden: u32, t: u32 }
}

fn spec(name: &'static str, source: &'static str, entry: &'static str) -> KernelSpec {
    KernelSpec::new(name, source, entry).with("WG", WG as f64)
}

/// The step kernels: with W_hh and the carried state in storage buffers
/// (GPUs) or in textures (CPU adapters, where a per-lane storage load is a
/// loop over the SIMD lanes and a texel fetch is not; see
/// `ops::conv2d_operands`), and the texture variants' packing kernels.
const FORWARD: [Source; 2] = [shaders::LSTM_FORWARD, shaders::LSTM_FORWARD_TEXTURES];
const BACKWARD: [Source; 2] = [shaders::LSTM_BACKWARD, shaders::LSTM_BACKWARD_TEXTURES];
const PACK: Source = shaders::LSTM_PACK_TEXTURES;

fn variant_spec(v: Source, entry: &'static str, store: Store) -> KernelSpec {
    store.kernel(&v, entry).with("WG", WG as f64)
}

fn forward_spec(store: Store) -> KernelSpec {
    variant_spec(
        FORWARD[(store == Store::Textures) as usize],
        "lstm_step",
        store,
    )
}

fn backward_spec(store: Store) -> KernelSpec {
    variant_spec(
        BACKWARD[(store == Store::Textures) as usize],
        "lstm_step_backward",
        store,
    )
}

fn pack_spec(entry: &'static str) -> KernelSpec {
    variant_spec(PACK, entry, Store::Textures)
}

/// Where a layer's step kernels read W_hh and the state they multiply:
/// `wanted`, else textures where conv2d keeps its operands in textures;
/// buffers where the textures (H x H and B x H texels) would not fit.
fn store(gpu: &Gpu, s: &LstmShape, wanted: Option<Store>) -> Store {
    wanted
        .unwrap_or_else(|| Store::default_for(gpu))
        .fitting(gpu, &[s.hidden * s.hidden, s.batch * s.hidden])
}

fn state_spec(in_sequence: bool) -> KernelSpec {
    spec(
        shaders::LSTM_STATE.name,
        shaders::LSTM_STATE.source,
        "lstm_copy_state",
    )
    .with("IN_SEQUENCE", if in_sequence { 1.0 } else { 0.0 })
}

fn grad_state_spec() -> KernelSpec {
    spec(
        shaders::LSTM_GRAD_STATE.name,
        shaders::LSTM_GRAD_STATE.source,
        "lstm_grad_h0",
    )
}

/// Every WGSL source of this op with its name (for the naga validation test).
pub fn shader_sources() -> Vec<(&'static str, &'static str)> {
    [
        forward_spec(Store::Buffers),
        forward_spec(Store::Textures),
        backward_spec(Store::Buffers),
        backward_spec(Store::Textures),
        pack_spec("pack_state"),
        state_spec(true),
        grad_state_spec(),
    ]
    .into_iter()
    .map(|s| (s.shader, s.source))
    .collect()
}

/// Sizes of one layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LstmShape {
    pub batch: usize,
    pub steps: usize,
    pub input: usize,
    pub hidden: usize,
}

impl LstmShape {
    pub fn from_inputs(inputs: &[Shape]) -> Result<Self> {
        if inputs.len() != 7 {
            bail!(
                "lstm: expected 7 inputs (x, w_ih, w_hh, b_ih, b_hh, h0, c0), got {}",
                inputs.len()
            );
        }
        let x = &inputs[0];
        if x.len() != 3 {
            bail!("lstm: x must be [B, T, In], got {x:?}");
        }
        let (batch, steps, input) = (x[0], x[1], x[2]);
        let w_hh = &inputs[2];
        if w_hh.len() != 2 || w_hh[0] != 4 * w_hh[1] {
            bail!("lstm: w_hh must be [4H, H], got {w_hh:?}");
        }
        let hidden = w_hh[1];
        let want: [(&str, Shape); 6] = [
            ("w_ih", vec![4 * hidden, input]),
            ("w_hh", vec![4 * hidden, hidden]),
            ("b_ih", vec![4 * hidden]),
            ("b_hh", vec![4 * hidden]),
            ("h0", vec![batch, hidden]),
            ("c0", vec![batch, hidden]),
        ];
        for (i, (name, shape)) in want.iter().enumerate() {
            if &inputs[i + 1] != shape {
                bail!("lstm: {name} must be {shape:?}, got {:?}", inputs[i + 1]);
            }
        }
        if batch == 0 || steps == 0 || input == 0 || hidden == 0 {
            bail!("lstm: empty shape {x:?} / hidden {hidden}");
        }
        Ok(Self {
            batch,
            steps,
            input,
            hidden,
        })
    }

    fn params(&self, t: usize) -> LstmParams {
        LstmParams {
            batch: self.batch as u32,
            steps: self.steps as u32,
            hidden: self.hidden as u32,
            t: t as u32,
        }
    }

    /// A texture of `texels` rgba32float texels for the texture step kernels.
    fn texture(&self, gpu: &Gpu, label: &str, texels: usize) -> Result<Packed> {
        Packed::allocate(gpu, Store::Textures, label, texels)
    }

    /// One of `lstm_pack_textures.wgsl`'s copies from `src` into `dst`.
    fn pack(
        &self,
        gpu: &Gpu,
        entry: &'static str,
        src: &wgpu::Buffer,
        dst: &Packed,
        texels: usize,
    ) -> Result<Dispatch> {
        gpu.dispatch_bindings(
            &pack_spec(entry),
            &self.params(0),
            &[Binding::Buffer(src), dst.binding()],
            grid_1d(
                (texels as u32).div_ceil(WG),
                gpu.limits.max_compute_workgroups_per_dimension,
            ),
        )
    }

    fn state_grid(&self, gpu: &Gpu) -> [u32; 3] {
        grid_1d(
            ((self.batch * self.hidden) as u32).div_ceil(WG),
            gpu.limits.max_compute_workgroups_per_dimension,
        )
    }
}

/// The LSTM layer op (shapes come from its inputs).
#[derive(Clone, Copy, Debug, Default)]
pub struct Lstm {
    /// Where the step kernels read W_hh and the state they multiply; `None`:
    /// as conv2d keeps its operands on this adapter (see `store`).
    pub store: Option<Store>,
}

impl Op for Lstm {
    fn name(&self) -> &'static str {
        "lstm"
    }

    fn output_shapes(&self, inputs: &[Shape]) -> Result<Vec<Shape>> {
        let s = LstmShape::from_inputs(inputs)?;
        Ok(vec![
            vec![s.batch, s.steps, s.hidden],
            vec![s.batch, s.hidden],
            vec![s.batch, s.hidden],
        ])
    }

    /// Activated gates `[B,T,4H]`, `h_{t-1}` and `c_{t-1}` per step `[B,T,H]`.
    fn saved_shapes(&self, inputs: &[Shape]) -> Vec<Shape> {
        let s = LstmShape::from_inputs(inputs).expect("validated by output_shapes");
        vec![
            vec![s.batch, s.steps, 4 * s.hidden],
            vec![s.batch, s.steps, s.hidden],
            vec![s.batch, s.steps, s.hidden],
        ]
    }

    /// The input projection of all steps `[B,T,4H]` and `b_ih + b_hh`.
    fn forward_scratch_shapes(&self, inputs: &[Shape]) -> Vec<Shape> {
        let s = LstmShape::from_inputs(inputs).expect("validated by output_shapes");
        vec![vec![s.batch, s.steps, 4 * s.hidden], vec![4 * s.hidden]]
    }

    /// Pre-activation gate gradients `[B,T,4H]`, carried dh and dc `[B,H]`,
    /// and a `[B,H]` sink for the copy kernel's unused half.
    fn backward_scratch_shapes(&self, inputs: &[Shape]) -> Vec<Shape> {
        let s = LstmShape::from_inputs(inputs).expect("validated by output_shapes");
        let state = vec![s.batch, s.hidden];
        vec![
            vec![s.batch, s.steps, 4 * s.hidden],
            state.clone(),
            state.clone(),
            state,
        ]
    }

    fn forward(&self, ctx: &ForwardCtx) -> Result<Vec<Dispatch>> {
        let shapes: Vec<Shape> = ctx.inputs.iter().map(|t| t.shape.to_vec()).collect();
        let s = LstmShape::from_inputs(&shapes)?;
        let gpu = ctx.gpu;
        let [x, w_ih, w_hh, b_ih, b_hh, h0, c0] =
            [0, 1, 2, 3, 4, 5, 6].map(|i| ctx.inputs[i].buffer);
        let [y, h_last, c_last] = [0, 1, 2].map(|i| ctx.outputs[i].buffer);
        let [gates, h_prev, c_prev] = [0, 1, 2].map(|i| ctx.saved[i].buffer);
        let (xproj, bias) = (ctx.scratch[0].buffer, ctx.scratch[1].buffer);
        let g4 = 4 * s.hidden;
        let mut out = Vec::with_capacity(s.steps + 3);
        out.push(elementwise::binary(
            gpu,
            Binary::Add(1.0),
            g4,
            b_ih,
            b_hh,
            bias,
        )?);
        out.push(gemm(
            gpu,
            &GemmShape::new(s.batch * s.steps, g4, s.input).trans_b(),
            x,
            w_ih,
            Some(bias),
            xproj,
        )?);
        out.push(gpu.dispatch(
            &state_spec(true),
            &s.params(0),
            &[h0, c0, h_prev, c_prev],
            s.state_grid(gpu),
        )?);
        let store = store(gpu, &s, self.store);
        let step = forward_spec(store);
        if store == Store::Buffers {
            for t in 0..s.steps {
                out.push(gpu.dispatch(
                    &step,
                    &s.params(t),
                    &[xproj, w_hh, h_prev, c_prev, gates, y, h_last, c_last],
                    s.state_grid(gpu),
                )?);
            }
            return Ok(out);
        }
        let w_in = s.texture(gpu, "lstm: W_hh for the forward", s.hidden * s.hidden)?;
        // W_hh (input 2) into the op's own texture: with fixed parameters, once.
        out.push(
            s.pack(
                gpu,
                "pack_forward_weights",
                w_hh,
                &w_in,
                s.hidden * s.hidden,
            )?
            .reading_only_inputs(&[2]),
        );
        // h_{t-1} alternates between two textures: step t reads state[t % 2].
        let state = [
            s.texture(gpu, "lstm: h", s.batch * s.hidden)?,
            s.texture(gpu, "lstm: h", s.batch * s.hidden)?,
        ];
        out.push(s.pack(gpu, "pack_state", h0, &state[0], s.batch * s.hidden)?);
        for t in 0..s.steps {
            out.push(gpu.dispatch_bindings(
                &step,
                &s.params(t),
                &[
                    Binding::Buffer(xproj),
                    w_in.binding(),
                    state[t % 2].binding(),
                    state[(t + 1) % 2].binding(),
                    Binding::Buffer(h_prev),
                    Binding::Buffer(c_prev),
                    Binding::Buffer(gates),
                    Binding::Buffer(y),
                    Binding::Buffer(h_last),
                    Binding::Buffer(c_last),
                ],
                s.state_grid(gpu),
            )?);
        }
        Ok(out)
    }

    fn backward(&self, ctx: &BackwardCtx) -> Result<Vec<Dispatch>> {
        let shapes: Vec<Shape> = ctx.inputs.iter().map(|t| t.shape.to_vec()).collect();
        let s = LstmShape::from_inputs(&shapes)?;
        let gpu = ctx.gpu;
        let [x, w_ih, w_hh] = [0, 1, 2].map(|i| ctx.inputs[i].buffer);
        let [dy, dh_last, dc_last] = [0, 1, 2].map(|i| ctx.grad_outputs[i].buffer);
        let [gates, h_prev, c_prev] = [0, 1, 2].map(|i| ctx.saved[i].buffer);
        let [dgates, dh_carry, dc_carry, sink_h] = [0, 1, 2, 3].map(|i| ctx.scratch[i].buffer);
        let grad = |i: usize| {
            ctx.grad_inputs
                .get(i)
                .and_then(|g| g.as_ref())
                .map(|t| t.buffer)
        };
        let rows = s.batch * s.steps;
        let g4 = 4 * s.hidden;
        let mut out = Vec::with_capacity(s.steps + 8);
        out.push(gpu.dispatch(
            &state_spec(false),
            &s.params(0),
            &[dh_last, dc_last, dh_carry, dc_carry],
            s.state_grid(gpu),
        )?);
        let store = store(gpu, &s, self.store);
        let step = backward_spec(store);
        if store == Store::Buffers {
            for t in (0..s.steps).rev() {
                out.push(gpu.dispatch(
                    &step,
                    &s.params(t),
                    &[dy, w_hh, gates, c_prev, dgates, dh_carry, dc_carry],
                    s.state_grid(gpu),
                )?);
            }
        } else {
            let w_in = s.texture(gpu, "lstm: W_hh for the backward", s.hidden * s.hidden)?;
            out.push(s.pack(
                gpu,
                "pack_backward_weights",
                w_hh,
                &w_in,
                s.hidden * s.hidden,
            )?);
            // dgates_{t+1} alternates between two textures: step t writes dg[t % 2].
            let dg = [
                s.texture(gpu, "lstm: dgates", s.batch * s.hidden)?,
                s.texture(gpu, "lstm: dgates", s.batch * s.hidden)?,
            ];
            for t in (0..s.steps).rev() {
                out.push(gpu.dispatch_bindings(
                    &step,
                    &s.params(t),
                    &[
                        Binding::Buffer(dy),
                        w_in.binding(),
                        Binding::Buffer(gates),
                        Binding::Buffer(c_prev),
                        Binding::Buffer(dgates),
                        Binding::Buffer(dh_carry),
                        Binding::Buffer(dc_carry),
                        dg[(t + 1) % 2].binding(),
                        dg[t % 2].binding(),
                    ],
                    s.state_grid(gpu),
                )?);
            }
        }
        if let Some(dh0) = grad(5) {
            out.push(gpu.dispatch(
                &grad_state_spec(),
                &s.params(0),
                &[w_hh, dgates, dh0],
                s.state_grid(gpu),
            )?);
        }
        if let Some(dc0) = grad(6) {
            // dc_carry now holds dL/dc0; copy it (the pair kernel copies h too, into a sink).
            out.push(gpu.dispatch(
                &state_spec(false),
                &s.params(0),
                &[dh_carry, dc_carry, sink_h, dc0],
                s.state_grid(gpu),
            )?);
        }
        if let Some(dw_ih) = grad(1) {
            out.push(gemm(
                gpu,
                &GemmShape::new(g4, s.input, rows).trans_a(),
                dgates,
                x,
                None,
                dw_ih,
            )?);
        }
        if let Some(dw_hh) = grad(2) {
            out.push(gemm(
                gpu,
                &GemmShape::new(g4, s.hidden, rows).trans_a(),
                dgates,
                h_prev,
                None,
                dw_hh,
            )?);
        }
        for i in [3, 4] {
            if let Some(db) = grad(i) {
                out.push(column_sum(gpu, rows, g4, 1.0, dgates, db)?);
            }
        }
        if let Some(dx) = grad(0) {
            out.push(gemm(
                gpu,
                &GemmShape::new(rows, s.input, g4),
                dgates,
                w_ih,
                None,
                dx,
            )?);
        }
        Ok(out)
    }
}
