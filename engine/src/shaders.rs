//! Every kernel's WGSL, embedded at build time by `engine/build.rs`: each
//! file of `shaders/` assembled after the files its first line requires
//! (`// requires: parts/a.wgsl ...`, the one composition mechanism), and the
//! GEMMs from their generator (`engine/shader_build/gemm.rs`). A constant per
//! kernel, named after its file: `shaders/conv2d_fwd.wgsl` is [`CONV2D_FWD`].

use crate::gpu::KernelSpec;

/// One kernel's assembled source.
#[derive(Clone, Copy, Debug)]
pub struct Source {
    /// The pipeline cache's name for it: its file's stem, unique.
    pub name: &'static str,
    /// Where it comes from: `shaders/NAME.wgsl`, or the generator that wrote it.
    pub origin: &'static str,
    /// The files of `shaders/` compiled before it, in order.
    pub requires: &'static [&'static str],
    pub source: &'static str,
}

impl Source {
    /// A spec of the entry point `entry` of this source.
    pub fn kernel(&self, entry: &'static str) -> KernelSpec {
        KernelSpec::new(self.name, self.source, entry)
    }

    /// The source named `name` (a file stem), if there is one.
    pub fn named(name: &str) -> Option<Source> {
        ALL.iter().find(|s| s.name == name).copied()
    }
}

include!(concat!(env!("OUT_DIR"), "/shaders/sources.rs"));
