//! Encoder + FlowNetS decoder + multi-scale EPE loss on the graph, for flow
//! pretraining: frame pairs `[N, 6, H, W]` (normalised as the odometry
//! network's input) in, flow6..flow2 and the loss
//! `sum_s SCALE_WEIGHTS[s] * EPE_s` out, where `EPE_s` is the masked mean
//! endpoint error at scale s in `DIV_FLOW` units (`ops::epe_loss`).
//!
//! [`FlowNet`] compiles it into one [`graph::Plan`](crate::graph::Plan)
//! with the engine's Adam (`ops::optim`) as the plan's optimizer: one
//! submit per training step (forward, backward, update), then one readback
//! of the loss, the five per-scale EPEs and the optimizer's scalars. With `batch_norm` the encoder normalises with each
//! batch's statistics and the running statistics follow every step on the
//! GPU (PyTorch's update), so the encoder file carries what inference and
//! `uvo train --init-encoder` need.

use super::checkpoint::Checkpoint;
use super::compiled::CompiledModel;
use super::config::NetworkConfig;
use super::encoder::build_encoder_with_stats;
use super::flow_decoder::{build_decoder, decoder_param_specs, flow_sizes, SCALE_WEIGHTS};
use super::params::{buffer_specs, param_specs, BufferSpec, ParamSpec, Parameters};
use crate::gpu::Gpu;
use crate::graph::{Graph, Part, PlanOptions, TensorId};
use crate::ops::epe_loss::WeightedEpe;
use crate::ops::optim::{
    Optimizer, OptimizerSettings, SCALAR_GRAD_NORM, SCALAR_LR, SCALAR_SKIPPED,
};
use anyhow::{bail, Context, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// Prefix of the encoder's tensors (what `--init-encoder` reads).
pub const ENCODER_PREFIX: &str = "encoder.";

/// Every trained tensor of the flow network: the encoder's (those of
/// [`param_specs`] under `encoder.`, so whatever the encoder gains, batch
/// norm included, comes along), then the decoder's.
pub fn flow_param_specs(cfg: &NetworkConfig) -> Vec<ParamSpec> {
    param_specs(cfg)
        .into_iter()
        .filter(|s| s.name.starts_with(ENCODER_PREFIX))
        .chain(decoder_param_specs(cfg))
        .collect()
}

/// The encoder's buffers (batch-norm running statistics); the target
/// statistics of the odometry head are no part of the flow network.
pub fn flow_buffer_specs(cfg: &NetworkConfig) -> Vec<BufferSpec> {
    buffer_specs(cfg)
        .into_iter()
        .filter(|s| s.name.starts_with(ENCODER_PREFIX))
        .collect()
}

/// Seeded PyTorch-style initialisation of [`flow_param_specs`] (uniform in
/// each tensor's bound, drawn in order; batch-norm scales 1 and shifts 0)
/// and the buffers at their initial values.
pub fn init_flow_parameters(cfg: &NetworkConfig, seed: u64) -> Result<Parameters> {
    cfg.validate()?;
    Ok(Parameters::from_specs(
        cfg,
        &flow_param_specs(cfg),
        &flow_buffer_specs(cfg),
        &mut ChaCha8Rng::seed_from_u64(seed ^ 0xf10e_5eed),
    ))
}

/// The tape for a fixed batch of frame pairs.
pub struct FlowGraph {
    pub graph: Graph,
    /// `[N, 6, H, W]`
    pub pairs: TensorId,
    /// flow6..flow2, `[N, 2, h_s, w_s]`.
    pub flows: [TensorId; 5],
    /// Targets (flow / DIV_FLOW) and per-pixel weights `[N, 1, h_s, w_s]` per scale.
    pub targets: [TensorId; 5],
    pub weights: [TensorId; 5],
    /// Weighted EPE per scale `[1]` and the weighted sum `[1]`.
    pub epe: [TensorId; 5],
    pub loss: TensorId,
    pub params: Vec<(String, TensorId)>,
    /// With batch norm: each layer's batch statistics `[2, C]`.
    pub bn_stats: Vec<TensorId>,
}

impl FlowGraph {
    pub fn build(cfg: &NetworkConfig, batch: usize) -> Result<Self> {
        cfg.validate()?;
        if batch == 0 {
            bail!("flow network needs a batch of at least 1 frame pair");
        }
        let mut g = Graph::new();
        let params: Vec<(String, TensorId)> = flow_param_specs(cfg)
            .into_iter()
            .map(|s| (s.name.clone(), g.parameter(&s.name, &s.shape)))
            .collect();
        let p = |name: &str| {
            params
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, t)| *t)
                .unwrap_or_else(|| panic!("parameter {name} of the flow network"))
        };
        let pairs = g.input("pairs", &[batch, 6, cfg.image_height, cfg.image_width]);
        let encoder = build_encoder_with_stats(&mut g, cfg, pairs, &p)?;
        let flows = build_decoder(&mut g, &encoder.layers, &p)?;
        let sizes = flow_sizes(cfg);
        let mut targets = [pairs; 5];
        let mut weights = [pairs; 5];
        let mut epe = [pairs; 5];
        let mut loss = None;
        for s in 0..5 {
            let (h, w) = sizes[s];
            targets[s] = g.input(&format!("target{s}"), &[batch, 2, h, w]);
            weights[s] = g.input(&format!("weight{s}"), &[batch, 1, h, w]);
            epe[s] = g.apply1(WeightedEpe::default(), &[flows[s], targets[s], weights[s]])?;
            let term = g.scale(epe[s], SCALE_WEIGHTS[s])?;
            loss = Some(match loss {
                None => term,
                Some(l) => g.add(l, term)?,
            });
        }
        Ok(Self {
            graph: g,
            pairs,
            flows,
            targets,
            weights,
            epe,
            loss: loss.expect("five scales"),
            params,
            bn_stats: encoder.batch_stats,
        })
    }
}

