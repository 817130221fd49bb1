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

    /// The f32 tensor `name`, which must have `shape` (`needed_by` names what needs it in errors).
    pub fn f32_shaped(
        &self,
        name: &str,
        shape: &[usize],
        file: &Path,
        needed_by: &str,
    ) -> Result<&HostTensor> {
        let t = self.f32(name, file)?;
        if t.shape != shape {
            bail!(
                "{}: tensor {name} has shape {:?} but {needed_by} needs {:?}",
                file.display(),
                t.shape,
                shape
            );
        }
        Ok(t)
    }

    /// Refuses a float tensor holding NaN or Inf, naming it and the first bad
    /// element: weights like that would load and silently write NaN poses.
    pub fn check_finite(&self, file: &Path) -> Result<()> {
        for (name, t) in &self.tensors {
            if let StoredTensor::F32(t) = t {
                if let Some(i) = t.data.iter().position(|v| !v.is_finite()) {
                    bail!("{}: tensor {name:?} holds a non-finite value ({} at element {i} of {}); the file cannot be used", file.display(), t.data[i], t.data.len());
                }
            }
        }
        Ok(())
    }

    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let mut views = Vec::new();
        let bytes: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = self
            .tensors
            .iter()
            .map(|(name, t)| match t {
                StoredTensor::F32(t) => (
                    name.clone(),
                    Dtype::F32,
                    t.shape.clone(),
                    bytemuck::cast_slice(&t.data).to_vec(),
                ),
                StoredTensor::I64 { shape, data } => (
                    name.clone(),
                    Dtype::I64,
                    shape.clone(),
                    bytemuck::cast_slice(data).to_vec(),
                ),
            })
            .collect();
        for (name, dtype, shape, data) in &bytes {
            views.push((
                name.clone(),
                TensorView::new(*dtype, shape.clone(), data)
                    .with_context(|| format!("tensor {name}"))?,
            ));
        }
        let meta: HashMap<String, String> = self.metadata.clone().into_iter().collect();
        let bytes = safetensors::serialize(views, if meta.is_empty() { None } else { Some(meta) })
            .context("cannot serialise safetensors")?;
        sorted_header(bytes)
    }

    /// Writes atomically (temp file + rename): an existing file is never left half-written.
    pub fn write(&self, path: &Path) -> Result<()> {
        crate::files::write_atomic(path, &self.to_bytes()?)
    }

    pub fn from_bytes(bytes: &[u8], file: &Path) -> Result<Self> {
        let st = SafeTensors::deserialize(bytes).map_err(|e| {
            anyhow::anyhow!(
                "{}: not a valid safetensors file (truncated or corrupt?): {e}",
                file.display()
            )
        })?;
        let (_, meta) = SafeTensors::read_metadata(bytes)
            .map_err(|e| anyhow::anyhow!("{}: bad header: {e}", file.display()))?;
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
        let bytes =
            std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        Self::from_bytes(&bytes, path)
    }
}

/// Copies little-endian bytes into values (the data may be unaligned).
fn bytes_to<T: bytemuck::Pod>(bytes: &[u8]) -> Vec<T> {
    bytes
        .chunks_exact(std::mem::size_of::<T>())
        .map(bytemuck::pod_read_unaligned)
        .collect()
}

/// The same file with its JSON header's keys sorted (the serialiser writes
/// them in hash order), so that equal contents give equal bytes. The data
/// offsets do not change, and neither does the header's padded length.
fn sorted_header(bytes: Vec<u8>) -> Result<Vec<u8>> {
    let n =
        u64::from_le_bytes(bytes[..8].try_into().context("safetensors header length")?) as usize;
    let header: serde_json::Value =
        serde_json::from_slice(&bytes[8..8 + n]).context("safetensors header")?;
    let mut text = serde_json::to_vec(&header)?;
    if text.len() > n {
        bail!(
            "sorting the safetensors header lengthened it ({} > {n} bytes)",
            text.len()
        );
    }
    // Space padding, as the format allows, up to the original (aligned) length.
    text.resize(n, b' ');
    let mut out = Vec::with_capacity(bytes.len());
    out.extend_from_slice(&bytes[..8]);
    out.extend_from_slice(&text);
    out.extend_from_slice(&bytes[8 + n..]);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> TensorFile {
        let mut f = TensorFile::default();
        for i in 0..12 {
            f.insert_f32(
                format!("layer{i}.weight"),
                HostTensor::new(vec![2, 3], (0..6).map(|v| (v + i) as f32).collect()),
            );
            f.metadata.insert(format!("key{i}"), format!("value {i}"));
        }
        f.tensors.insert(
            "counter".into(),
            StoredTensor::I64 {
                shape: vec![],
                data: vec![7],
            },
        );
        f
    }

    #[test]
    fn equal_contents_give_equal_bytes_and_read_back() {
        let first = sample().to_bytes().unwrap();
        for _ in 0..8 {
            assert_eq!(sample().to_bytes().unwrap(), first);
        }
        let back = TensorFile::from_bytes(&first, Path::new("x.safetensors")).unwrap();
        assert_eq!(back, sample());
        let n = u64::from_le_bytes(first[..8].try_into().unwrap()) as usize;
        let header = std::str::from_utf8(&first[8..8 + n]).unwrap();
        let keys: Vec<usize> = (0..12)
            .map(|i| header.find(&format!("\"key{i}\"")).unwrap())
            .collect();
        // key0 < key1 < key10 < key11 < key2 ... in byte order.
        let mut names: Vec<String> = (0..12).map(|i| format!("key{i}")).collect();
        names.sort();
        let order: Vec<usize> = names
            .iter()
            .map(|k| keys[k[3..].parse::<usize>().unwrap()])
            .collect();
        assert!(
            order.windows(2).all(|w| w[0] < w[1]),
            "metadata keys not sorted: {header}"
        );
    }

    #[test]
    fn non_finite_values_are_named() {
        let mut f = sample();
        f.insert_f32(
            "layer3.bias",
            HostTensor::new(vec![3], vec![0.0, f32::NAN, 1.0]),
        );
        let e = f
            .check_finite(Path::new("m.safetensors"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("m.safetensors") && e.contains("layer3.bias") && e.contains("element 1"),
            "{e}"
        );
        assert!(sample().check_finite(Path::new("m.safetensors")).is_ok());
    }
}
