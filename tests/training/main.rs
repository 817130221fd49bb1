//! Training: recipes, resume, validation, bad input and flow pretraining.
//!
//! One test binary per layer: each binary links the whole crate, which
//! dominates the build on two cores.

#[path = "../flow_support/mod.rs"]
mod flow_support;
#[path = "../train_support/mod.rs"]
mod train_support;

mod model_training;
mod pretrain_flow;
mod train_bad_input;
mod train_bn_refresh;
mod train_recipes;
mod train_resume;
mod train_validation;
