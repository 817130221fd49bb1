//! The UVO network assembled on the graph (spec "Network"): frame pairs ->
//! nine convolutions with LeakyReLU(0.1) -> global average pooling per step
//! -> an LSTM of `lstm_layers` layers -> fc1 -> LeakyReLU -> fc2, 12 numbers
//! per step. Dropout (when the config enables it) acts on the input of each
//! LSTM layer and of fc1.
//!
//! [`Network`] binds the recorded graph to GPU buffers ([`Executor`]): write
//! images, run the forward, read the `[B, T, 12]` outputs; write the
//! gradient of the outputs, run the backward (and an optimizer step in the
//! same submit). The LSTM state starts at zero unless carried in.
//!
//! Batch norm and standardised targets (config `batch_norm`,
//! `standardised_targets`): a network with a backward is the training
//! network — batch norm normalises with the batch's statistics, and each
//! optimizer step (in the same submit) updates the running statistics kept
//! in GPU buffers next to the parameters; the target statistics are graph
//! inputs the output layer reads. A network without a backward is the
//! inference network: it records the plain network of
//! [`NetworkConfig::folded`] and `set_parameters` folds the running and
//! target statistics into the convs and fc2 ([`Parameters::folded`]).

use super::checkpoint::Checkpoint;
use super::config::{NetworkConfig, OUTPUT_WIDTH};
use super::encoder::build_encoder_with_stats;
use super::executor::Executor;
use super::layers::{BatchNorm, Destandardise, FramePairs, Reshape};
use super::params::{buffer_specs, param_specs, HostTensor, Parameters, TARGET_MEAN, TARGET_STD};
use crate::gpu::{Dispatch, Gpu};
use crate::graph::{Graph, TensorId};
use crate::ops::batch_norm::{self, BatchNormShape};
use crate::ops::dropout::Dropout;
use crate::ops::lstm::Lstm;
use crate::ops::optim::{Optimizer, OptimizerSettings};
use crate::ops::uvo_loss::{LossConfig, UvoLoss};
use crate::tensor::Tensor;
use anyhow::{bail, Context, Result};
use std::cell::Cell;
use std::sync::Arc;

/// The tape of the network for a fixed batch and sequence length.
pub struct NetworkGraph {
    pub graph: Graph,
    /// `[B, T+1, 3, H, W]`
    pub images: TensorId,
    /// `[B, T, 12]`
    pub outputs: TensorId,
    /// Per LSTM layer: initial and final state `[B, H]`.
    pub h0: Vec<TensorId>,
    pub c0: Vec<TensorId>,
    pub h_last: Vec<TensorId>,
    pub c_last: Vec<TensorId>,
    /// `[1]`, present when dropout is on.
    pub dropout_seed: Option<TensorId>,
    /// Parameters in checkpoint order, with their names.
    pub params: Vec<(String, TensorId)>,
    /// With `batch_norm`: per encoder layer the batch statistics `[2, C]`.
    pub bn_stats: Vec<TensorId>,
    /// With `standardised_targets`: the inputs `[6]` holding the target
    /// mean and standard deviation.
    pub target_stats: Option<(TensorId, TensorId)>,
    /// With a loss: ground-truth relative poses `[B, T, 4, 4]`, the loss `[1]`
    /// and its stats `[l_inc, l_comp, nonpd, failed]`.
    pub loss: Option<LossTensors>,
}

#[derive(Clone, Copy, Debug)]
pub struct LossTensors {
    pub gt_rel: TensorId,
    pub loss: TensorId,
    pub stats: TensorId,
}