/// One batch of training data: pairs `[N, 6, H, W]`, and per scale the
/// targets `[N, 2, h, w]` and weights `[N, 1, h, w]`.
pub struct FlowBatchData<'a> {
    pub pairs: &'a [f32],
    pub targets: [&'a [f32]; 5],
    pub weights: [&'a [f32]; 5],
}

/// What one flow training step gives back (one readback).
#[derive(Clone, Copy, Debug)]
pub struct FlowStep {
    pub loss: f32,
    /// Weighted EPE per scale (flow6..flow2), DIV_FLOW units.
    pub epe: [f32; 5],
    pub lr: f32,
    pub grad_norm: f32,
    /// The gradient was not finite: nothing was updated.
    pub skipped: bool,
}

/// The flow network on the GPU for a fixed batch.
pub struct FlowNet {
    pub config: NetworkConfig,
    pub batch: usize,
    pub graph: FlowGraph,
    model: CompiledModel,
}

impl FlowNet {
    /// With `backward`, the backward from the loss is recorded (for
    /// training), and with `optimizer` too, its update after it.
    pub fn new(
        gpu: &Arc<Gpu>,
        cfg: &NetworkConfig,
        batch: usize,
        backward: bool,
        optimizer: Option<OptimizerSettings>,
    ) -> Result<Self> {
        if optimizer.is_some() && !backward {
            bail!("an optimizer needs a flow network with a backward");
        }
        let graph = FlowGraph::build(cfg, batch)?;
        let plan = if backward {
            PlanOptions::gradients(graph.loss)
        } else {
            PlanOptions::inference().keep(&[graph.loss])
        };
        let plan = plan.keep(&graph.flows).keep(&graph.epe);
        let model = CompiledModel::compile(
            gpu,
            &graph.graph,
            graph.params.clone(),
            &graph.bn_stats,
            plan,
            optimizer,
        )?;
        Ok(Self {
            config: cfg.clone(),
            batch,
            graph,
            model,
        })
    }

    pub fn param_names(&self) -> Vec<String> {
        self.model.param_names()
    }

    /// Uploads parameters with exactly this network's names and shapes.
    pub fn set_parameters(&self, params: &Parameters) -> Result<()> {
        if params.config != self.config {
            bail!("flow parameters belong to another network config");
        }
        if params.names != self.param_names() {
            bail!("flow parameters do not name this network's tensors");
        }
        self.model.write_params(&params.tensors)?;
        let want: Vec<String> = flow_buffer_specs(&self.config)
            .into_iter()
            .map(|s| s.name)
            .collect();
        if params.buffer_names != want {
            bail!(
                "flow parameters hold buffers {:?}, the network needs {:?}",
                params.buffer_names,
                want
            );
        }
        params.validate_buffers()?;
        // flow_buffer_specs order: mean then variance per layer.
        self.model
            .write_running(&params.buffer_names, &params.buffers)?;
        self.model.set_batches_tracked(params.batches_tracked);
        Ok(())
    }

    /// Parameters and the running statistics as on the GPU now.
    pub fn parameters(&self) -> Result<Parameters> {
        let buffer_names = flow_buffer_specs(&self.config)
            .into_iter()
            .map(|s| s.name)
            .collect();
        Ok(Parameters {
            config: self.config.clone(),
            names: self.param_names(),
            tensors: self.model.read_params()?,
            buffer_names,
            buffers: self.model.read_running()?,
            batches_tracked: self.model.batches_tracked(),
        })
    }

    /// Gradients of the last backward, under the parameter names (no buffers).
    pub fn gradients(&self) -> Result<Parameters> {
        Ok(Parameters {
            config: self.config.clone(),
            names: self.param_names(),
            tensors: self.model.gradients()?,
            buffer_names: vec![],
            buffers: vec![],
            batches_tracked: 0,
        })
    }

    pub fn write_batch(&self, data: &FlowBatchData) -> Result<()> {
        let plan = &self.model.plan;
        plan.write(self.graph.pairs, data.pairs)
            .context("frame pairs")?;
        for s in 0..5 {
            plan.write(self.graph.targets[s], data.targets[s])
                .with_context(|| format!("flow target of scale {s}"))?;
            plan.write(self.graph.weights[s], data.weights[s])
                .with_context(|| format!("flow weights of scale {s}"))?;
        }
        Ok(())
    }

    pub fn write_pairs(&self, pairs: &[f32]) -> Result<()> {
        self.model
            .plan
            .write(self.graph.pairs, pairs)
            .context("frame pairs")
    }

    /// Runs the forward only (no gradient, no update).
    pub fn forward(&self) -> Result<()> {
        self.model.forward()
    }

    /// After [`FlowNet::forward`]: the backward (and the update, with an optimizer).
    pub fn backward(&self) -> Result<()> {
        self.model.backward()
    }

    /// flow2 of the last forward, `[N, 2, H/4, W/4]` in DIV_FLOW units.
    pub fn finest_flow(&self) -> Result<Vec<f32>> {
        self.flow(4)
    }

    /// A prediction of the last forward (scale 0 = flow6 ... 4 = flow2).
    pub fn flow(&self, scale: usize) -> Result<Vec<f32>> {
        self.model.plan.read(self.graph.flows[scale])
    }

    /// The loss and the five per-scale EPEs (DIV_FLOW units) of the last forward.
    pub fn loss(&self) -> Result<(f32, [f32; 5])> {
        let r = self.model.run(Part::ReadBack, &self.loss_and_epe())?;
        Ok(loss_and_epe_of(&r.tensors))
    }

    /// The loss, then the five EPEs: what a step reads back.
    fn loss_and_epe(&self) -> Vec<TensorId> {
        let mut read = vec![self.graph.loss];
        read.extend_from_slice(&self.graph.epe);
        read
    }

    pub fn optimizer(&self) -> Option<&Optimizer> {
        self.model.optimizer()
    }

    /// Forward, backward and optimizer update in one submit, then one
    /// readback of the loss, the EPEs and the optimizer's scalars.
    pub fn train_step(&self) -> Result<FlowStep> {
        if self.optimizer().is_none() {
            bail!("train_step needs a flow network built with an optimizer");
        }
        let r = self.model.run(Part::Whole, &self.loss_and_epe())?;
        let (loss, epe) = loss_and_epe_of(&r.tensors);
        Ok(FlowStep {
            loss,
            epe,
            lr: r.optimizer[SCALAR_LR],
            grad_norm: r.optimizer[SCALAR_GRAD_NORM],
            skipped: r.optimizer[SCALAR_SKIPPED] != 0.0,
        })
    }

    /// Parameters and optimizer state.
    pub fn checkpoint(&self) -> Result<Checkpoint> {
        self.model.checkpoint(self.parameters()?)
    }

    pub fn load_checkpoint(&self, ck: &Checkpoint) -> Result<()> {
        self.set_parameters(&ck.params)?;
        self.model.load_checkpoint_state(ck)
    }
}

/// The loss and the five EPEs from the tensors [`FlowNet`] reads back, in that order.
fn loss_and_epe_of(tensors: &[Vec<f32>]) -> (f32, [f32; 5]) {
    let mut epe = [0f32; 5];
    for (s, e) in epe.iter_mut().enumerate() {
        *e = tensors[1 + s][0];
    }
    (tensors[0][0], epe)
}
