//! Kernel sources assembled from parts: a variant file under `shaders/`
//! whose first line names the files of `shaders/parts/` it needs
//! (`// requires: parts/a.wgsl parts/b.wgsl`), assembled with `concat!` in
//! that order by `variant!`; `tests/engine/shaders_validate.rs` assembles each
//! file as its first line says and checks that the Rust side agrees. Used by
//! the conv2d kernels (`ops::conv2d_kernels`) and the LSTM steps
//! (`ops::lstm`).

use super::conv2d_operands::{Store, ROW_SHIFT};
use crate::gpu::KernelSpec;

/// The files of one variant, in assembly order: `variant!("name", ["part.wgsl", ...])`.
macro_rules! variant {
    ($name:literal, [$($part:literal),*]) => {
        $crate::ops::shader_variant::Variant {
            name: $name,
            file: concat!($name, ".wgsl"),
            source: concat!(
                $(include_str!(concat!("../../../shaders/parts/", $part)),)*
                include_str!(concat!("../../../shaders/", $name, ".wgsl"))
            ),
        }
    };
}

/// One assembled kernel source.
#[derive(Clone, Copy, Debug)]
pub struct Variant {
    /// The pipeline cache's name for it (unique per source).
    pub name: &'static str,
    /// Its file under `shaders/`.
    pub file: &'static str,
    pub source: &'static str,
}

impl Variant {
    /// A spec of `entry`, with the texel layout constant where the operands are textures.
    pub fn spec(&self, entry: &'static str, store: Store) -> KernelSpec {
        let spec = KernelSpec::new(self.name, self.source, entry);
        match store {
            Store::Textures => spec.with("ROW_SHIFT", ROW_SHIFT as f64),
            Store::Buffers => spec,
        }
    }
}

/// Every assembled variant, for the test that checks each against its file.
pub fn all() -> Vec<Variant> {
    let mut v = super::conv2d_kernels::all();
    v.extend(super::lstm::variants());
    v
}
