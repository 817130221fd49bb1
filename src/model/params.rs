//! The network's parameters: names and shapes in PyTorch layout (so that
//! `nn.Conv2d`, `nn.LSTM` and `nn.Linear` load them directly), and their
//! seeded initialisation the way PyTorch initialises those modules.

use super::config::{NetworkConfig, CONV_LAYERS, OUTPUT_WIDTH};
use anyhow::{bail, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub use uvo_engine::HostTensor;

/// How a parameter is initialised.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ParamInit {
    /// Uniform in `[-bound, bound]`.
    Uniform(f32),
    /// Every value the same (batch-norm scale 1 and shift 0).
    Constant(f32),
}

#[derive(Clone, Debug, PartialEq)]
pub struct ParamSpec {
    pub name: String,
    pub shape: Vec<usize>,
    pub init: ParamInit,
}

fn uniform(name: String, shape: Vec<usize>, fan_in: usize) -> ParamSpec {
    ParamSpec {
        name,
        shape,
        init: ParamInit::Uniform(1.0 / (fan_in as f32).sqrt()),
    }
}

/// Every parameter of the network, in a fixed order (encoder, LSTM, head).
///
/// PyTorch's defaults: `Conv2d`/`Linear` weights use kaiming-uniform with
/// `a = sqrt(5)`, whose bound works out to `1/sqrt(fan_in)`, and their biases
/// `U(-1/sqrt(fan_in), 1/sqrt(fan_in))`; every LSTM tensor is
/// `U(-1/sqrt(H), 1/sqrt(H))`. With `batch_norm` a conv has no bias and is
/// followed by `encoder.<layer>.bn.weight` (1) and `.bn.bias` (0), as
/// `BatchNorm2d` starts.
pub fn param_specs(cfg: &NetworkConfig) -> Vec<ParamSpec> {
    let mut specs = Vec::new();
    let ins = cfg.conv_input_channels();
    for (i, &(layer, k, _)) in CONV_LAYERS.iter().enumerate() {
        let (cin, cout) = (ins[i], cfg.conv_widths[i]);
        specs.push(uniform(
            format!("encoder.{layer}.weight"),
            vec![cout, cin, k, k],
            cin * k * k,
        ));
        if cfg.batch_norm {
            specs.push(ParamSpec {
                name: format!("encoder.{layer}.bn.weight"),
                shape: vec![cout],
                init: ParamInit::Constant(1.0),
            });
            specs.push(ParamSpec {
                name: format!("encoder.{layer}.bn.bias"),
                shape: vec![cout],
                init: ParamInit::Constant(0.0),
            });
        } else {
            specs.push(uniform(
                format!("encoder.{layer}.bias"),
                vec![cout],
                cin * k * k,
            ));
        }
    }
    let h = cfg.lstm_hidden;
    for l in 0..cfg.lstm_layers {
        let input = if l == 0 { cfg.feature_width() } else { h };
        specs.push(uniform(
            format!("lstm.weight_ih_l{l}"),
            vec![4 * h, input],
            h,
        ));
        specs.push(uniform(format!("lstm.weight_hh_l{l}"), vec![4 * h, h], h));
        specs.push(uniform(format!("lstm.bias_ih_l{l}"), vec![4 * h], h));
        specs.push(uniform(format!("lstm.bias_hh_l{l}"), vec![4 * h], h));
    }
    specs.push(uniform("head.fc1.weight".into(), vec![cfg.fc_width, h], h));
    specs.push(uniform("head.fc1.bias".into(), vec![cfg.fc_width], h));
    specs.push(uniform(
        "head.fc2.weight".into(),
        vec![OUTPUT_WIDTH, cfg.fc_width],
        cfg.fc_width,
    ));
    specs.push(uniform(
        "head.fc2.bias".into(),
        vec![OUTPUT_WIDTH],
        cfg.fc_width,
    ));
    specs
}

pub const TARGET_MEAN: &str = "head.target_mean";
pub const TARGET_STD: &str = "head.target_std";
/// The smallest target spread kept (an axis that never moves would divide by zero).
pub const TARGET_STD_FLOOR: f64 = 1e-6;

/// A tensor of the network that is not trained: no gradient, no optimizer
/// state, not counted by the gradient clip. `init` fills it.
#[derive(Clone, Debug, PartialEq)]
pub struct BufferSpec {
    pub name: String,
    pub shape: Vec<usize>,
    pub init: f32,
}

