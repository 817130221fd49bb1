//! Shader modules compiled once and compute pipelines cached by
//! (shader name, entry point, override constants).

use super::param_layout::{shader_words, ParamWord};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// The uniform block at `@group(0) @binding(0)` that one entry point reads.
#[derive(Debug)]
pub struct UniformBlock {
    pub bytes: u64,
    pub words: Vec<ParamWord>,
}

#[derive(Clone, PartialEq, Eq, Hash)]
struct Key {
    shader: &'static str,
    entry: &'static str,
    constants: Vec<(String, u64)>,
}

#[derive(Default)]
pub struct PipelineCache {
    modules: Mutex<HashMap<&'static str, wgpu::ShaderModule>>,
    pipelines: Mutex<HashMap<Key, wgpu::ComputePipeline>>,
    /// The uniform block (binding 0) each entry point reads.
    uniform_blocks: Mutex<HashMap<(&'static str, &'static str), Result<Arc<UniformBlock>, String>>>,
}

impl PipelineCache {
    /// The compute pipeline for `entry` in the WGSL `source` named `shader`,
    /// specialised with `override` constants (name, value as f64 bits are not
    /// needed: overrides here are integers or floats given as f64).
    pub fn get(
        &self,
        device: &wgpu::Device,
        shader: &'static str,
        source: &'static str,
        entry: &'static str,
        constants: &[(&str, f64)],
    ) -> wgpu::ComputePipeline {
        let key = Key {
            shader,
            entry,
            constants: constants
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_bits()))
                .collect(),
        };
        if let Some(p) = self
            .pipelines
            .lock()
            .expect("pipeline cache poisoned")
            .get(&key)
        {
            return p.clone();
        }
        let module = {
            let mut modules = self.modules.lock().expect("module cache poisoned");
            modules
                .entry(shader)
                .or_insert_with(|| {
                    device.create_shader_module(wgpu::ShaderModuleDescriptor {
                        label: Some(shader),
                        source: wgpu::ShaderSource::Wgsl(source.into()),
                    })
                })
                .clone()
        };
        let consts: Vec<(&str, f64)> = constants.to_vec();
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: None,
            module: &module,
            entry_point: Some(entry),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants: &consts,
                zero_initialize_workgroup_memory: false,
            },
            cache: None,
        });
        self.pipelines
            .lock()
            .expect("pipeline cache poisoned")
            .insert(key, pipeline.clone());
        pipeline
    }

    /// The uniform block at `@group(0) @binding(0)` that `entry` of
    /// `source` reads, its size and its words (from the shader's own
    /// declaration, parsed once), so that the host's parameter struct can be
    /// checked against it.
    pub fn uniform_block(
        &self,
        shader: &'static str,
        source: &'static str,
        entry: &'static str,
    ) -> Result<Arc<UniformBlock>, String> {
        let mut blocks = self
            .uniform_blocks
            .lock()
            .expect("uniform block cache poisoned");
        blocks
            .entry((shader, entry))
            .or_insert_with(|| read_uniform_block(source, entry).map(Arc::new))
            .clone()
    }

    pub fn len(&self) -> usize {
        self.pipelines.lock().map(|p| p.len()).unwrap_or(0)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

fn read_uniform_block(source: &str, entry: &str) -> Result<UniformBlock, String> {
    let module = naga::front::wgsl::parse_str(source).map_err(|e| e.emit_to_string(source))?;
    let info = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .map_err(|e| format!("{e:?}"))?;
    let index = module
        .entry_points
        .iter()
        .position(|e| e.name == entry)
        .ok_or_else(|| format!("no entry point {entry}"))?;
    let used = info.get_entry_point(index);
    for (handle, var) in module.global_variables.iter() {
        let at_zero = var
            .binding
            .as_ref()
            .is_some_and(|b| b.group == 0 && b.binding == 0);
        if at_zero && var.space == naga::AddressSpace::Uniform && !used[handle].is_empty() {
            let mut words = Vec::new();
            shader_words(&module, var.ty, "", 0, &mut words)?;
            return Ok(UniformBlock {
                bytes: module.types[var.ty].inner.size(module.to_ctx()) as u64,
                words,
            });
        }
    }
    Err(format!(
        "entry point {entry} reads no uniform block at binding 0"
    ))
}
