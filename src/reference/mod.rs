//! Plain f64 CPU versions of the GPU kernels: the oracle of the tests.

pub mod cholesky;
pub mod compound_backward;
pub mod conv2d;
pub mod elementwise;
pub mod finite_diff;
pub mod gemm;
pub mod losses;
pub mod pool;
pub mod reduce;
