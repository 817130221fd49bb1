//! The house: which module may name which.
//!
//! One test binary per layer: each binary links the whole crate, which
//! dominates the build on two cores.

#[path = "../source_tree/mod.rs"]
mod source_tree;

mod layers;
mod reference_is_test_only;
