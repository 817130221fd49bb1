//! The UVO network assembled on the graph (spec "Network"): frame pairs ->
//! nine convolutions with LeakyReLU(0.1) -> global average pooling per step
//! -> an LSTM of `lstm_layers` layers -> fc1 -> LeakyReLU -> fc2, 12 numbers
//! per step. Dropout (when the config enables it) acts on the input of each
//! LSTM layer and of fc1.
//!
//! [`Network`] compiles the tape into one [`graph::Plan`](crate::graph::Plan)
//! (buffers shared by liveness): write images, run the forward, read the
//! `[B, T, 12]` outputs; with a loss, one submit runs forward, loss,
//! backward and the optimizer's update and reads back the loss, its parts
//! and the optimizer's scalars; without one, the backward starts from a
//! gradient of the outputs written from outside. The LSTM state starts at
//! zero unless written or carried from step to step.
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
use super::compiled::{CompiledModel, SHAPE_HINT};
use super::config::{NetworkConfig, OUTPUT_WIDTH};
use super::encoder::build_encoder_with_stats;
use super::layers::{Destandardise, FramePairs, Reshape};
use super::params::{buffer_specs, param_specs, HostTensor, Parameters, TARGET_MEAN, TARGET_STD};
use crate::gpu::Gpu;
use crate::graph::{Graph, MemoryReport, Part, Plan, PlanOptions, TensorId};
use crate::ops::dropout::Dropout;
use crate::ops::lstm::Lstm;
use crate::ops::optim::{
    Optimizer, OptimizerSettings, SCALAR_GRAD_NORM, SCALAR_LR, SCALAR_SKIPPED,
};
use crate::ops::uvo_loss::{LossConfig, UvoLoss};
use anyhow::{bail, Context, Result};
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
            let outs = g.apply(
                Lstm::default(),
                &[seq, names[0], names[1], names[2], names[3], hi, ci],
            )?;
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
    /// With `backward`: the optimizer's update of every parameter after it
    /// (and the batch-norm running statistics after that), in the same submit.
    pub optimizer: Option<OptimizerSettings>,
    /// Copy the final LSTM state into the initial one after every forward,
    /// on the GPU (streaming inference).
    pub carry_state: bool,
}

/// What one training step gives back (one readback).
#[derive(Clone, Debug)]
pub struct TrainStep {
    pub loss: f32,
    pub l_inc: f32,
    pub l_comp: f32,
    /// Windows whose composed covariance was not positive definite, and
    /// those that failed outright.
    pub nonpd: u32,
    pub failed: u32,
    /// Learning rate and gradient norm (before clipping) of the step.
    pub lr: f32,
    pub grad_norm: f32,
    /// The gradient was not finite: the optimizer left every parameter,
    /// moment and running statistic as it was.
    pub skipped: bool,
}

/// One batch's statistics of a batch-normalised layer, per channel.
#[derive(Clone, Debug, PartialEq)]
pub struct BatchStatistics {
    pub mean: Vec<f64>,
    /// Unbiased (over N * H * W - 1), as PyTorch's running variance takes it.
    pub variance: Vec<f64>,
}

