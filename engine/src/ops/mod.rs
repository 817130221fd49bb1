//! WGSL kernels (`shaders/`), one op family per file: shape rules and the
//! recording of forward and backward dispatches.

pub mod batch_norm;
pub mod channel_block;
pub mod conv2d;
pub mod conv2d_kernels;
pub mod conv2d_operands;
pub mod conv2d_tune;
pub mod conv_transpose2d;
pub mod dropout;
pub mod elementwise;
pub mod epe_loss;
pub mod gemm;
pub mod launch;
pub mod loss_config;
pub mod lstm;
pub mod optim;
pub mod optimizer_state;
pub mod pool;
pub mod reduce;
pub mod se3;
pub mod uvo_loss;
