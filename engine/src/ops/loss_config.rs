//! Which training loss and how it is weighted: what the GPU loss kernels
//! (`ops::uvo_loss`) specialise on, what `uvo train --loss` names, and what
//! the f64 oracle (`reference::losses`) is checked with.

/// The spec's weight k of the rotation part of the DeepVO squared loss.
pub const DEEPVO_ROTATION_WEIGHT: f64 = 100.0;

/// Which loss; named on the command line and in `config.json` as `mse`,
/// `nll`, `mse-composed` and `uvo`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LossKind {
    /// DeepVO's squared error per step.
    Mse,
    /// The incremental negative log-likelihood per step.
    Nll,
    /// Squared errors per step and on every composed window.
    MseComposed,
    /// The paper's: incremental NLL plus the NLL of composed windows.
    Uvo,
}

impl std::fmt::Display for LossKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl LossKind {
    pub fn parse(name: &str) -> Option<LossKind> {
        match name {
            "mse" => Some(LossKind::Mse),
            "nll" => Some(LossKind::Nll),
            "mse-composed" => Some(LossKind::MseComposed),
            "uvo" => Some(LossKind::Uvo),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            LossKind::Mse => "mse",
            LossKind::Nll => "nll",
            LossKind::MseComposed => "mse-composed",
            LossKind::Uvo => "uvo",
        }
    }

    /// Whether the loss has a composed-window part.
    pub fn composes(self) -> bool {
        matches!(self, LossKind::MseComposed | LossKind::Uvo)
    }

    /// Whether per-step terms are negative log-likelihoods (else squares).
    pub fn is_nll(self) -> bool {
        matches!(self, LossKind::Nll | LossKind::Uvo)
    }

    /// The id the kernels specialise on.
    pub fn id(self) -> u32 {
        match self {
            LossKind::Mse => 0,
            LossKind::Nll => 1,
            LossKind::MseComposed => 2,
            LossKind::Uvo => 3,
        }
    }
}

/// Everything that fixes a loss besides the data.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LossConfig {
    pub kind: LossKind,
    /// Longest composed window W (windows of length 2..=W).
    pub window: usize,
    /// Per-axis weights `[rho (3), phi (3)]` of the squared losses: the
    /// spec's DeepVO weighting `[1, 1, 1, k, k, k]` with k = 100
    /// ([`LossConfig::new`]), or the inverse variances of the training
    /// targets ([`LossConfig::standardised`]).
    pub axis_weights: [f64; 6],
    /// Weight lambda of the composed part of `mse-composed` (spec: 1).
    pub composed_weight: f64,
}

impl LossConfig {
    pub fn new(kind: LossKind, window: usize) -> Self {
        let k = DEEPVO_ROTATION_WEIGHT;
        Self {
            kind,
            window,
            axis_weights: [1.0, 1.0, 1.0, k, k, k],
            composed_weight: 1.0,
        }
    }

    /// The squared losses with every axis' error divided by the spread of
    /// the training targets on that axis (`std`, per step), so that each axis
    /// weighs alike: predicting the mean costs 6 per step.
    pub fn standardised(kind: LossKind, window: usize, std: &[f64; 6]) -> Self {
        Self {
            axis_weights: std.map(|s| 1.0 / (s * s)),
            ..Self::new(kind, window)
        }
    }
}

/// The composed windows `(start, length)` of a sequence of `steps` steps, in
/// the order the kernels use: by length 2..=W, then by start.
pub fn windows(steps: usize, window: usize) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for w in 2..=window.min(steps) {
        for k in 0..=steps - w {
            out.push((k, w));
        }
    }
    out
}
