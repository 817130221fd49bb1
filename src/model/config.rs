//! Network configuration: image size, the nine FlowNetS-shaped convolutions,
//! the LSTM, the head and dropout. Presets `paper`, `tiny` and `micro`; TOML
//! files hold the same fields.

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The nine encoder layers: name, kernel size, stride (spec "Network").
pub const CONV_LAYERS: [(&str, usize, usize); 9] = [
    ("conv1", 7, 2),
    ("conv2", 5, 2),
    ("conv3", 5, 2),
    ("conv3_1", 3, 1),
    ("conv4", 3, 2),
    ("conv4_1", 3, 1),
    ("conv5", 3, 2),
    ("conv5_1", 3, 1),
    ("conv6", 3, 2),
];

/// Two RGB frames stacked on channels.
pub const INPUT_CHANNELS: usize = 6;
/// `[xi (6), s (6)]` per step.
pub const OUTPUT_WIDTH: usize = 12;
/// Slope of every LeakyReLU in the network (one constant for the kernels too).
pub use crate::ops::elementwise::LEAKY_SLOPE;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkConfig {
    pub image_height: usize,
    pub image_width: usize,
    /// Output channels of conv1, conv2, conv3, conv3_1, conv4, conv4_1, conv5, conv5_1, conv6.
    pub conv_widths: Vec<usize>,
    pub lstm_hidden: usize,
    pub lstm_layers: usize,
    pub fc_width: usize,
    /// Dropout probability after the pooled features, between LSTM layers and
    /// after fc1; 0 turns it off (the default).
    #[serde(default)]
    pub dropout: f32,
    /// Batch normalisation after every encoder conv, before its LeakyReLU
    /// (the conv then has no bias). Training normalises with the batch's
    /// statistics and updates running ones; inference folds the running
    /// statistics into the conv.
    #[serde(default)]
    pub batch_norm: bool,
    /// fc2 emits standardised `[z, s_z]`; a fixed output layer maps them to
    /// `xi = mean + std * z`, `s = s_z + 2 ln std` with the training set's
    /// per-axis statistics (checkpoint buffers `head.target_mean/std`).
    #[serde(default)]
    pub standardised_targets: bool,
}

impl NetworkConfig {
    /// The paper's network: 128x416, FlowNetS widths, LSTM 1000 x 2 as DeepVO, FC 128.
    pub fn paper() -> Self {
        Self {
            image_height: 128,
            image_width: 416,
            conv_widths: vec![64, 128, 256, 256, 512, 512, 512, 512, 1024],
            lstm_hidden: 1000,
            lstm_layers: 2,
            fc_width: 128,
            dropout: 0.0,
            batch_norm: false,
            standardised_targets: false,
        }
    }

    /// A quarter-width network at 64x208 that trains on a software GPU in minutes.
    pub fn tiny() -> Self {
        Self {
            image_height: 64,
            image_width: 208,
            conv_widths: vec![16, 32, 64, 64, 128, 128, 128, 128, 256],
            lstm_hidden: 128,
            lstm_layers: 2,
            fc_width: 32,
            dropout: 0.0,
            batch_norm: false,
            standardised_targets: false,
        }
    }

    /// The bundled model's network: `tiny`'s widths at half its resolution
    /// (104x32, a quarter of its cost per frame pair, so that it trains on a
    /// CPU), with batch norm in the encoder and standardised targets, the
    /// recipe that learns (see `docs/LEARNING.md`).
    pub fn small() -> Self {
        Self {
            image_height: 32,
            image_width: 104,
            batch_norm: true,
            standardised_targets: true,
            ..Self::tiny()
        }
    }

    /// The smallest useful network, for tests: odd widths so no kernel tile fits exactly.
    pub fn micro() -> Self {
        Self {
            image_height: 24,
            image_width: 40,
            conv_widths: vec![5, 6, 7, 7, 9, 9, 10, 10, 11],
            lstm_hidden: 13,
            lstm_layers: 2,
            fc_width: 9,
            dropout: 0.0,
            batch_norm: false,
            standardised_targets: false,
        }
    }

    pub const PRESETS: [&'static str; 4] = ["paper", "tiny", "small", "micro"];

    pub fn preset(name: &str) -> Result<Self> {
        match name {
            "paper" => Ok(Self::paper()),
            "tiny" => Ok(Self::tiny()),
            "small" => Ok(Self::small()),
            "micro" => Ok(Self::micro()),
            other => bail!(
                "unknown preset {other:?} (known: {})",
                Self::PRESETS.join(", ")
            ),
        }
    }

    /// A preset name, or a path to a TOML file with the fields of [`NetworkConfig`].
    pub fn from_preset_or_file(spec: &str) -> Result<Self> {
        if Self::PRESETS.contains(&spec) {
            return Self::preset(spec);
        }
        let path = Path::new(spec);
        if path.exists() {
            return Self::from_toml_file(path);
        }
        bail!(
            "{spec:?} is neither a preset ({}) nor an existing TOML file",
            Self::PRESETS.join(", ")
        )
    }

    pub fn from_toml_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        Self::from_toml_str(&text).with_context(|| format!("in network config {}", path.display()))
    }

    pub fn from_toml_str(text: &str) -> Result<Self> {
        let cfg: Self = toml::from_str(text).map_err(|e| anyhow::anyhow!("{e}"))?;
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("a config always serialises")
    }