impl NetworkGraph {
    /// `dropout`: record the dropout ops (training, or MC dropout at inference).
    /// `loss`: append the training loss (`ops::uvo_loss`) on the outputs.
    pub fn build(
        cfg: &NetworkConfig,
        batch: usize,
        steps: usize,
        dropout: bool,
        loss: Option<LossConfig>,
    ) -> Result<Self> {
        cfg.validate()?;
        if batch == 0 || steps == 0 {
            bail!("network needs batch >= 1 and steps >= 1, got batch {batch}, steps {steps}");
        }
        let mut g = Graph::new();
        let params: Vec<(String, TensorId)> = param_specs(cfg)
            .into_iter()
            .map(|s| (s.name.clone(), g.parameter(&s.name, &s.shape)))
            .collect();
        let p = |name: &str| {
            params
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, t)| *t)
                .expect("parameter of the config")
        };
        let images = g.input(
            "images",
            &[batch, steps + 1, 3, cfg.image_height, cfg.image_width],
        );
        let use_dropout = dropout && cfg.dropout > 0.0;
        let dropout_seed = use_dropout.then(|| g.input("dropout_seed", &[1]));
        let drop = |g: &mut Graph, x: TensorId| -> Result<TensorId> {
            match dropout_seed {
                Some(seed) => g.apply1(Dropout::new(cfg.dropout)?, &[x, seed]),
                None => Ok(x),
            }
        };
        let pairs = g.apply1(FramePairs, &[images])?;
        let encoder = build_encoder_with_stats(&mut g, cfg, pairs, &p)?;
        let pooled = g.global_avg_pool(*encoder.layers.last().expect("nine layers"))?;
        let mut seq = g.apply1(Reshape(vec![batch, steps, cfg.feature_width()]), &[pooled])?;
        let h = cfg.lstm_hidden;
        let (mut h0, mut c0, mut h_last, mut c_last) = (vec![], vec![], vec![], vec![]);
        for l in 0..cfg.lstm_layers {
            seq = drop(&mut g, seq)?;
            let hi = g.input(&format!("h0_l{l}"), &[batch, h]);
            let ci = g.input(&format!("c0_l{l}"), &[batch, h]);
            let names = ["weight_ih", "weight_hh", "bias_ih", "bias_hh"]
                .map(|n| p(&format!("lstm.{n}_l{l}")));
            let outs = g.apply(Lstm, &[seq, names[0], names[1], names[2], names[3], hi, ci])?;
            seq = outs[0];
            h0.push(hi);
            c0.push(ci);
            h_last.push(outs[1]);
            c_last.push(outs[2]);
        }
        let flat = g.apply1(Reshape(vec![batch * steps, h]), &[seq])?;
        let flat = drop(&mut g, flat)?;
        let fc1 = g.linear(flat, p("head.fc1.weight"), p("head.fc1.bias"))?;
        let act = g.leaky_relu(fc1)?;
        let mut fc2 = g.linear(act, p("head.fc2.weight"), p("head.fc2.bias"))?;
        let target_stats = cfg
            .standardised_targets
            .then(|| (g.input(TARGET_MEAN, &[6]), g.input(TARGET_STD, &[6])));
        if let Some((mean, std)) = target_stats {
            fc2 = g.apply1(Destandardise, &[fc2, mean, std])?;
        }
        let outputs = g.apply1(Reshape(vec![batch, steps, OUTPUT_WIDTH]), &[fc2])?;
        let loss = match loss {
            Some(cfg) => {
                let gt_rel = g.input("gt_rel", &[batch, steps, 4, 4]);
                let outs = g.apply(UvoLoss::new(cfg, batch, steps)?, &[outputs, gt_rel])?;
                Some(LossTensors {
                    gt_rel,
                    loss: outs[0],
                    stats: outs[1],
                })
            }
            None => None,
        };
        Ok(Self {
            graph: g,
            images,
            outputs,
            h0,
            c0,
            h_last,
            c_last,
            dropout_seed,
            params,
            bn_stats: encoder.batch_stats,
            target_stats,
            loss,
        })
    }
}

/// Options of a [`Network`] instance.
#[derive(Clone, Copy, Debug, Default)]
pub struct NetworkOptions {
    /// Record the backward (gradients of every parameter), seeded by the
    /// gradient of the outputs the host writes, or by the loss.
    pub backward: bool,
    /// Apply dropout (training, or Monte Carlo dropout at inference).
    pub dropout: bool,
    /// Append this loss; with `backward`, the backward starts from it.
    pub loss: Option<LossConfig>,
}

