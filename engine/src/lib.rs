//! uvo-engine: the GPU compute engine under uvo, on wgpu. Everything a
//! network needs to run and train on any adapter (Vulkan, Metal, DX12):
//!
//! - [`gpu`]: the device, kernels (WGSL embedded at build time, compiled
//!   once per device), buffers and readbacks;
//! - [`shaders`]: every kernel's WGSL (the files of `shaders/`, each after
//!   the files its first line requires, and the generated GEMMs), embedded
//!   at build time; the crates above take theirs from here too;
//! - [`tensor`]: GPU tensors and their shapes;
//! - [`op`]: the `Op` trait every op implements, below both of the next two;
//! - [`ops`]: the kernels' launch code (convolution, LSTM, GEMM, batch norm,
//!   SE(3) and the UVO losses, the optimizer), each beside its shader;
//! - [`graph`]: the tape, reverse-mode autodiff and the compiled plans that
//!   run a forward, loss, backward and update in one submit;
//! - [`files`]: atomic writes, the only way the engine (its tuning cache)
//!   and the layers above it write files.
//!
//! It knows nothing about odometry data, models' file formats or command
//! lines: those live in the `uvo` crate above it.

pub mod files;
pub mod gpu;
pub mod graph;
pub mod host_memory;
mod host_tensor;
pub mod op;
pub mod ops;
pub mod shaders;
pub mod tensor;

pub use gpu::Gpu;
pub use host_tensor::HostTensor;
pub use tensor::Tensor;
