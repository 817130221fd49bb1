//! Plain f64 CPU versions of the GPU kernels: the oracle of the tests.

pub mod conv2d;
