//! The network's parameters: names and shapes in PyTorch layout (so that
//! `nn.Conv2d`, `nn.LSTM` and `nn.Linear` load them directly), and their
//! seeded initialisation the way PyTorch initialises those modules.

use super::config::{NetworkConfig, CONV_LAYERS, OUTPUT_WIDTH};
use anyhow::{bail, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A shaped f32 array on the host.
#[derive(Clone, Debug, PartialEq)]
pub struct HostTensor {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

impl HostTensor {
    pub fn new(shape: Vec<usize>, data: Vec<f32>) -> Self {
        assert_eq!(shape.iter().product::<usize>(), data.len(), "shape {shape:?} vs {} values", data.len());
        Self { shape, data }
    }

    pub fn zeros(shape: Vec<usize>) -> Self {
        let n = shape.iter().product();
        Self { shape, data: vec![0.0; n] }
    }

    pub fn len(&self) -> usize {
        self.data.len()
    }

    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
}

/// How a parameter is initialised: uniform in `[-bound, bound]`.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamSpec {
    pub name: String,
    pub shape: Vec<usize>,
    pub init_bound: f32,
}

/// Every parameter of the network, in a fixed order (encoder, LSTM, head).
///
/// PyTorch's defaults: `Conv2d`/`Linear` weights use kaiming-uniform with
/// `a = sqrt(5)`, whose bound works out to `1/sqrt(fan_in)`, and their biases
/// `U(-1/sqrt(fan_in), 1/sqrt(fan_in))`; every LSTM tensor is
/// `U(-1/sqrt(H), 1/sqrt(H))`.
pub fn param_specs(cfg: &NetworkConfig) -> Vec<ParamSpec> {
    let mut specs = Vec::new();
    let mut push = |name: String, shape: Vec<usize>, fan_in: usize| {
        specs.push(ParamSpec { name, shape, init_bound: 1.0 / (fan_in as f32).sqrt() });
    };
    let ins = cfg.conv_input_channels();
    for (i, &(layer, k, _)) in CONV_LAYERS.iter().enumerate() {
        let (cin, cout) = (ins[i], cfg.conv_widths[i]);
        push(format!("encoder.{layer}.weight"), vec![cout, cin, k, k], cin * k * k);
        push(format!("encoder.{layer}.bias"), vec![cout], cin * k * k);
    }
    let h = cfg.lstm_hidden;
    for l in 0..cfg.lstm_layers {
        let input = if l == 0 { cfg.feature_width() } else { h };
        push(format!("lstm.weight_ih_l{l}"), vec![4 * h, input], h);
        push(format!("lstm.weight_hh_l{l}"), vec![4 * h, h], h);
        push(format!("lstm.bias_ih_l{l}"), vec![4 * h], h);
        push(format!("lstm.bias_hh_l{l}"), vec![4 * h], h);
    }
    push("head.fc1.weight".into(), vec![cfg.fc_width, h], h);
    push("head.fc1.bias".into(), vec![cfg.fc_width], h);
    push("head.fc2.weight".into(), vec![OUTPUT_WIDTH, cfg.fc_width], cfg.fc_width);
    push("head.fc2.bias".into(), vec![OUTPUT_WIDTH], cfg.fc_width);
    specs
}

/// The network's parameters with the config they belong to.
#[derive(Clone, Debug, PartialEq)]
pub struct Parameters {
    pub config: NetworkConfig,
    /// Same order as [`param_specs`].
    pub names: Vec<String>,
    pub tensors: Vec<HostTensor>,
}

impl Parameters {
    /// Seeded PyTorch-style initialisation (same seed, same numbers).
    pub fn init(cfg: &NetworkConfig, seed: u64) -> Result<Self> {
        cfg.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let specs = param_specs(cfg);
        let tensors = specs
            .iter()
            .map(|s| {
                let n = s.shape.iter().product();
                let data = (0..n).map(|_| rng.random_range(-s.init_bound..=s.init_bound)).collect();
                HostTensor::new(s.shape.clone(), data)
            })
            .collect();
        Ok(Self { config: cfg.clone(), names: specs.into_iter().map(|s| s.name).collect(), tensors })
    }

    pub fn zeros_like(&self) -> Self {
        Self {
            config: self.config.clone(),
            names: self.names.clone(),
            tensors: self.tensors.iter().map(|t| HostTensor::zeros(t.shape.clone())).collect(),
        }
    }

    pub fn get(&self, name: &str) -> Option<&HostTensor> {
        self.names.iter().position(|n| n == name).map(|i| &self.tensors[i])
    }

    pub fn get_mut(&mut self, name: &str) -> Option<&mut HostTensor> {
        self.names.iter().position(|n| n == name).map(move |i| &mut self.tensors[i])
    }

    pub fn count(&self) -> usize {
        self.tensors.iter().map(|t| t.len()).sum()
    }

    /// Replaces the tensor `name`, refusing a shape that differs.
    pub fn set(&mut self, name: &str, tensor: HostTensor) -> Result<()> {
        let Some(slot) = self.get_mut(name) else { bail!("unknown parameter {name:?}") };
        if slot.shape != tensor.shape {
            bail!("parameter {name}: shape {:?} does not match the network's {:?}", tensor.shape, slot.shape);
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
            let max = t.data.iter().fold(0f32, |m, v| m.max(v.abs()));
            assert!(max <= s.init_bound, "{}", s.name);
            // A uniform sample of this size reaches beyond half its bound.
            if t.len() > 20 {
                assert!(max > 0.5 * s.init_bound, "{}", s.name);
            }
        }
        let w = a.get("encoder.conv1.weight").unwrap();
        assert_eq!(w.shape, vec![5, 6, 7, 7]);
        assert_eq!(a.get("lstm.weight_ih_l0").unwrap().shape, vec![52, 11]);
        assert_eq!(a.get("lstm.weight_hh_l1").unwrap().shape, vec![52, 13]);
        assert_eq!(a.get("head.fc2.weight").unwrap().shape, vec![12, 9]);
    }
}
