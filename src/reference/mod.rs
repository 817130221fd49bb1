//! Plain f64 CPU versions of the kernels: the oracle of the tests.

pub mod lstm;
