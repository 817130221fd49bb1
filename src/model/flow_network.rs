//! Encoder + FlowNetS decoder + multi-scale EPE loss on the graph, for flow
//! pretraining: frame pairs `[N, 6, H, W]` (normalised as the odometry
//! network's input) in, flow6..flow2 and the loss
//! `sum_s SCALE_WEIGHTS[s] * EPE_s` out, where `EPE_s` is the masked mean
//! endpoint error at scale s in `DIV_FLOW` units (`ops::epe_loss`).
//!
//! [`FlowNet`] runs it on an [`Executor`] with the engine's Adam
//! (`ops::optim`) bound to every parameter: one submit per training step
//! (forward, backward, update), then only the loss and the five per-scale
//! EPEs are read back. With `batch_norm` the encoder normalises with each
//! batch's statistics and the running statistics follow every step on the
//! GPU (PyTorch's update), so the encoder file carries what inference and
//! `uvo train --init-encoder` need.

use super::checkpoint::Checkpoint;
use super::config::NetworkConfig;
use super::encoder::build_encoder_with_stats;
use super::executor::Executor;
use super::flow_decoder::{build_decoder, decoder_param_specs, flow_sizes, SCALE_WEIGHTS};
use super::layers::BatchNorm;
use super::params::{buffer_specs, param_specs, BufferSpec, HostTensor, ParamSpec, Parameters};
use crate::gpu::{Dispatch, Gpu};
use crate::graph::{Graph, TensorId};
use crate::ops::batch_norm::{self, BatchNormShape};
use crate::ops::epe_loss::WeightedEpe;
use crate::ops::optim::{Optimizer, OptimizerSettings};
use crate::tensor::Tensor;
use anyhow::{bail, Context, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::cell::Cell;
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

/// The flow network on the GPU for a fixed batch.
pub struct FlowNet {
    pub config: NetworkConfig,
    pub batch: usize,
    gpu: Arc<Gpu>,
    pub graph: FlowGraph,
    exec: Executor,
    /// Running statistics `[2, C]` (mean, variance) per batch-normalised layer.
    running: Vec<(Tensor, BatchNormShape)>,
    batches_tracked: Cell<u64>,
    optimizer: Option<Optimizer>,
    train_list: Vec<Dispatch>,
}

impl FlowNet {
    /// With `backward`, the backward from the loss is recorded (for training).
    pub fn new(gpu: &Arc<Gpu>, cfg: &NetworkConfig, batch: usize, backward: bool) -> Result<Self> {
        let graph = FlowGraph::build(cfg, batch)?;
        let seeds = if backward { vec![graph.loss] } else { vec![] };
        let exec = Executor::new(gpu, &graph.graph, &seeds)?;
        if backward {
            exec.grad(graph.loss).expect("seeded").write(gpu, &[1.0])?;
        }
        let mut running = Vec::new();
        for t in &graph.bn_stats {
            let c = [graph.graph.shape(*t)[1]];
            let node = graph
                .graph
                .nodes()
                .iter()
                .find(|n| n.outputs.contains(t))
                .context("batch norm stats without their op")?;
            let shape = BatchNorm::shape(&[
                graph.graph.shape(node.inputs[0]),
                c.as_slice(),
                c.as_slice(),
            ])?;
            running.push((Tensor::zeros(gpu, "bn.running", &[2, c[0]]), shape));
        }
        Ok(Self {
            config: cfg.clone(),
            batch,
            gpu: gpu.clone(),
            graph,
            exec,
            running,
            batches_tracked: Cell::new(0),
            optimizer: None,
            train_list: vec![],
        })
    }

    pub fn param_names(&self) -> Vec<String> {
        self.graph.params.iter().map(|(n, _)| n.clone()).collect()
    }

    /// Uploads parameters with exactly this network's names and shapes.
    pub fn set_parameters(&self, params: &Parameters) -> Result<()> {
        if params.config != self.config {
            bail!("flow parameters belong to another network config");
        }
        if params.names != self.param_names() {
            bail!("flow parameters do not name this network's tensors");
        }
        for ((name, t), host) in self.graph.params.iter().zip(&params.tensors) {
            if host.shape != self.graph.graph.shape(*t) {
                bail!(
                    "parameter {name}: shape {:?}, the network's {:?}",
                    host.shape,
                    self.graph.graph.shape(*t)
                );
            }
            self.exec
                .value(*t)
                .write(&self.gpu, &host.data)
                .with_context(|| format!("parameter {name}"))?;
        }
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
        for (i, (running, _)) in self.running.iter().enumerate() {
            // flow_buffer_specs order: mean then variance per layer.
            let mut data = params.buffers[2 * i].data.clone();
            data.extend_from_slice(&params.buffers[2 * i + 1].data);
            running
                .write(&self.gpu, &data)
                .with_context(|| format!("buffer {}", params.buffer_names[2 * i]))?;
        }
        self.batches_tracked.set(params.batches_tracked);
        Ok(())
    }

    fn read_named(&self, pick: impl Fn(TensorId) -> Result<Vec<f32>>) -> Result<Vec<HostTensor>> {
        let mut tensors = Vec::new();
        for (name, t) in &self.graph.params {
            tensors.push(HostTensor::new(
                self.graph.graph.shape(*t).to_vec(),
                pick(*t).with_context(|| format!("reading {name}"))?,
            ));
        }
        Ok(tensors)
    }

    /// Parameters and the running statistics as on the GPU now.
    pub fn parameters(&self) -> Result<Parameters> {
        let tensors = self.read_named(|t| self.exec.value(t).download(&self.gpu))?;
        let mut buffers = Vec::new();
        for (running, shape) in &self.running {
            let data = running.download(&self.gpu)?;
            let (mean, var) = data.split_at(shape.channels);
            buffers.push(HostTensor::new(vec![shape.channels], mean.to_vec()));
            buffers.push(HostTensor::new(vec![shape.channels], var.to_vec()));
        }
        let buffer_names = flow_buffer_specs(&self.config)
            .into_iter()
            .map(|s| s.name)
            .collect();
        Ok(Parameters {
            config: self.config.clone(),
            names: self.param_names(),
            tensors,
            buffer_names,
            buffers,
            batches_tracked: self.batches_tracked.get(),
        })
    }

    /// Gradients of the last backward, under the parameter names (no buffers).
    pub fn gradients(&self) -> Result<Parameters> {
        let tensors = self.read_named(|t| {
            self.exec
                .grad(t)
                .context("flow network built without backward")?
                .download(&self.gpu)
        })?;
        Ok(Parameters {
            config: self.config.clone(),
            names: self.param_names(),
            tensors,
            buffer_names: vec![],
            buffers: vec![],
            batches_tracked: 0,
        })
    }

    pub fn write_batch(&self, data: &FlowBatchData) -> Result<()> {
        self.exec
            .value(self.graph.pairs)
            .write(&self.gpu, data.pairs)
            .context("frame pairs")?;
        for s in 0..5 {
            self.exec
                .value(self.graph.targets[s])
                .write(&self.gpu, data.targets[s])
                .with_context(|| format!("flow target of scale {s}"))?;
            self.exec
                .value(self.graph.weights[s])
                .write(&self.gpu, data.weights[s])
                .with_context(|| format!("flow weights of scale {s}"))?;
        }
        Ok(())
    }

    pub fn write_pairs(&self, pairs: &[f32]) -> Result<()> {
        self.exec
            .value(self.graph.pairs)
            .write(&self.gpu, pairs)
            .context("frame pairs")
    }

    pub fn forward(&self) -> Result<()> {
        self.gpu.run(self.exec.forward_dispatches())
    }

    pub fn backward(&self) -> Result<()> {
        self.gpu.run(self.exec.backward_dispatches())
    }

    /// flow2 of the last forward, `[N, 2, H/4, W/4]` in DIV_FLOW units.
    pub fn finest_flow(&self) -> Result<Vec<f32>> {
        self.exec.value(self.graph.flows[4]).download(&self.gpu)
    }

    /// A prediction of the last forward (scale 0 = flow6 ... 4 = flow2).
    pub fn flow(&self, scale: usize) -> Result<Vec<f32>> {
        self.exec.value(self.graph.flows[scale]).download(&self.gpu)
    }

    /// The loss and the five per-scale EPEs (DIV_FLOW units) of the last forward.
    pub fn loss(&self) -> Result<(f32, [f32; 5])> {
        let l = self.exec.value(self.graph.loss).download(&self.gpu)?[0];
        let mut e = [0f32; 5];
        for (s, v) in e.iter_mut().enumerate() {
            *v = self.exec.value(self.graph.epe[s]).download(&self.gpu)?[0];
        }
        Ok((l, e))
    }

    /// Binds the optimizer to every parameter and its gradient (state at zero).
    pub fn attach_optimizer(&mut self, settings: OptimizerSettings) -> Result<()> {
        let params: Vec<_> = self
            .graph
            .params
            .iter()
            .map(|(_, t)| self.exec.value(*t))
            .collect();
        let grads: Vec<_> = self
            .graph
            .params
            .iter()
            .map(|(_, t)| {
                self.exec
                    .grad(*t)
                    .context("flow network built without backward")
            })
            .collect::<Result<_>>()?;
        let param_views: Vec<_> = params.iter().map(|t| t.view()).collect();
        let grad_views: Vec<_> = grads.iter().map(|t| t.view()).collect();
        let opt = Optimizer::new(&self.gpu, settings, &param_views, &grad_views)?;
        // The running statistics follow each step, from that step's batch statistics.
        let mut running_updates = Vec::new();
        for ((running, shape), stats) in self.running.iter().zip(&self.graph.bn_stats) {
            running_updates.push(
                batch_norm::running_update(
                    &self.gpu,
                    shape,
                    &self.exec.value(*stats).buffer,
                    &running.buffer,
                )
                .context("batch norm in flow training")?,
            );
        }
        self.train_list = self
            .exec
            .forward_dispatches()
            .iter()
            .chain(self.exec.backward_dispatches())
            .chain(opt.step_dispatches())
            .chain(&running_updates)
            .cloned()
            .collect();
        self.optimizer = Some(opt);
        Ok(())
    }

    pub fn optimizer(&self) -> Option<&Optimizer> {
        self.optimizer.as_ref()
    }

    /// Forward, backward and optimizer update in one submit.
    pub fn train_step(&self) -> Result<()> {
        self.optimizer.as_ref().context("no optimizer attached")?;
        self.gpu.run(&self.train_list)?;
        if !self.running.is_empty() {
            self.batches_tracked.set(self.batches_tracked.get() + 1);
        }
        Ok(())
    }

    /// Parameters and optimizer state.
    pub fn checkpoint(&self) -> Result<Checkpoint> {
        let optimizer = match &self.optimizer {
            Some(o) => Some(o.state(&self.gpu)?),
            None => None,
        };
        Ok(Checkpoint {
            params: self.parameters()?,
            optimizer,
        })
    }

    pub fn load_checkpoint(&self, ck: &Checkpoint) -> Result<()> {
        self.set_parameters(&ck.params)?;
        if let (Some(opt), Some(state)) = (&self.optimizer, &ck.optimizer) {
            opt.load_state(&self.gpu, state)?;
        }
        Ok(())
    }
}
