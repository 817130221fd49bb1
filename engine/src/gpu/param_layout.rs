//! A kernel's parameter block word by word, on both sides of the binding:
//! the host's `#[repr(C)]` struct ([`ParamFields`], written by
//! [`crate::kernel_params!`]) and the WGSL struct the shader reads at
//! `@group(0) @binding(0)` (from naga's layout of it). [`mismatches`]
//! compares the two by byte offset, field name and scalar type, so that two
//! fields of one type swapped on one side, or renamed on one side only, are
//! refused when a dispatch is recorded instead of computing with the wrong
//! words. A size check alone passes both.
//!
//! Names starting with `_` are padding on either side: the host may cover
//! the shader's alignment gaps with them and the two sides may split padding
//! differently. Fields of a nested struct are matched by their own names (the
//! conv2d kernels' shared shape words are one Rust struct but flat in WGSL),
//! and every element of an array or vector carries its field's name.

use std::fmt;

/// The scalar type of one 4-byte word.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParamScalar {
    U32,
    I32,
    F32,
}

impl fmt::Display for ParamScalar {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ParamScalar::U32 => "u32",
            ParamScalar::I32 => "i32",
            ParamScalar::F32 => "f32",
        })
    }
}

/// One scalar of a parameter block.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParamWord {
    pub field: String,
    pub offset: u32,
    pub scalar: ParamScalar,
}

impl ParamWord {
    fn is_padding(&self) -> bool {
        self.field.starts_with('_')
    }
}

/// The words of a host-side parameter type: scalars, arrays of them, and
/// structs declared with [`crate::kernel_params!`].
pub trait ParamFields {
    /// Appends the words of a value of this type, as field `field` at byte
    /// `offset` of the block.
    fn words(field: &'static str, offset: u32, out: &mut Vec<ParamWord>);
}

macro_rules! scalar_fields {
    ($($ty:ty => $scalar:ident),*) => {$(
        impl ParamFields for $ty {
            fn words(field: &'static str, offset: u32, out: &mut Vec<ParamWord>) {
                out.push(ParamWord { field: field.to_string(), offset, scalar: ParamScalar::$scalar });
            }
        }
    )*};
}
scalar_fields!(u32 => U32, i32 => I32, f32 => F32);

impl<T: ParamFields, const N: usize> ParamFields for [T; N] {
    fn words(field: &'static str, offset: u32, out: &mut Vec<ParamWord>) {
        let stride = std::mem::size_of::<T>() as u32;
        for i in 0..N as u32 {
            T::words(field, offset + i * stride, out);
        }
    }
}

/// The words of a host parameter type, from offset 0.
pub fn host_words<P: ParamFields>() -> Vec<ParamWord> {
    let mut out = Vec::new();
    P::words("", 0, &mut out);
    out
}

/// The words of the WGSL type `ty` of `module`, as field `field` at byte
/// `offset`.
pub fn shader_words(
    module: &naga::Module,
    ty: naga::Handle<naga::Type>,
    field: &str,
    offset: u32,
    out: &mut Vec<ParamWord>,
) -> Result<(), String> {
    let scalar_of = |s: naga::Scalar| -> Result<ParamScalar, String> {
        match (s.kind, s.width) {
            (naga::ScalarKind::Uint, 4) => Ok(ParamScalar::U32),
            (naga::ScalarKind::Sint, 4) => Ok(ParamScalar::I32),
            (naga::ScalarKind::Float, 4) => Ok(ParamScalar::F32),
            _ => Err(format!(
                "field `{field}` of the uniform block has a {:?} scalar of {} bytes (u32, i32 or f32 expected)",
                s.kind, s.width
            )),
        }
    };
    match &module.types[ty].inner {
        naga::TypeInner::Scalar(s) => out.push(ParamWord {
            field: field.to_string(),
            offset,
            scalar: scalar_of(*s)?,
        }),
        naga::TypeInner::Vector { size, scalar } => {
            let scalar = scalar_of(*scalar)?;
            for i in 0..*size as u32 {
                out.push(ParamWord {
                    field: field.to_string(),
                    offset: offset + 4 * i,
                    scalar,
                });
            }
        }
        naga::TypeInner::Array {
            base,
            size: naga::ArraySize::Constant(n),
            stride,
        } => {
            for i in 0..n.get() {
                shader_words(module, *base, field, offset + i * stride, out)?;
            }
        }
        naga::TypeInner::Struct { members, .. } => {
            for m in members {
                let name = m.name.as_deref().unwrap_or("");
                shader_words(module, m.ty, name, offset + m.offset, out)?;
            }
        }
        other => {
            return Err(format!(
                "field `{field}` of the uniform block is a {other:?} (scalars, vectors, fixed-size arrays and structs are mirrored)"
            ))
        }
    }
    Ok(())
}

/// Where the host's words and the shader's differ, one line per field (at
/// most `limit`); empty when they mirror each other.
pub fn mismatches(host: &[ParamWord], shader: &[ParamWord], limit: usize) -> Vec<String> {
    let at = |words: &'_ [ParamWord], offset: u32| -> Option<usize> {
        words.iter().position(|w| w.offset == offset)
    };
    let mut lines: Vec<String> = Vec::new();
    let mut reported: Vec<&str> = Vec::new();
    for h in host.iter().filter(|w| !w.is_padding()) {
        if reported.contains(&h.field.as_str()) {
            continue;
        }
        let line = match at(shader, h.offset).map(|i| &shader[i]) {
            None => Some(format!(
                "`{}` ({} at byte {}) is in no field of the shader's block",
                h.field, h.scalar, h.offset
            )),
            Some(s) if s.field != h.field => Some(format!(
                "byte {}: the host's `{}` is the shader's `{}`",
                h.offset, h.field, s.field
            )),
            Some(s) if s.scalar != h.scalar => Some(format!(
                "`{}` at byte {}: {} on the host, {} in the shader",
                h.field, h.offset, h.scalar, s.scalar
            )),
            Some(_) => None,
        };
        if let Some(line) = line {
            reported.push(h.field.as_str());
            lines.push(line);
        }
    }
    for s in shader.iter().filter(|w| !w.is_padding()) {
        if reported.contains(&s.field.as_str()) {
            continue;
        }
        let line = match at(host, s.offset).map(|i| &host[i]) {
            None => Some(format!(
                "the shader's `{}` ({} at byte {}) is set by no field of the host's",
                s.field, s.scalar, s.offset
            )),
            Some(h) if h.is_padding() => Some(format!(
                "the shader's `{}` (byte {}) is the host's padding `{}`",
                s.field, s.offset, h.field
            )),
            // Named host words at this offset were compared above.
            Some(_) => None,
        };
        if let Some(line) = line {
            reported.push(s.field.as_str());
            lines.push(line);
        }
    }
    lines.truncate(limit);
    lines
}