/// The network on the GPU for a fixed batch and sequence length.
pub struct Network {
    /// The config the network was asked for (that of the checkpoints it loads).
    pub config: NetworkConfig,
    /// The config recorded: `config`, or its folded form for inference.
    graph_config: NetworkConfig,
    /// Running statistics `[2, C]` (mean, variance) per batch-normalised
    /// layer with the shape of its batch; training networks only.
    running: Vec<(Tensor, BatchNormShape)>,
    batches_tracked: Cell<u64>,
    pub batch: usize,
    pub steps: usize,
    gpu: Arc<Gpu>,
    pub graph: NetworkGraph,
    exec: Executor,
    optimizer: Option<Optimizer>,
    /// Backward + update, and forward + backward + update, recorded when the
    /// optimizer is attached (so a step allocates nothing).
    update_list: Vec<Dispatch>,
    train_list: Vec<Dispatch>,
}

impl Network {
    pub fn new(
        gpu: &Arc<Gpu>,
        config: &NetworkConfig,
        batch: usize,
        steps: usize,
        options: NetworkOptions,
    ) -> Result<Self> {
        config.validate()?;
        let graph_config = if options.backward {
            config.clone()
        } else {
            config.folded()
        };
        let graph =
            NetworkGraph::build(&graph_config, batch, steps, options.dropout, options.loss)?;
        let seeds = match (options.backward, &graph.loss) {
            (false, _) => vec![],
            (true, Some(l)) => vec![l.loss, l.stats],
            (true, None) => vec![graph.outputs],
        };
        let exec = Executor::new(gpu, &graph.graph, &seeds)?;
        if let (true, Some(l)) = (options.backward, &graph.loss) {
            // d loss / d loss; the stats are for logging and get no gradient.
            exec.grad(l.loss).expect("seeded").write(gpu, &[1.0])?;
        }
        let mut running = Vec::new();
        for t in &graph.bn_stats {
            // stats [2, C]; the op that wrote them reads the conv output [N, C, H, W].
            let c = [graph.graph.shape(*t)[1]];
            let node = graph
                .graph
                .nodes()
                .iter()
                .find(|n| n.outputs.contains(t))
                .context("batch norm stats without their op")?;
            let input = graph.graph.shape(node.inputs[0]);
            let shape = BatchNorm::shape(&[input, c.as_slice(), c.as_slice()])?;
            let c = c[0];
            running.push((Tensor::zeros(gpu, "bn.running", &[2, c]), shape));
        }
        Ok(Self {
            config: config.clone(),
            graph_config,
            running,
            batches_tracked: Cell::new(0),
            batch,
            steps,
            gpu: gpu.clone(),
            graph,
            exec,
            optimizer: None,
            update_list: vec![],
            train_list: vec![],
        })
    }

    /// Whether this network runs the folded inference form of its config.
    pub fn is_folded(&self) -> bool {
        self.graph_config != self.config
    }

    /// Uploads parameters and buffers. Their config must equal the
    /// network's; an inference network folds them first (it also takes
    /// parameters already folded, of the config [`NetworkConfig::folded`]).
    pub fn set_parameters(&self, params: &Parameters) -> Result<()> {
        let folded;
        let params = if params.config == self.graph_config {
            params
        } else if params.config == self.config {
            folded = params.folded()?;
            &folded
        } else {
            bail!("parameters belong to another network config");
        };
        params.validate_buffers()?;
        for ((name, t), host) in self.graph.params.iter().zip(&params.tensors) {
            self.exec
                .value(*t)
                .write(&self.gpu, &host.data)
                .with_context(|| format!("parameter {name}"))?;
        }
        let layers = params
            .buffer_names
            .iter()
            .zip(&params.buffers)
            .filter(|(n, _)| n.ends_with(".running_mean"))
            .count();
        if layers != self.running.len() {
            bail!(
                "parameters hold running statistics of {layers} layers, the network has {}",
                self.running.len()
            );
        }
        for (i, (running, _)) in self.running.iter().enumerate() {
            // Buffers come in buffer_specs order: mean then variance per layer.
            let mut data = params.buffers[2 * i].data.clone();
            data.extend_from_slice(&params.buffers[2 * i + 1].data);
            running
                .write(&self.gpu, &data)
                .with_context(|| format!("buffer {}", params.buffer_names[2 * i]))?;
        }
        if let Some((mean, std)) = self.graph.target_stats {
            for (t, name) in [(mean, TARGET_MEAN), (std, TARGET_STD)] {
                let host = params
                    .buffer(name)
                    .with_context(|| format!("parameters lack buffer {name}"))?;
                self.exec
                    .value(t)
                    .write(&self.gpu, &host.data)
                    .with_context(|| format!("buffer {name}"))?;
            }
        }
        self.batches_tracked.set(params.batches_tracked);
        Ok(())
    }

