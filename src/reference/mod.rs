//! Plain f64 CPU versions of every kernel: the oracle of the tests.

pub mod batch_norm;
pub mod cholesky;
pub mod compound_backward;
pub mod conv2d;
pub mod conv_transpose2d;
pub mod elementwise;
pub mod epe;
pub mod finite_diff;
pub mod flow_network;
pub mod gemm;
pub mod layout;
pub mod losses;
pub mod lstm;
pub mod network;
pub mod optim;
pub mod pool;
pub mod reduce;
