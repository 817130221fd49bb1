//! Plain f64 CPU versions of the kernels: the oracle for the GPU tests.

pub mod cholesky;
pub mod compound_backward;
pub mod losses;