    fn read_named(
        &self,
        pick: impl Fn(TensorId) -> Result<Vec<f32>>,
    ) -> Result<(Vec<String>, Vec<HostTensor>)> {
        let mut tensors = Vec::new();
        for (name, t) in &self.graph.params {
            let shape = self.graph.graph.shape(*t).to_vec();
            tensors.push(HostTensor::new(
                shape,
                pick(*t).with_context(|| format!("reading {name}"))?,
            ));
        }
        Ok((
            self.graph.params.iter().map(|(n, _)| n.clone()).collect(),
            tensors,
        ))
    }

    /// Parameters and buffers as on the GPU now (an inference network's are
    /// the folded ones, of [`NetworkConfig::folded`]).
    pub fn parameters(&self) -> Result<Parameters> {
        let (names, tensors) = self.read_named(|t| self.exec.value(t).download(&self.gpu))?;
        let specs = buffer_specs(&self.graph_config);
        let mut buffers = Vec::with_capacity(specs.len());
        for (running, shape) in &self.running {
            let data = running.download(&self.gpu)?;
            let (mean, var) = data.split_at(shape.channels);
            buffers.push(HostTensor::new(vec![shape.channels], mean.to_vec()));
            buffers.push(HostTensor::new(vec![shape.channels], var.to_vec()));
        }
        if let Some((mean, std)) = self.graph.target_stats {
            for t in [mean, std] {
                buffers.push(HostTensor::new(
                    vec![6],
                    self.exec.value(t).download(&self.gpu)?,
                ));
            }
        }
        let batches_tracked = if self.graph_config.batch_norm {
            self.batches_tracked.get()
        } else {
            0
        };
        Ok(Parameters {
            config: self.graph_config.clone(),
            names,
            tensors,
            buffer_names: specs.into_iter().map(|s| s.name).collect(),
            buffers,
            batches_tracked,
        })
    }

    /// Gradients of the last backward, one per parameter, under the
    /// parameter names (no buffers: they get none).
    pub fn gradients(&self) -> Result<Parameters> {
        let (names, tensors) = self.read_named(|t| {
            self.exec
                .grad(t)
                .context("network built without backward")?
                .download(&self.gpu)
        })?;
        Ok(Parameters {
            config: self.graph_config.clone(),
            names,
            tensors,
            buffer_names: vec![],
            buffers: vec![],
            batches_tracked: 0,
        })
    }

    pub fn write_images(&self, images: &[f32]) -> Result<()> {
        self.exec
            .value(self.graph.images)
            .write(&self.gpu, images)
            .context("images")
    }

    /// Sets the seed of the dropout masks (a new one per step or MC sample).
    pub fn set_dropout_seed(&self, seed: u32) -> Result<()> {
        match self.graph.dropout_seed {
            Some(t) => self
                .exec
                .value(t)
                .write(&self.gpu, &[(seed % (1 << 24)) as f32]),
            None => Ok(()),
        }
    }

    /// Initial LSTM state per layer (zeros unless written).
    pub fn write_initial_state(&self, layer: usize, h: &[f32], c: &[f32]) -> Result<()> {
        self.exec.value(self.graph.h0[layer]).write(&self.gpu, h)?;
        self.exec.value(self.graph.c0[layer]).write(&self.gpu, c)
    }

    pub fn final_state(&self, layer: usize) -> Result<(Vec<f32>, Vec<f32>)> {
        Ok((
            self.exec
                .value(self.graph.h_last[layer])
                .download(&self.gpu)?,
            self.exec
                .value(self.graph.c_last[layer])
                .download(&self.gpu)?,
        ))
    }

    pub fn forward_dispatches(&self) -> &[Dispatch] {
        self.exec.forward_dispatches()
    }

    /// The value and gradient buffers (streaming inference copies the LSTM
    /// state between them on the GPU).
    pub fn executor(&self) -> &Executor {
        &self.exec
    }

    pub fn forward(&self) -> Result<()> {
        self.gpu.run(self.exec.forward_dispatches())
    }

    pub fn outputs(&self) -> Result<Vec<f32>> {
        self.exec.value(self.graph.outputs).download(&self.gpu)
    }

