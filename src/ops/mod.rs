//! GPU ops: shape rules plus recorded forward / backward dispatches, one op
//! family per file, each backed by WGSL kernels in `shaders/`.

pub mod conv2d;
pub mod elementwise;
pub mod gemm;
pub mod launch;
pub mod pool;
pub mod reduce;
pub mod se3;
pub mod sgd;
pub mod uvo_loss;
pub mod uvo_loss_file;
