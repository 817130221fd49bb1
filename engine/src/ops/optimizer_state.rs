//! What an optimizer saves between runs: its settings, step counter and
//! per-parameter slots (Adam's moments), as checkpoints store them.

use crate::HostTensor;
use std::collections::BTreeMap;

/// The optimizer part of a checkpoint.
#[derive(Clone, Debug, PartialEq)]
pub struct OptimizerState {
    /// Settings as JSON (the optimizer module defines them).
    pub settings_json: String,
    pub step: u64,
    /// slot name -> one tensor per parameter, in parameter order.
    pub slots: BTreeMap<String, Vec<HostTensor>>,
}