/// The network's buffers, in a fixed order: per batch-normalised layer
/// `encoder.<layer>.bn.running_mean` (0) and `.bn.running_var` (1), then
/// with standardised targets `head.target_mean` (0) and `head.target_std`
/// (1) `[6]`, spec order (translation, rotation). The I64 counters
/// `encoder.<layer>.bn.num_batches_tracked` are [`Parameters::batches_tracked`].
pub fn buffer_specs(cfg: &NetworkConfig) -> Vec<BufferSpec> {
    let mut specs = Vec::new();
    if cfg.batch_norm {
        for (i, &(layer, _, _)) in CONV_LAYERS.iter().enumerate() {
            let c = cfg.conv_widths[i];
            specs.push(BufferSpec {
                name: format!("encoder.{layer}.bn.running_mean"),
                shape: vec![c],
                init: 0.0,
            });
            specs.push(BufferSpec {
                name: format!("encoder.{layer}.bn.running_var"),
                shape: vec![c],
                init: 1.0,
            });
        }
    }
    if cfg.standardised_targets {
        specs.push(BufferSpec {
            name: TARGET_MEAN.into(),
            shape: vec![6],
            init: 0.0,
        });
        specs.push(BufferSpec {
            name: TARGET_STD.into(),
            shape: vec![6],
            init: 1.0,
        });
    }
    specs
}

/// Checkpoint names of the batch-norm step counters (one per layer).
pub fn batches_tracked_names(cfg: &NetworkConfig) -> Vec<String> {
    if !cfg.batch_norm {
        return Vec::new();
    }
    CONV_LAYERS
        .iter()
        .map(|(layer, _, _)| format!("encoder.{layer}.bn.num_batches_tracked"))
        .collect()
}

/// The network's parameters with the config they belong to.
#[derive(Clone, Debug, PartialEq)]
pub struct Parameters {
    pub config: NetworkConfig,
    /// Same order as [`param_specs`].
    pub names: Vec<String>,
    pub tensors: Vec<HostTensor>,
    /// Not trained (running statistics, target statistics); same order as
    /// [`buffer_specs`]. Empty unless the config enables batch norm or
    /// standardised targets.
    pub buffer_names: Vec<String>,
    pub buffers: Vec<HostTensor>,
    /// Training steps the batch-norm running statistics have seen (PyTorch's
    /// `num_batches_tracked`, equal for every layer: each step updates all).
    pub batches_tracked: u64,
}

impl Parameters {
    /// Seeded PyTorch-style initialisation (same seed, same numbers).
    pub fn init(cfg: &NetworkConfig, seed: u64) -> Result<Self> {
        cfg.validate()?;
        Ok(Self::from_specs(
            cfg,
            &param_specs(cfg),
            &buffer_specs(cfg),
            &mut ChaCha8Rng::seed_from_u64(seed),
        ))
    }

    /// The tensors of `specs` drawn in order from `rng` (constants draw
    /// nothing, so the other tensors keep their numbers) and the buffers at
    /// their initial values.
    pub fn from_specs(
        cfg: &NetworkConfig,
        specs: &[ParamSpec],
        buffers: &[BufferSpec],
        rng: &mut ChaCha8Rng,
    ) -> Self {
        let tensors = specs
            .iter()
            .map(|s| {
                let n = s.shape.iter().product();
                let data = match s.init {
                    ParamInit::Uniform(bound) => {
                        (0..n).map(|_| rng.random_range(-bound..=bound)).collect()
                    }
                    ParamInit::Constant(v) => vec![v; n],
                };
                HostTensor::new(s.shape.clone(), data)
            })
            .collect();
        Self {
            config: cfg.clone(),
            names: specs.iter().map(|s| s.name.clone()).collect(),
            tensors,
            buffer_names: buffers.iter().map(|b| b.name.clone()).collect(),
            buffers: buffers
                .iter()
                .map(|b| HostTensor::new(b.shape.clone(), vec![b.init; b.shape.iter().product()]))
                .collect(),
            batches_tracked: 0,
        }
    }

    pub fn zeros_like(&self) -> Self {
        Self {
            config: self.config.clone(),
            names: self.names.clone(),
            tensors: self
                .tensors
                .iter()
                .map(|t| HostTensor::zeros(t.shape.clone()))
                .collect(),
            buffer_names: self.buffer_names.clone(),
            buffers: self
                .buffers
                .iter()
                .map(|t| HostTensor::zeros(t.shape.clone()))
                .collect(),
            batches_tracked: 0,
        }
    }

    /// The buffer `name` (running or target statistics).
    pub fn buffer(&self, name: &str) -> Option<&HostTensor> {
        self.buffer_names
            .iter()
            .position(|n| n == name)
            .map(|i| &self.buffers[i])
    }

