//! GEMM / linear: `C = op(A) op(B) (+ bias) (+ C)`, row-major, f32
//! (`shaders/gemm.wgsl`). The transposes cover what a linear layer's
//! backward needs: `dX = dY W` and `dW = dY^T X` with `Y = X W^T + b`.

use super::launch::{check_len, word};
use crate::gpu::{Dispatch, Gpu, KernelSpec};
use anyhow::Result;

const SHADER: &str = crate::shaders::GEMM.source;
const SHADER_VEC4: &str = crate::shaders::GEMM_VEC4.source;
/// Outputs per invocation of the vec4 kernel (8 x 8).
const BLOCK_VEC4: usize = 8;
/// Outputs per invocation (rows x cols), fixed in the shader.
const TM: usize = 8;
const TN: usize = 8;
const WG_X: u32 = 8;
const WG_Y: u32 = 8;

crate::kernel_params! {
    /// `shaders/gemm_vec4.wgsl`: the offsets of A and B count vec4s.
    struct GemmVec4Params {
        m: u32,
        n: u32,
        k: u32,
        _pad: u32,
        a_off4: u32,
        b_off4: u32,
        c_off: u32,
        _pad2: u32,
    }
}

crate::kernel_params! {
    /// `shaders/gemm.wgsl`
    struct GemmParams {
        m: u32,
        n: u32,
        k: u32,
        _pad: u32,
        a_off: u32,
        b_off: u32,
        c_off: u32,
        _pad2: u32,
    }
}

/// Sizes and modes of one GEMM: C is `m x n`, the reduction is over `k`.
/// `trans_a`: A is stored `[k, m]` (use A^T); `trans_b`: B is stored
/// `[n, k]` (use B^T). `accumulate`: C += result (beta = 1), e.g. for
/// gradient accumulation; otherwise C is overwritten.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GemmShape {
    pub m: usize,
    pub n: usize,
    pub k: usize,
    pub trans_a: bool,
    pub trans_b: bool,
    pub accumulate: bool,
}

impl GemmShape {
    pub fn new(m: usize, n: usize, k: usize) -> Self {
        Self {
            m,
            n,
            k,
            trans_a: false,
            trans_b: false,
            accumulate: false,
        }
    }

    pub fn trans_a(mut self) -> Self {
        self.trans_a = true;
        self
    }

    pub fn trans_b(mut self) -> Self {
        self.trans_b = true;
        self
    }

    pub fn accumulate(mut self) -> Self {
        self.accumulate = true;
        self
    }

    /// Whether the vec4 kernel applies: K and each operand's contiguous
    /// dimension are multiples of 4.
    pub fn vec4_aligned(&self) -> bool {
        let a_ok = if self.trans_a {
            self.m.is_multiple_of(4)
        } else {
            true
        };
        let b_ok = if self.trans_b {
            true
        } else {
            self.n.is_multiple_of(4)
        };
        self.k.is_multiple_of(4) && a_ok && b_ok
    }

    /// Multiply-adds count twice.
    pub fn flops(&self) -> f64 {
        2.0 * self.m as f64 * self.n as f64 * self.k as f64
    }
}

/// Where the matrices start in their buffers, in f32 elements (e.g. one
/// time step of a sequence held in one buffer).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GemmOffsets {
    pub a: usize,
    pub b: usize,
    pub c: usize,
}

/// Rows of invocations a workgroup has: `WG_Y`, but one where the matrix has
/// no more rows than one invocation's block (the LSTM and head of one frame
/// pair: M = 1), so that the others do not compute clamped copies. Each
/// output's sum keeps its order, so the results are the same bits.
fn rows_of_invocations(m: usize, block_rows: usize) -> u32 {
    if m <= block_rows {
        1
    } else {
        WG_Y
    }
}

/// Records `C = op(A) op(B) (+ bias[n]) (+ C)`. All buffers must be
/// distinct. `bias` is broadcast over rows.
pub fn gemm(
    gpu: &Gpu,
    s: &GemmShape,
    a: &wgpu::Buffer,
    b: &wgpu::Buffer,
    bias: Option<&wgpu::Buffer>,
    c: &wgpu::Buffer,
) -> Result<Dispatch> {
    gemm_at(gpu, s, GemmOffsets::default(), a, b, bias, c)
}

