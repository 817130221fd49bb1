//! Reading and writing named f32 tensors as safetensors files (checkpoints,
//! `uvo forward` inputs and outputs), with errors that name the file and tensor.

use super::params::HostTensor;
use anyhow::{bail, Context, Result};
use safetensors::tensor::{Dtype, TensorView};
use safetensors::SafeTensors;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// A tensor of one of the dtypes the project stores.
#[derive(Clone, Debug, PartialEq)]
pub enum StoredTensor {
    F32(HostTensor),
    I64 { shape: Vec<usize>, data: Vec<i64> },
}

/// The contents of one safetensors file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TensorFile {
    pub tensors: BTreeMap<String, StoredTensor>,
    pub metadata: BTreeMap<String, String>,
}

impl TensorFile {
    pub fn insert_f32(&mut self, name: impl Into<String>, t: HostTensor) {
        self.tensors.insert(name.into(), StoredTensor::F32(t));
    }

    /// The f32 tensor `name`; `file` names the source in errors.
    pub fn f32(&self, name: &str, file: &Path) -> Result<&HostTensor> {
        match self.tensors.get(name) {
            Some(StoredTensor::F32(t)) => Ok(t),
            Some(_) => bail!("{}: tensor {name:?} must be float32", file.display()),
            None => bail!("{}: missing tensor {name:?}", file.display()),
        }
    }

    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let mut views = Vec::new();
        let bytes: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = self
            .tensors
            .iter()
            .map(|(name, t)| match t {
                StoredTensor::F32(t) => (name.clone(), Dtype::F32, t.shape.clone(), bytemuck::cast_slice(&t.data).to_vec()),
                StoredTensor::I64 { shape, data } => (name.clone(), Dtype::I64, shape.clone(), bytemuck::cast_slice(data).to_vec()),
            })
            .collect();
        for (name, dtype, shape, data) in &bytes {
            views.push((name.clone(), TensorView::new(*dtype, shape.clone(), data).with_context(|| format!("tensor {name}"))?));
        }
        let meta: HashMap<String, String> = self.metadata.clone().into_iter().collect();
        safetensors::serialize(views, if meta.is_empty() { None } else { Some(meta) }).context("cannot serialise safetensors")
    }

    /// Writes atomically (temp file + rename): an existing file is never left half-written.
    pub fn write(&self, path: &Path) -> Result<()> {
        crate::lie::pose_file::write_atomic(path, &self.to_bytes()?)
    }

    pub fn from_bytes(bytes: &[u8], file: &Path) -> Result<Self> {
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| anyhow::anyhow!("{}: not a valid safetensors file (truncated or corrupt?): {e}", file.display()))?;
        let (_, meta) = SafeTensors::read_metadata(bytes).map_err(|e| anyhow::anyhow!("{}: bad header: {e}", file.display()))?;
        let mut out = TensorFile::default();
        if let Some(m) = meta.metadata() {
            out.metadata = m.clone().into_iter().collect();
        }
        for (name, view) in st.tensors() {
            let shape = view.shape().to_vec();
            let t = match view.dtype() {
                Dtype::F32 => StoredTensor::F32(HostTensor::new(shape, bytes_to::<f32>(view.data()))),
                Dtype::I64 => StoredTensor::I64 { shape, data: bytes_to::<i64>(view.data()) },
                other => bail!("{}: tensor {name:?} has dtype {other:?}; only F32 (and I64 counters) are supported", file.display()),
            };
            out.tensors.insert(name, t);
        }
        Ok(out)
    }

    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        Self::from_bytes(&bytes, path)
    }
}

/// Copies little-endian bytes into values (the data may be unaligned).
fn bytes_to<T: bytemuck::Pod>(bytes: &[u8]) -> Vec<T> {
    bytes.chunks_exact(std::mem::size_of::<T>()).map(bytemuck::pod_read_unaligned).collect()
}