    /// Replaces the buffer `name`, refusing a shape that differs.
    pub fn set_buffer(&mut self, name: &str, tensor: HostTensor) -> Result<()> {
        let Some(i) = self.buffer_names.iter().position(|n| n == name) else {
            bail!("unknown buffer {name:?}")
        };
        if self.buffers[i].shape != tensor.shape {
            bail!(
                "buffer {name}: shape {:?} does not match the network's {:?}",
                tensor.shape,
                self.buffers[i].shape
            );
        }
        self.buffers[i] = tensor;
        Ok(())
    }

    /// Checks the buffers' values: running variances finite and >= 0,
    /// target spreads finite and > 0. Errors name the buffer.
    pub fn validate_buffers(&self) -> Result<()> {
        for (name, t) in self.buffer_names.iter().zip(&self.buffers) {
            if let Some(i) = t.data.iter().position(|v| !v.is_finite()) {
                bail!("buffer {name}[{i}] is not finite ({})", t.data[i]);
            }
            let positive = name == TARGET_STD;
            if name.ends_with(".running_var") || positive {
                if let Some(i) = t
                    .data
                    .iter()
                    .position(|&v| v < 0.0 || (positive && v <= 0.0))
                {
                    bail!(
                        "buffer {name}[{i}] = {} must be {}",
                        t.data[i],
                        if positive { "positive" } else { "non-negative" }
                    );
                }
            }
        }
        Ok(())
    }

    /// The same function as the network of `self` in inference mode, as a
    /// plain network ([`NetworkConfig::folded`]): each batch norm's running
    /// statistics folded into its conv (`w' = w g / sqrt(var + eps)`,
    /// `b' = beta - mean g / sqrt(var + eps)`) and the target statistics into
    /// fc2 (rows of xi scaled by std and shifted by mean, the log-variance
    /// biases shifted by `2 ln std`). Computed in f64, rounded once.
    pub fn folded(&self) -> Result<Parameters> {
        let cfg = &self.config;
        if !cfg.batch_norm && !cfg.standardised_targets {
            return Ok(self.clone());
        }
        self.validate_buffers()?;
        let plain_cfg = cfg.folded();
        let mut out = Parameters::init(&plain_cfg, 0)?;
        let f64s = |t: &HostTensor| t.data.iter().map(|&v| v as f64).collect::<Vec<f64>>();
        let need = |name: &str| {
            self.get(name)
                .ok_or_else(|| anyhow::anyhow!("parameter {name} missing"))
        };
        let need_buf = |name: &str| {
            self.buffer(name)
                .ok_or_else(|| anyhow::anyhow!("buffer {name} missing"))
        };
        for name in out.names.clone() {
            if let Some(t) = self.get(&name) {
                out.set(&name, t.clone())?;
            }
        }
        if cfg.batch_norm {
            for (layer, _, _) in CONV_LAYERS {
                let w = need(&format!("encoder.{layer}.weight"))?;
                let (wf, bf) = crate::ops::batch_norm::fold_into_conv(
                    &f64s(w),
                    &f64s(need(&format!("encoder.{layer}.bn.weight"))?),
                    &f64s(need(&format!("encoder.{layer}.bn.bias"))?),
                    &f64s(need_buf(&format!("encoder.{layer}.bn.running_mean"))?),
                    &f64s(need_buf(&format!("encoder.{layer}.bn.running_var"))?),
                );
                out.set(
                    &format!("encoder.{layer}.weight"),
                    HostTensor::new(w.shape.clone(), wf.iter().map(|&v| v as f32).collect()),
                )?;
                out.set(
                    &format!("encoder.{layer}.bias"),
                    HostTensor::new(vec![bf.len()], bf.iter().map(|&v| v as f32).collect()),
                )?;
            }
        }
        if cfg.standardised_targets {
            let (mean, std) = (f64s(need_buf(TARGET_MEAN)?), f64s(need_buf(TARGET_STD)?));
            let w = need("head.fc2.weight")?;
            let b = f64s(need("head.fc2.bias")?);
            let cols = cfg.fc_width;
            let mut wf = w.data.clone();
            let mut bf = vec![0f32; OUTPUT_WIDTH];
            for j in 0..OUTPUT_WIDTH {
                if j < 6 {
                    for k in 0..cols {
                        wf[j * cols + k] = (std[j] * w.data[j * cols + k] as f64) as f32;
                    }
                    bf[j] = (mean[j] + std[j] * b[j]) as f32;
                } else {
                    bf[j] = (b[j] + 2.0 * std[j - 6].ln()) as f32;
                }
            }
            out.set("head.fc2.weight", HostTensor::new(w.shape.clone(), wf))?;
            out.set("head.fc2.bias", HostTensor::new(vec![OUTPUT_WIDTH], bf))?;
        }
        Ok(out)
    }