/// The network on the GPU for a fixed batch and sequence length.
pub struct Network {
    /// The config the network was asked for (that of the checkpoints it loads).
    pub config: NetworkConfig,
    /// The config recorded: `config`, or its folded form for inference.
    graph_config: NetworkConfig,
    pub batch: usize,
    pub steps: usize,
    pub graph: NetworkGraph,
    model: CompiledModel,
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
        super::config_bounds::check_adapter(config, gpu.max_buffer_bytes())?;
        if options.optimizer.is_some() && !options.backward {
            bail!("an optimizer needs a network with a backward");
        }
        let graph_config = if options.backward {
            config.clone()
        } else {
            config.folded()
        };
        let graph = NetworkGraph::build(&graph_config, batch, steps, options.dropout, options.loss)
            .with_context(|| {
                format!("the network for a batch of {batch} x {steps} steps ({SHAPE_HINT})")
            })?;
        let mut plan = match (options.backward, &graph.loss) {
            (false, _) => PlanOptions::inference(),
            (true, Some(l)) => PlanOptions::gradients(l.loss),
            (true, None) => PlanOptions::seeded(graph.outputs),
        };
        plan = plan.keep(&[graph.outputs]);
        plan = plan.keep(&graph.h_last).keep(&graph.c_last);
        if let Some(l) = &graph.loss {
            plan = plan.keep(&[l.stats]);
        }
        if options.carry_state {
            for l in 0..graph.h0.len() {
                plan = plan
                    .carry(graph.h_last[l], graph.h0[l])
                    .carry(graph.c_last[l], graph.c0[l]);
            }
        }
        let model = CompiledModel::compile(
            gpu,
            &graph.graph,
            graph.params.clone(),
            &graph.bn_stats,
            plan,
            options.optimizer,
        )?;
        Ok(Self {
            config: config.clone(),
            graph_config,
            batch,
            steps,
            graph,
            model,
        })
    }

    /// The training network: one plan of forward, `loss`, backward, the
    /// optimizer's update and the running statistics in one submit (dropout
    /// where the config has it). `uvo train`, `uvo bench` and the profile
    /// all build it here, so that they time and train the same plan.
    pub fn training(
        gpu: &Arc<Gpu>,
        config: &NetworkConfig,
        batch: usize,
        steps: usize,
        loss: LossConfig,
        optimizer: OptimizerSettings,
    ) -> Result<Self> {
        Self::new(
            gpu,
            config,
            batch,
            steps,
            NetworkOptions {
                backward: true,
                dropout: config.dropout > 0.0,
                loss: Some(loss),
                optimizer: Some(optimizer),
                carry_state: false,
            },
        )
    }

    /// Whether this network runs the folded inference form of its config.
    pub fn is_folded(&self) -> bool {
        self.graph_config != self.config
    }

    fn plan(&self) -> &Plan {
        &self.model.plan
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
        self.model.write_params(&params.tensors)?;
        let layers = params
            .buffer_names
            .iter()
            .filter(|n| n.ends_with(".running_mean"))
            .count();
        if layers != self.model.running_layers() {
            bail!(
                "parameters hold running statistics of {layers} layers, the network has {}",
                self.model.running_layers()
            );
        }
        // Buffers come in buffer_specs order: mean then variance per layer, then the target statistics.
        self.model
            .write_running(&params.buffer_names, &params.buffers)?;
        if let Some((mean, std)) = self.graph.target_stats {
            for (t, name) in [(mean, TARGET_MEAN), (std, TARGET_STD)] {
                let host = params
                    .buffer(name)
                    .with_context(|| format!("parameters lack buffer {name}"))?;
                self.plan()
                    .write(t, &host.data)
                    .with_context(|| format!("buffer {name}"))?;
            }
        }
        self.model.set_batches_tracked(params.batches_tracked);
        Ok(())
    }

    /// Parameters and buffers as on the GPU now (an inference network's are
    /// the folded ones, of [`NetworkConfig::folded`]).
    pub fn parameters(&self) -> Result<Parameters> {
        let specs = buffer_specs(&self.graph_config);
        let mut buffers = self.model.read_running()?;
        if let Some((mean, std)) = self.graph.target_stats {
            for t in [mean, std] {
                buffers.push(HostTensor::new(vec![6], self.plan().read(t)?));
            }
        }
        let batches_tracked = if self.graph_config.batch_norm {
            self.model.batches_tracked()
        } else {
            0
        };
        Ok(Parameters {
            config: self.graph_config.clone(),
            names: self.model.param_names(),
            tensors: self.model.read_params()?,
            buffer_names: specs.into_iter().map(|s| s.name).collect(),
            buffers,
            batches_tracked,
        })
    }

    /// Gradients of the last backward, one per parameter, under the
    /// parameter names (no buffers: they get none).
    pub fn gradients(&self) -> Result<Parameters> {
        Ok(Parameters {
            config: self.graph_config.clone(),
            names: self.model.param_names(),
            tensors: self.model.gradients()?,
            buffer_names: vec![],
            buffers: vec![],
            batches_tracked: 0,
        })
    }

    pub fn write_images(&self, images: &[f32]) -> Result<()> {
        self.plan()
            .write(self.graph.images, images)
            .context("images")
    }

    /// Sets the seed of the dropout masks (a new one per step or MC sample).
    pub fn set_dropout_seed(&self, seed: u32) -> Result<()> {
        match self.graph.dropout_seed {
            Some(t) => self.plan().write(t, &[(seed % (1 << 24)) as f32]),
            None => Ok(()),
        }
    }

    /// Initial LSTM state per layer (zeros unless written or carried).
    pub fn write_initial_state(&self, layer: usize, h: &[f32], c: &[f32]) -> Result<()> {
        self.plan().write(self.graph.h0[layer], h)?;
        self.plan().write(self.graph.c0[layer], c)
    }

    pub fn final_state(&self, layer: usize) -> Result<(Vec<f32>, Vec<f32>)> {
        Ok((
            self.plan().read(self.graph.h_last[layer])?,
            self.plan().read(self.graph.c_last[layer])?,
        ))
    }

    /// Runs the forward (of a network with a backward, only the forward:
    /// no gradient, no update).
    pub fn forward(&self) -> Result<()> {
        self.model.forward()
    }

    /// Runs the forward and reads back `tensors` (kept ones: the outputs,
    /// the final LSTM states, the loss and its stats) in one readback.
    pub fn forward_and_read(&self, tensors: &[TensorId]) -> Result<Vec<Vec<f32>>> {
        Ok(self.model.run(Part::Forward, tensors)?.tensors)
    }

    /// Runs the forward of a training network on the images written and
    /// gives, per batch-normalised layer, the batch's mean and unbiased
    /// variance: what an optimizer step folds into the running statistics.
    pub fn forward_batch_statistics(&self) -> Result<Vec<BatchStatistics>> {
        if !self.model.has_backward() || self.graph.bn_stats.is_empty() {
            bail!("batch statistics need a training network with batch norm");
        }
        let stats = self.forward_and_read(&self.graph.bn_stats)?;
        stats
            .into_iter()
            .zip(self.model.batch_statistics_counts())
            .map(|(s, n)| {
                if n < 2 || s.len() % 2 != 0 {
                    bail!("batch statistics over {n} values ({} numbers)", s.len());
                }
                let (mean, var) = s.split_at(s.len() / 2);
                let unbias = n as f64 / (n - 1) as f64;
                Ok(BatchStatistics {
                    mean: mean.iter().map(|&m| m as f64).collect(),
                    variance: var.iter().map(|&v| v as f64 * unbias).collect(),
                })
            })
            .collect()
    }

    /// Runs the forward and copies the outputs `[B, T, 12]` into `out`,
    /// allocating nothing (streaming inference).
    pub fn forward_into(&self, out: &mut [f32]) -> Result<()> {
        self.plan()
            .submit_part(Part::Forward, &[], &[self.graph.outputs])?
            .wait_into(&mut [out])
    }

    /// The outputs `[B, T, 12]` of the last forward.
    pub fn outputs(&self) -> Result<Vec<f32>> {
        self.plan().read(self.graph.outputs)
    }

    /// Writes dL/d(outputs) `[B, T, 12]`, the seed of the backward of a
    /// network without a loss.
    pub fn write_grad_outputs(&self, grad: &[f32]) -> Result<()> {
        if !self.model.has_backward() || self.graph.loss.is_some() {
            bail!("only a network with a backward and no loss takes the gradient of its outputs");
        }
        self.plan().write_gradient(self.graph.outputs, grad)
    }

    /// After [`Network::forward`]: the backward and, with an optimizer, its
    /// update (and the running statistics), in one submit.
    pub fn backward(&self) -> Result<()> {
        self.model.backward()
    }

    pub fn optimizer(&self) -> Option<&Optimizer> {
        self.model.optimizer()
    }

    /// Ground-truth relative poses `[B, T, 4, 4]` for the loss.
    pub fn write_targets(&self, gt_rel: &[f32]) -> Result<()> {
        let l = self
            .graph
            .loss
            .as_ref()
            .context("network built without a loss")?;
        self.plan().write(l.gt_rel, gt_rel).context("gt_rel")
    }

    /// The loss of the last forward and its stats `[l_inc, l_comp, nonpd, failed]`.
    pub fn loss(&self) -> Result<(f32, Vec<f32>)> {
        let l = self
            .graph
            .loss
            .as_ref()
            .context("network built without a loss")?;
        let mut r = self.model.run(Part::ReadBack, &[l.loss, l.stats])?.tensors;
        let stats = r.pop().context("loss stats read back")?;
        Ok((r[0][0], stats))
    }

    /// One training step in one submit: forward, loss, backward, optimizer
    /// update, running statistics; then one readback of the loss, its parts
    /// and the optimizer's scalars.
    pub fn train_step(&self) -> Result<TrainStep> {
        let l = self
            .graph
            .loss
            .as_ref()
            .context("train_step needs a network built with a loss")?;
        if self.optimizer().is_none() {
            bail!("train_step needs a network built with an optimizer");
        }
        let r = self.model.run(Part::Whole, &[l.loss, l.stats])?;
        let (loss, stats, sc) = (r.tensors[0][0], &r.tensors[1], &r.optimizer);
        Ok(TrainStep {
            loss,
            l_inc: stats[0],
            l_comp: stats[1],
            nonpd: stats[2] as u32,
            failed: stats[3] as u32,
            lr: sc[SCALAR_LR],
            grad_norm: sc[SCALAR_GRAD_NORM],
            skipped: sc[SCALAR_SKIPPED] != 0.0,
        })
    }

    /// Parameters and optimizer state as a checkpoint.
    pub fn checkpoint(&self) -> Result<Checkpoint> {
        self.model.checkpoint(self.parameters()?)
    }

    /// Loads a checkpoint's parameters and, if the network has an optimizer, its state.
    pub fn load_checkpoint(&self, ck: &Checkpoint) -> Result<()> {
        self.set_parameters(&ck.params)?;
        self.model.load_checkpoint_state(ck)
    }

    /// The compiled step (its dispatches, their origins, memory).
    pub fn compiled(&self) -> &CompiledModel {
        &self.model
    }

    /// Device bytes of the compiled step.
    pub fn memory(&self) -> MemoryReport {
        self.model.memory()
    }
}