    pub fn from_json_str(text: &str) -> Result<Self> {
        let cfg: Self = serde_json::from_str(text).context("invalid uvo_config JSON")?;
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn to_json_string(&self) -> String {
        serde_json::to_string(self).expect("a config always serialises")
    }

    /// Checks every field; errors name the field.
    pub fn validate(&self) -> Result<()> {
        if self.conv_widths.len() != CONV_LAYERS.len() {
            bail!(
                "field conv_widths: expected {} widths (one per conv layer), got {}",
                CONV_LAYERS.len(),
                self.conv_widths.len()
            );
        }
        if let Some(i) = self.conv_widths.iter().position(|&w| w == 0) {
            bail!(
                "field conv_widths[{i}] ({}): must be at least 1",
                CONV_LAYERS[i].0
            );
        }
        for (name, v) in [
            ("image_height", self.image_height),
            ("image_width", self.image_width),
            ("lstm_hidden", self.lstm_hidden),
            ("lstm_layers", self.lstm_layers),
            ("fc_width", self.fc_width),
        ] {
            if v == 0 {
                bail!("field {name}: must be at least 1");
            }
        }
        if self.image_height > 4096 || self.image_width > 4096 {
            bail!(
                "field image_height/image_width: {}x{} exceeds 4096",
                self.image_height,
                self.image_width
            );
        }
        if !(0.0..1.0).contains(&self.dropout) || !self.dropout.is_finite() {
            bail!("field dropout: {} must lie in [0, 1)", self.dropout);
        }
        super::config_bounds::check_machine(self)
    }

    /// Spatial size after each of the nine convolutions, `(h, w)`.
    pub fn conv_output_sizes(&self) -> Vec<(usize, usize)> {
        let (mut h, mut w) = (self.image_height, self.image_width);
        CONV_LAYERS
            .iter()
            .map(|&(_, k, s)| {
                let p = k / 2;
                h = (h + 2 * p - k) / s + 1;
                w = (w + 2 * p - k) / s + 1;
                (h, w)
            })
            .collect()
    }

    /// Input channels of each conv layer.
    pub fn conv_input_channels(&self) -> Vec<usize> {
        std::iter::once(INPUT_CHANNELS)
            .chain(self.conv_widths[..CONV_LAYERS.len() - 1].iter().copied())
            .collect()
    }

    /// The config of the network inference runs: batch norm folded into the
    /// convs and the target standardisation into fc2 (see
    /// [`super::params::Parameters::folded`]).
    pub fn folded(&self) -> Self {
        Self {
            batch_norm: false,
            standardised_targets: false,
            ..self.clone()
        }
    }

    /// Width of the pooled feature vector fed to the LSTM.
    pub fn feature_width(&self) -> usize {
        *self.conv_widths.last().expect("validated")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_validate_and_round_trip_through_toml_and_json() {
        for name in NetworkConfig::PRESETS {
            let cfg = NetworkConfig::preset(name).unwrap();
            cfg.validate().unwrap();
            assert_eq!(
                NetworkConfig::from_toml_str(&cfg.to_toml_string()).unwrap(),
                cfg
            );
            assert_eq!(
                NetworkConfig::from_json_str(&cfg.to_json_string()).unwrap(),
                cfg
            );
        }
    }

    #[test]
    fn paper_shapes_follow_flownets() {
        let cfg = NetworkConfig::paper();
        assert_eq!(cfg.conv_output_sizes()[0], (64, 208));
        assert_eq!(*cfg.conv_output_sizes().last().unwrap(), (2, 7));
        assert_eq!(cfg.feature_width(), 1024);
        assert_eq!(cfg.conv_input_channels()[..2], [6, 64]);
    }

    #[test]
    fn shipped_toml_files_equal_the_presets() {
        for name in NetworkConfig::PRESETS {
            let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("configs")
                .join(format!("{name}.toml"));
            assert_eq!(
                NetworkConfig::from_toml_file(&path).unwrap(),
                NetworkConfig::preset(name).unwrap(),
                "{name}"
            );
        }
    }

    #[test]
    fn configs_written_before_the_recipe_options_load_with_them_off() {
        let old_json = r#"{"image_height":24,"image_width":40,"conv_widths":[5,6,7,7,9,9,10,10,11],"lstm_hidden":13,"lstm_layers":2,"fc_width":9,"dropout":0.0}"#;
        assert_eq!(
            NetworkConfig::from_json_str(old_json).unwrap(),
            NetworkConfig::micro()
        );
        let old_toml = "image_height = 24\nimage_width = 40\nconv_widths = [5, 6, 7, 7, 9, 9, 10, 10, 11]\nlstm_hidden = 13\nlstm_layers = 2\nfc_width = 9\n";
        assert_eq!(
            NetworkConfig::from_toml_str(old_toml).unwrap(),
            NetworkConfig::micro()
        );
        let on = NetworkConfig {
            batch_norm: true,
            standardised_targets: true,
            ..NetworkConfig::micro()
        };
        assert_eq!(
            NetworkConfig::from_toml_str(&on.to_toml_string()).unwrap(),
            on
        );
        assert_eq!(
            NetworkConfig::from_json_str(&on.to_json_string()).unwrap(),
            on
        );
        assert_eq!(on.folded(), NetworkConfig::micro());
    }

    #[test]
    fn bad_fields_are_named() {
        let mut cfg = NetworkConfig::micro();
        cfg.conv_widths.pop();
        assert!(format!("{:#}", cfg.validate().unwrap_err()).contains("conv_widths"));
        let mut cfg = NetworkConfig::micro();
        cfg.lstm_hidden = 0;
        assert!(format!("{:#}", cfg.validate().unwrap_err()).contains("lstm_hidden"));
        let mut cfg = NetworkConfig::micro();
        cfg.dropout = 1.5;
        assert!(format!("{:#}", cfg.validate().unwrap_err()).contains("dropout"));
        let err = NetworkConfig::from_toml_str("image_height = 8\nimage_widht = 8\n").unwrap_err();
        assert!(format!("{err:#}").contains("image_widht"), "{err:#}");
    }
}