    pub fn get(&self, name: &str) -> Option<&HostTensor> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| &self.tensors[i])
    }

    pub fn get_mut(&mut self, name: &str) -> Option<&mut HostTensor> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(move |i| &mut self.tensors[i])
    }

    pub fn count(&self) -> usize {
        self.tensors.iter().map(|t| t.len()).sum()
    }

    /// Replaces the tensor `name`, refusing a shape that differs.
    pub fn set(&mut self, name: &str, tensor: HostTensor) -> Result<()> {
        let Some(slot) = self.get_mut(name) else {
            bail!("unknown parameter {name:?}")
        };
        if slot.shape != tensor.shape {
            bail!(
                "parameter {name}: shape {:?} does not match the network's {:?}",
                tensor.shape,
                slot.shape
            );
        }
        *slot = tensor;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn init_is_seeded_and_within_pytorch_bounds() {
        let cfg = NetworkConfig::micro();
        let a = Parameters::init(&cfg, 7).unwrap();
        assert_eq!(a, Parameters::init(&cfg, 7).unwrap());
        assert_ne!(a, Parameters::init(&cfg, 8).unwrap());
        for (s, t) in param_specs(&cfg).iter().zip(&a.tensors) {
            let ParamInit::Uniform(bound) = s.init else {
                panic!("{}: the plain network has no constant init", s.name)
            };
            let max = t.data.iter().fold(0f32, |m, v| m.max(v.abs()));
            assert!(max <= bound, "{}", s.name);
            // A uniform sample of this size reaches beyond half its bound.
            if t.len() > 20 {
                assert!(max > 0.5 * bound, "{}", s.name);
            }
        }
        assert!(a.buffers.is_empty() && a.buffer_names.is_empty());
        let w = a.get("encoder.conv1.weight").unwrap();
        assert_eq!(w.shape, vec![5, 6, 7, 7]);
        assert_eq!(a.get("lstm.weight_ih_l0").unwrap().shape, vec![52, 11]);
        assert_eq!(a.get("lstm.weight_hh_l1").unwrap().shape, vec![52, 13]);
        assert_eq!(a.get("head.fc2.weight").unwrap().shape, vec![12, 9]);
    }

    #[test]
    fn recipe_options_add_bn_parameters_and_buffers_and_keep_the_other_numbers() {
        let plain = Parameters::init(&NetworkConfig::micro(), 7).unwrap();
        let cfg = NetworkConfig {
            batch_norm: true,
            standardised_targets: true,
            ..NetworkConfig::micro()
        };
        let p = Parameters::init(&cfg, 7).unwrap();
        assert!(p.get("encoder.conv1.bias").is_none());
        assert_eq!(p.get("encoder.conv2.bn.weight").unwrap().data, vec![1.0; 6]);
        assert_eq!(p.get("encoder.conv2.bn.bias").unwrap().data, vec![0.0; 6]);
        assert_eq!(
            p.buffer("encoder.conv6.bn.running_var").unwrap().data,
            vec![1.0; 11]
        );
        assert_eq!(
            p.buffer("encoder.conv6.bn.running_mean").unwrap().data,
            vec![0.0; 11]
        );
        assert_eq!(p.buffer(TARGET_MEAN).unwrap().data, vec![0.0; 6]);
        assert_eq!(p.buffer(TARGET_STD).unwrap().data, vec![1.0; 6]);
        assert_eq!(p.buffer_names.len(), 2 * 9 + 2);
        // The conv weights draw the same numbers as without the options.
        assert_eq!(
            p.get("encoder.conv1.weight"),
            plain.get("encoder.conv1.weight")
        );
        // Identity statistics fold to the same LSTM/head and a plain config.
        let f = p.folded().unwrap();
        assert_eq!(f.config, NetworkConfig::micro());
        assert_eq!(f.get("head.fc2.weight"), p.get("head.fc2.weight"));
        assert_eq!(f.get("encoder.conv1.bias").unwrap().data, vec![0.0; 5]);
        let mut bad = p.clone();
        bad.set_buffer(
            TARGET_STD,
            HostTensor::new(vec![6], vec![1.0, 1.0, 0.0, 1.0, 1.0, 1.0]),
        )
        .unwrap();
        assert!(format!("{:#}", bad.folded().unwrap_err()).contains(TARGET_STD));
    }
}
