//! The safetensors files of `uvo loss`: input `outputs` [B, L, 12] and
//! `gt_rel` [B, L, 4, 4] (float32), output `loss`, `l_inc`, `l_comp` (`[1]`
//! each) and `grad_outputs` [B, L, 12]. Errors name the file and the tensor
//! (and the batch element and step for a bad pose).

use crate::files::write_atomic;
use crate::lie::pose_file::ORTHONORMAL_TOLERANCE;
use crate::lie::Pose;
use anyhow::{bail, Context, Result};
use safetensors::{tensor::TensorView, Dtype, SafeTensors};
use std::path::Path;

/// The inputs of one loss evaluation.
pub struct LossInputs {
    pub batch: usize,
    pub steps: usize,
    pub outputs: Vec<f32>,
    pub gt_rel: Vec<f32>,
}

fn f32_tensor(st: &SafeTensors, path: &Path, name: &str) -> Result<(Vec<usize>, Vec<f32>)> {
    let t = st.tensor(name).map_err(|_| {
        anyhow::anyhow!(
            "{}: no tensor {name:?} (found {:?})",
            path.display(),
            st.names()
        )
    })?;
    if t.dtype() != Dtype::F32 {
        bail!(
            "{}: tensor {name:?} is {:?}, expected F32",
            path.display(),
            t.dtype()
        );
    }
    let data: Vec<f32> = t
        .data()
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    if let Some(k) = data.iter().position(|v| !v.is_finite()) {
        bail!(
            "{}: tensor {name:?} element {k} is not finite ({})",
            path.display(),
            data[k]
        );
    }
    Ok((t.shape().to_vec(), data))
}

pub fn read_loss_inputs(path: &Path) -> Result<LossInputs> {
    let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let st = SafeTensors::deserialize(&bytes)
        .map_err(|e| anyhow::anyhow!("{}: not a safetensors file: {e}", path.display()))?;
    let (shape, outputs) = f32_tensor(&st, path, "outputs")?;
    if shape.len() != 3 || shape[2] != 12 || shape[0] == 0 || shape[1] == 0 {
        bail!(
            "{}: tensor \"outputs\" has shape {shape:?}, expected [B, L, 12] with B, L >= 1",
            path.display()
        );
    }
    let (batch, steps) = (shape[0], shape[1]);
    let (gshape, gt_rel) = f32_tensor(&st, path, "gt_rel")?;
    if gshape != [batch, steps, 4, 4] {
        bail!("{}: tensor \"gt_rel\" has shape {gshape:?}, expected [{batch}, {steps}, 4, 4] to match \"outputs\"", path.display());
    }
    for b in 0..batch {
        for i in 0..steps {
            let m: Vec<f64> = gt_rel[(b * steps + i) * 16..][..16]
                .iter()
                .map(|&v| v as f64)
                .collect();
            let err = Pose::from_row_major(&m).orthonormality_error();
            // Same tolerance as pose files (f32 rounding is far below it).
            if err > ORTHONORMAL_TOLERANCE {
                bail!("{}: gt_rel[{b}, {i}]: rotation block is not a rotation (orthonormality error {err:.3e})", path.display());
            }
            if m[12] != 0.0 || m[13] != 0.0 || m[14] != 0.0 || m[15] != 1.0 {
                bail!(
                    "{}: gt_rel[{b}, {i}]: last row is {:?}, expected [0, 0, 0, 1]",
                    path.display(),
                    &m[12..]
                );
            }
        }
    }
    Ok(LossInputs {
        batch,
        steps,
        outputs,
        gt_rel,
    })
}

fn view(shape: Vec<usize>, data: &[u8]) -> Result<TensorView<'_>> {
    TensorView::new(Dtype::F32, shape, data).map_err(|e| anyhow::anyhow!("{e}"))
}

fn le_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Writes the results atomically.
pub fn write_loss_outputs(
    path: &Path,
    batch: usize,
    steps: usize,
    loss: f32,
    l_inc: f32,
    l_comp: f32,
    grad: &[f32],
) -> Result<()> {
    let scalars = [le_bytes(&[loss]), le_bytes(&[l_inc]), le_bytes(&[l_comp])];
    let g = le_bytes(grad);
    let tensors = vec![
        ("grad_outputs", view(vec![batch, steps, 12], &g)?),
        ("l_comp", view(vec![1], &scalars[2])?),
        ("l_inc", view(vec![1], &scalars[1])?),
        ("loss", view(vec![1], &scalars[0])?),
    ];
    let bytes = safetensors::serialize(tensors, None)
        .map_err(|e| anyhow::anyhow!("{}: cannot encode: {e}", path.display()))?;
    write_atomic(path, &bytes)
}
