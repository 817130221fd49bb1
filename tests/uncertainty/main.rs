//! SE(3) on the GPU, 4th-order compounding and the uvo loss (GPU against the reference, the command).
//!
//! One test binary per layer: each binary links the whole crate, which
//! dominates the build on two cores.

mod uncertainty_compound;
mod uncertainty_loss_cli;
mod uncertainty_loss_gpu;
mod uncertainty_loss_reference;
mod uncertainty_se3_gpu;