    /// Writes dL/d(outputs) `[B, T, 12]`, the seed of the backward.
    pub fn write_grad_outputs(&self, grad: &[f32]) -> Result<()> {
        self.exec
            .grad(self.graph.outputs)
            .context("network built without backward")?
            .write(&self.gpu, grad)
    }

    pub fn backward(&self) -> Result<()> {
        self.gpu.run(self.exec.backward_dispatches())
    }

    /// Binds an optimizer to the parameters and their gradients (state at zero).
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
            .map(|(_, t)| self.exec.grad(*t).context("network built without backward"))
            .collect::<Result<_>>()?;
        let param_views: Vec<_> = params.iter().map(|t| t.view()).collect();
        let grad_views: Vec<_> = grads.iter().map(|t| t.view()).collect();
        let opt = Optimizer::new(&self.gpu, settings, &param_views, &grad_views)?;
        // The running statistics follow every applied step, after the
        // update, from the batch statistics of that step's forward.
        let mut running_updates = Vec::new();
        for ((running, shape), stats) in self.running.iter().zip(&self.graph.bn_stats) {
            running_updates.push(
                batch_norm::running_update(
                    &self.gpu,
                    shape,
                    &self.exec.value(*stats).buffer,
                    &running.buffer,
                )
                .context("batch norm in training")?,
            );
        }
        self.update_list = self
            .exec
            .backward_dispatches()
            .iter()
            .chain(opt.step_dispatches())
            .chain(&running_updates)
            .cloned()
            .collect();
        self.train_list = self
            .exec
            .forward_dispatches()
            .iter()
            .chain(&self.update_list)
            .cloned()
            .collect();
        self.optimizer = Some(opt);
        Ok(())
    }

    /// Backward, optimizer update and running statistics, as one submit runs
    /// them (None before `attach_optimizer`).
    pub fn update_dispatches(&self) -> Option<&[Dispatch]> {
        self.optimizer.as_ref().map(|_| self.update_list.as_slice())
    }

    pub fn optimizer(&self) -> Option<&Optimizer> {
        self.optimizer.as_ref()
    }

    /// Backward and optimizer update in one submit (after `forward` and
    /// `write_grad_outputs`).
    pub fn backward_and_update(&self) -> Result<()> {
        self.optimizer.as_ref().context("no optimizer attached")?;
        self.gpu.run(&self.update_list)?;
        self.count_batch();
        Ok(())
    }

    fn count_batch(&self) {
        if !self.running.is_empty() {
            self.batches_tracked.set(self.batches_tracked.get() + 1);
        }
    }

    /// Ground-truth relative poses `[B, T, 4, 4]` for the loss.
    pub fn write_targets(&self, gt_rel: &[f32]) -> Result<()> {
        let l = self
            .graph
            .loss
            .as_ref()
            .context("network built without a loss")?;
        self.exec
            .value(l.gt_rel)
            .write(&self.gpu, gt_rel)
            .context("gt_rel")
    }

    /// The loss of the last forward and its stats `[l_inc, l_comp, nonpd, failed]`.
    pub fn loss(&self) -> Result<(f32, Vec<f32>)> {
        let l = self
            .graph
            .loss
            .as_ref()
            .context("network built without a loss")?;
        Ok((
            self.exec.value(l.loss).download(&self.gpu)?[0],
            self.exec.value(l.stats).download(&self.gpu)?,
        ))
    }

    /// One training step in one submit: forward, loss, backward, optimizer update.
    pub fn train_step(&self) -> Result<()> {
        self.optimizer.as_ref().context("no optimizer attached")?;
        if self.graph.loss.is_none() {
            bail!("train_step needs a network built with a loss");
        }
        self.gpu.run(&self.train_list)?;
        self.count_batch();
        Ok(())
    }

    /// Parameters and optimizer state as a checkpoint.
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

    /// Loads a checkpoint's parameters and, if an optimizer is attached, its state.
    pub fn load_checkpoint(&self, ck: &Checkpoint) -> Result<()> {
        self.set_parameters(&ck.params)?;
        if let (Some(opt), Some(state)) = (&self.optimizer, &ck.optimizer) {
            opt.load_state(&self.gpu, state)?;
        }
        Ok(())
    }
}