/// [`gemm`] on sub-matrices starting at `off` in their buffers. Offsets
/// that are multiples of 4 keep the vec4 kernel for aligned shapes.
pub fn gemm_at(
    gpu: &Gpu,
    s: &GemmShape,
    off: GemmOffsets,
    a: &wgpu::Buffer,
    b: &wgpu::Buffer,
    bias: Option<&wgpu::Buffer>,
    c: &wgpu::Buffer,
) -> Result<Dispatch> {
    check_len(a, off.a + s.m * s.k, "gemm A")?;
    check_len(b, off.b + s.k * s.n, "gemm B")?;
    check_len(c, off.c + s.m * s.n, "gemm C")?;
    if let Some(bias) = bias {
        check_len(bias, s.n, "gemm bias")?;
    }
    // Without a bias the kernel still declares the binding; bind a tiny
    // constant buffer (recorded once, so this is not a per-step allocation).
    let dummy;
    let bias_buf = match bias {
        Some(b) => b,
        None => {
            dummy = gpu.storage_buffer("uvo.gemm.no_bias", 16);
            &dummy
        }
    };
    let (m, n, k) = (
        word(s.m, "gemm m")?,
        word(s.n, "gemm n")?,
        word(s.k, "gemm k")?,
    );
    let c_off = word(off.c, "gemm C offset")?;
    if s.vec4_aligned() && off.a.is_multiple_of(4) && off.b.is_multiple_of(4) && s.m > 0 && s.n > 0
    {
        let params = GemmVec4Params {
            m,
            n,
            k,
            _pad: 0,
            a_off4: word(off.a / 4, "gemm A offset")?,
            b_off4: word(off.b / 4, "gemm B offset")?,
            c_off,
            _pad2: 0,
        };
        let entry = match (s.trans_a, s.trans_b) {
            (false, false) => "gemm_nn",
            (false, true) => "gemm_nt",
            (true, false) => "gemm_tn",
            (true, true) => "gemm_tt",
        };
        let wg_y = rows_of_invocations(s.m, BLOCK_VEC4);
        let spec = KernelSpec::new("gemm_vec4", SHADER_VEC4, entry)
            .with("ACCUMULATE", s.accumulate as u32 as f64)
            .with("HAS_BIAS", bias.is_some() as u32 as f64)
            .with("WG_X", WG_X as f64)
            .with("WG_Y", wg_y as f64);
        let gx = s.n.div_ceil(BLOCK_VEC4).div_ceil(WG_X as usize) as u32;
        let gy = s.m.div_ceil(BLOCK_VEC4).div_ceil(wg_y as usize) as u32;
        return Ok(gpu
            .dispatch(&spec, &params, &[a, b, bias_buf, c], [gx, gy, 1])?
            .with_flops(s.flops()));
    }
    let params = GemmParams {
        m,
        n,
        k,
        _pad: 0,
        a_off: word(off.a, "gemm A offset")?,
        b_off: word(off.b, "gemm B offset")?,
        c_off,
        _pad2: 0,
    };
    let wg_y = rows_of_invocations(s.m, TM);
    let spec = KernelSpec::new("gemm", SHADER, "gemm")
        .with("TRANS_A", s.trans_a as u32 as f64)
        .with("TRANS_B", s.trans_b as u32 as f64)
        .with("ACCUMULATE", s.accumulate as u32 as f64)
        .with("HAS_BIAS", bias.is_some() as u32 as f64)
        .with("WG_X", WG_X as f64)
        .with("WG_Y", wg_y as f64);
    let gx = s.n.div_ceil(TN).div_ceil(WG_X as usize) as u32;
    let gy = s.m.div_ceil(TM).div_ceil(wg_y as usize) as u32;
    Ok(gpu
        .dispatch(&spec, &params, &[a, b, bias_buf, c], [gx, gy, 1])?
        .with_flops(s.flops()))
}
