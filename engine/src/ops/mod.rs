//! The op families, one per file: the shape rules and the recording of
//! forward and backward dispatches of WGSL kernels (`shaders/`), and the
//! [`crate::op::Op`] each family is in a graph. A family whose launch code
//! is long keeps its `Op` beside it in `NAME_op.rs` (`conv2d.rs`,
//! `conv2d_op.rs`, `conv2d_kernels.rs`, ...); the kernels are
//! `crate::shaders::NAME*`, the f64 oracle `uvo::reference::NAME`.

pub mod activation;
pub mod arith;
pub mod batch_norm;
pub mod channel_block;
pub mod concat;
pub mod conv2d;
pub mod conv2d_kernels;
pub mod conv2d_op;
pub mod conv2d_operands;
pub mod conv2d_tune;
pub mod conv_transpose2d;
pub mod conv_transpose2d_op;
pub mod crop;
pub mod dropout;
pub mod elementwise;
pub mod epe_loss;
pub mod gemm;
pub mod launch;
pub mod linear;
pub mod loss_config;
pub mod lstm;
pub mod optim;
pub mod optimizer_state;
pub mod pool;
pub mod pool_op;
pub mod reduce;
pub mod reduce_op;
pub mod se3;
pub mod uvo_loss;
