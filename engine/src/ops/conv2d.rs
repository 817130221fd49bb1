//! conv2d on the GPU (NCHW f32, weights `[Co, Ci, Kh, Kw]`, bias `[Co]`):
//! forward with fused bias + LeakyReLU(0.1), backward to the input, and
//! backward to weights and bias. All three are implicit GEMMs (see the
//! kernels in `shaders/conv2d_*.wgsl` for the blocking); this file holds the
//! shape rules, the choice of tiles, and the recorded dispatches. Where the
//! packed operands live (buffers or textures) is `conv2d_operands`.
//!
//! Each function is called once when a plan is recorded; the dispatches it
//! returns can be replayed any number of times. Scratch (the packed copies
//! of the operands that each list starts by writing, and split-K partials)
//! is allocated here, at record time, never per replay.

use super::conv2d_kernels;
use super::conv2d_operands::{Packed, Store};
use super::launch::{check_len, tree_workgroup};
use crate::gpu::kernel::{grid_1d, Binding};
use crate::gpu::{Dispatch, Gpu, KernelSpec};
use crate::op::Kept;
use crate::shaders::Source;
use anyhow::{ensure, Result};
use std::cell::Ref;
use wgpu::Buffer;

const BWD_WEIGHT_REDUCE_WGSL: &str = crate::shaders::CONV2D_BWD_WEIGHT_REDUCE.source;
const BWD_BIAS_WGSL: &str = crate::shaders::CONV2D_BWD_BIAS.source;
const PACK_WG: u32 = 64;

crate::kernel_params! {
    /// The shape words every conv2d kernel's parameters start with (flat in
    /// the shaders' `Params`).
    struct ConvDims {
        batch: u32,
        cin: u32,
        h: u32,
        w: u32,
        cout: u32,
        kh: u32,
        kw: u32,
        stride: u32,
        pad: u32,
        oh: u32,
        ow: u32,
    }
}

crate::kernel_params! {
    /// `shaders/conv2d_fwd.wgsl`
    struct ConvFwdParams { dims: ConvDims, grid_x: u32, leaky: u32, ci4: u32, co4: u32, _p0: u32 }
}

crate::kernel_params! {
    /// `shaders/conv2d_bwd_data.wgsl`
    struct ConvBwdDataParams {
        dims: ConvDims,
        grid_x: u32,
        ci_blocks: u32,
        ci4: u32,
        co4: u32,
        _p0: u32,
    }
}

crate::kernel_params! {
    /// `shaders/conv2d_bwd_weight.wgsl`
    struct ConvBwdWeightParams {
        dims: ConvDims,
        grid_x: u32,
        co_blocks: u32,
        rows_per_split: u32,
        ci4: u32,
        co4: u32,
        dz_pad_h: u32,
        dz_pad_w: u32,
        _p0: [u32; 2],
    }
}

crate::kernel_params! {
    /// `shaders/conv2d_pack*.wgsl`, `pack_activation` (`ActivationPack`).
    struct PackActivationParams {
        batch: u32, channels: u32, h: u32, w: u32,
        pad_h: u32, pad_w: u32, hp: u32, wp: u32,
        c4: u32, _pad: [u32; 3],
    }
}

crate::kernel_params! {
    /// `shaders/conv2d_pack*.wgsl`, `pack_weight` (`WeightPack`); `swap`:
    /// rows are output channels (the backward-data kernel's weights).
    struct PackWeightParams {
        cout: u32, cin: u32, kh: u32, kw: u32,
        rows_p: u32, c4: u32, swap: u32, total: u32,
        grid_x: u32, _pad: [u32; 3],
    }
}

crate::kernel_params! {
    /// `shaders/conv2d_bwd_weight_reduce.wgsl`
    struct WeightReduceParams { len: u32, splits: u32, grid_x: u32, _p0: u32 }
}

crate::kernel_params! {
    /// `shaders/conv2d_bwd_bias.wgsl`
    struct BiasParams { batch: u32, cout: u32, plane: u32, _p0: u32 }
}

/// Largest register tile each kernel declares: channel quads per invocation
/// (one accumulator array per quad in WGSL) and columns (`MAX_TN` in WGSL).
pub fn max_tm4(kernel: Kernel) -> u32 {
    match kernel {
        Kernel::Forward | Kernel::BackwardData | Kernel::BackwardWeight => 4,
    }
}

pub fn max_tn(kernel: Kernel) -> u32 {
    match kernel {
        Kernel::Forward | Kernel::BackwardData => 16,
        Kernel::BackwardWeight => 4,
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Conv2dShape {
    pub batch: usize,
    pub in_channels: usize,
    pub in_h: usize,
    pub in_w: usize,
    pub out_channels: usize,
    pub kernel_h: usize,
    pub kernel_w: usize,
    pub stride: usize,
    pub padding: usize,
}

impl Conv2dShape {
    pub fn out_h(&self) -> usize {
        out_extent(self.in_h, self.kernel_h, self.stride, self.padding)
    }

    pub fn out_w(&self) -> usize {
        out_extent(self.in_w, self.kernel_w, self.stride, self.padding)
    }

    /// 2 * N * Co * Ho * Wo * Ci * Kh * Kw (each backward costs the same).
    pub fn flops_forward(&self) -> f64 {
        2.0 * self.batch as f64
            * self.out_channels as f64
            * self.out_h() as f64
            * self.out_w() as f64
            * self.in_channels as f64
            * self.kernel_h as f64
            * self.kernel_w as f64
    }

    pub fn input_len(&self) -> usize {
        self.batch * self.in_channels * self.in_h * self.in_w
    }

    pub fn output_len(&self) -> usize {
        self.batch * self.out_channels * self.out_h() * self.out_w()
    }

    pub fn weight_len(&self) -> usize {
        self.out_channels * self.in_channels * self.kernel_h * self.kernel_w
    }

    /// Rejects shapes the kernels cannot run: empty extents, a kernel larger
    /// than the padded input, or indices beyond 32 bits.
    pub fn validate(&self) -> Result<()> {
        let s = self;
        for (name, v) in [
            ("batch", s.batch),
            ("in_channels", s.in_channels),
            ("in_h", s.in_h),
            ("in_w", s.in_w),
            ("out_channels", s.out_channels),
            ("kernel_h", s.kernel_h),
            ("kernel_w", s.kernel_w),
            ("stride", s.stride),
        ] {
            ensure!(v > 0, "conv2d {s:?}: {name} must be at least 1");
        }
        ensure!(
            s.in_h + 2 * s.padding >= s.kernel_h && s.in_w + 2 * s.padding >= s.kernel_w,
            "conv2d {s:?}: kernel {}x{} larger than the padded input {}x{}",
            s.kernel_h,
            s.kernel_w,
            s.in_h + 2 * s.padding,
            s.in_w + 2 * s.padding
        );
        let biggest = s.input_len().max(s.output_len()).max(s.weight_len()) as u64;
        // Kernels form signed offsets in i32.
        ensure!(
            biggest < i32::MAX as u64 / 2,
            "conv2d {s:?}: tensors too large for 32-bit indexing"
        );
        Ok(())
    }

    fn dims(&self) -> ConvDims {
        ConvDims {
            batch: self.batch as u32,
            cin: self.in_channels as u32,
            h: self.in_h as u32,
            w: self.in_w as u32,
            cout: self.out_channels as u32,
            kh: self.kernel_h as u32,
            kw: self.kernel_w as u32,
            stride: self.stride as u32,
            pad: self.padding as u32,
            oh: self.out_h() as u32,
            ow: self.out_w() as u32,
        }
    }
}

fn out_extent(input: usize, kernel: usize, stride: usize, padding: usize) -> usize {
    if stride == 0 || input + 2 * padding < kernel {
        return 0;
    }
    (input + 2 * padding - kernel) / stride + 1
}

/// Register tile and workgroup size of one conv2d kernel: `tm4` channel
/// quads (4 * tm4 channels, the rows of the implicit GEMM) x `tn` columns
/// per invocation, `wg` invocations per workgroup. `splits` is the split-K
/// factor of the weight gradient (0 = choose).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Tiles {
    pub wg: u32,
    pub tm4: u32,
    pub tn: u32,
    pub splits: u32,
}

impl Tiles {
    pub fn validate(&self, kernel: Kernel) -> Result<()> {
        let max_tm4 = max_tm4(kernel);
        ensure!(
            self.tm4 >= 1 && self.tm4 <= max_tm4,
            "conv2d {kernel:?} tile tm4={} outside 1..={max_tm4}",
            self.tm4
        );
        let max = max_tn(kernel);
        ensure!(
            self.tn >= 1 && self.tn <= max,
            "conv2d {kernel:?} tile tn={} outside 1..={max}",
            self.tn
        );
        ensure!(
            self.wg >= 1 && self.wg <= 1024,
            "conv2d workgroup size {} outside 1..=1024",
            self.wg
        );
        Ok(())
    }

    /// The kernel specialised to these tiles, after checking the workgroup
    /// against the adapter's limits.
    fn spec(
        &self,
        gpu: &Gpu,
        variant: Source,
        entry: &'static str,
        store: Store,
    ) -> Result<KernelSpec> {
        let l = &gpu.limits;
        ensure!(
            self.wg <= l.max_compute_workgroup_size_x
                && self.wg <= l.max_compute_invocations_per_workgroup,
            "conv2d workgroup size {} exceeds the adapter's limit ({} x, {} invocations)",
            self.wg,
            l.max_compute_workgroup_size_x,
            l.max_compute_invocations_per_workgroup
        );
        Ok(store
            .kernel(&variant, entry)
            .with("WG", self.wg as f64)
            .with("TM4", self.tm4 as f64)
            .with("TN", self.tn as f64))
    }
}

/// Default tiles per kernel. On lavapipe a storage load costs far more than
/// an FMA, so the tile is as large as the registers allow; a tile taller than
/// the channel count only wastes work, and the workgroup shrinks (down to the
/// 8 SIMD lanes of a CPU adapter) when the columns would leave much of a
/// workgroup idle, as in the small late layers.
pub fn default_tiles(gpu: &Gpu, s: &Conv2dShape, kernel: Kernel) -> Tiles {
    let rows = match kernel {
        Kernel::Forward | Kernel::BackwardWeight => s.out_channels,
        Kernel::BackwardData => s.in_channels,
    };
    let tm4 = (quads(rows) as u32).clamp(1, max_tm4(kernel));
    // Measured on lavapipe (2 cores, LLVM 15, 256-bit; `cargo run --release
    // --example conv_tiles`): 4 channel quads x 8 positions for the forward
    // and backward-data (0.74-0.87 of the time of 2 x 8 on `small`'s layers),
    // 4 quads x 2 columns for the weight gradient (0.60-0.82 of 2 x 4).
    let tn = match kernel {
        Kernel::Forward | Kernel::BackwardData => 8,
        Kernel::BackwardWeight => 2,
    };
    let columns = match kernel {
        Kernel::Forward => s.batch * s.out_h() * s.out_w(),
        Kernel::BackwardData => {
            s.batch * s.in_h.div_ceil(s.stride.max(1)) * s.in_w.div_ceil(s.stride.max(1))
        }
        Kernel::BackwardWeight => s.kernel_h * s.kernel_w * quads(s.in_channels),
    };
    let max_wg = 64
        .min(gpu.limits.max_compute_invocations_per_workgroup)
        .min(gpu.limits.max_compute_workgroup_size_x);
    let min_wg = if gpu.info.device_type == wgpu::DeviceType::Cpu {
        8
    } else {
        64
    };
    // Few columns (the deep layers of one frame pair: 2-14 output pixels)
    // would leave most of even the smallest workgroup's positions clamped
    // copies of the last one, computed in full: fewer positions per
    // invocation there. Each output's sum runs in the same order whatever
    // the tile, so the results are the same bits.
    let tn = match kernel {
        Kernel::Forward | Kernel::BackwardData => {
            let covering = columns
                .div_ceil(min_wg.min(max_wg) as usize)
                .next_power_of_two();
            tn.min(covering.max(1) as u32)
        }
        Kernel::BackwardWeight => tn,
    };
    let wg = fit_workgroup(columns, tn as usize, min_wg.min(max_wg), max_wg);
    Tiles {
        wg,
        tm4,
        tn,
        splits: 0,
    }
}

/// The largest power-of-two workgroup in `min..=max` whose padded columns
/// waste at most a quarter of the work (else the least wasteful one): on
/// lavapipe a large workgroup is worth some idle lanes (fewer, longer tasks
/// per thread), a mostly idle one is not.
pub fn fit_workgroup(columns: usize, tn: usize, min: u32, max: u32) -> u32 {
    let waste = |wg: u32| {
        let tile = wg as usize * tn;
        (columns.div_ceil(tile) * tile - columns) as f64 / columns.max(1) as f64
    };
    let mut candidates = Vec::new();
    let mut wg = max.max(1);
    while wg >= min.max(1) {
        candidates.push(wg);
        wg /= 2;
    }
    if candidates.is_empty() {
        return max.max(1);
    }
    if let Some(&wg) = candidates.iter().find(|&&wg| waste(wg) <= 0.25) {
        return wg;
    }
    *candidates
        .iter()
        .min_by(|a, b| waste(**a).total_cmp(&waste(**b)))
        .expect("non-empty")
}

/// The three conv2d kernels, for tile choice and benchmarks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kernel {
    Forward,
    BackwardData,
    BackwardWeight,
}

/// Spreads `blocks` workgroups over x (and y when x would exceed the
/// adapter's per-dimension limit); `z` must fit as is.
fn grid(gpu: &Gpu, blocks: usize, z: usize) -> Result<[u32; 3]> {
    let max = gpu.limits.max_compute_workgroups_per_dimension;
    ensure!(
        z as u64 <= max as u64,
        "conv2d: {z} workgroups in z exceed the adapter's {max}"
    );
    ensure!(
        (blocks as u64) < (max as u64) * (max as u64),
        "conv2d: {blocks} workgroups exceed the adapter's grid"
    );
    let g = grid_1d(blocks as u32, max);
    Ok([g[0], g[1], z as u32])
}

fn quads(n: usize) -> usize {
    n.div_ceil(4)
}

/// A packed operand and the dispatch that writes it.
struct PackedOperand {
    packed: Packed,
    dispatch: Dispatch,
}

/// A packed activation that one kernel of a layer writes and a later one of
/// the same layer reads instead of packing its own copy: the forward's
/// padded input (the weight gradient's x), the backward-data kernel's
/// bordered output gradient (the weight gradient's dz). Valid while nothing
/// but its packing dispatch writes it, which holds for these: each is the
/// op's own scratch, rewritten only when that dispatch runs again.
#[derive(Clone)]
pub struct PackedActivation {
    packed: Packed,
    store: Store,
    pad_h: usize,
    pad_w: usize,
}

impl PackedActivation {
    /// Leaves this packed input in a conv op's plan slot for its backward.
    pub fn keep(self, slot: &Kept) {
        *slot.borrow_mut() = Some(Box::new(self));
    }

    /// What [`PackedActivation::keep`] left in the slot, if anything.
    pub fn kept(slot: &Kept) -> Option<Ref<'_, PackedActivation>> {
        Ref::filter_map(slot.borrow(), |k| k.as_ref()?.downcast_ref()).ok()
    }

    fn of(p: &PackedOperand, store: Store, pad_h: usize, pad_w: usize) -> PackedActivation {
        PackedActivation {
            packed: p.packed.clone(),
            store,
            pad_h,
            pad_w,
        }
    }
}

fn pack_spec(store: Store, entry: &'static str) -> KernelSpec {
    store
        .kernel(&conv2d_kernels::pack(store), entry)
        .with("WG", PACK_WG as f64)
}

fn activation_quads(
    batch: usize,
    channels: usize,
    h: usize,
    w: usize,
    pad_h: usize,
    pad_w: usize,
) -> usize {
    batch * (h + 2 * pad_h) * (w + 2 * pad_w) * quads(channels)
}

fn weight_quads(s: &Conv2dShape, swap: bool) -> usize {
    let (rows, cols) = if swap {
        (s.out_channels, s.in_channels)
    } else {
        (s.in_channels, s.out_channels)
    };
    s.kernel_h * s.kernel_w * 4 * quads(rows) * quads(cols)
}

/// A zero-padded NHWC copy of an NCHW activation in channel quads:
/// `[batch][h + 2 pad_h][w + 2 pad_w][quads(channels)]` vec4s.
#[allow(clippy::too_many_arguments)]
fn pack_activation(
    gpu: &Gpu,
    store: Store,
    src: &Buffer,
    batch: usize,
    channels: usize,
    h: usize,
    w: usize,
    pad_h: usize,
    pad_w: usize,
) -> Result<PackedOperand> {
    let (hp, wp, c4) = (h + 2 * pad_h, w + 2 * pad_w, quads(channels));
    let total = activation_quads(batch, channels, h, w, pad_h, pad_w);
    ensure!(
        total < (u32::MAX / 16) as usize,
        "conv2d: packed activation of {total} quads too large"
    );
    let packed = Packed::allocate(
        gpu,
        store,
        &format!("conv2d: the packed activation [{batch}, {hp}, {wp}, {c4} quads]"),
        total,
    )?;
    let max = gpu.limits.max_compute_workgroups_per_dimension as usize;
    let row_groups = (wp * c4).div_ceil(PACK_WG as usize);
    ensure!(
        row_groups <= max && hp <= max && batch <= max,
        "conv2d: packing [{batch}, {hp}, {wp}, {c4} quads] needs a grid of {row_groups} x {hp} x {batch}, beyond the adapter's {max} per dimension"
    );
    let g = [row_groups as u32, hp as u32, batch as u32];
    let words = PackActivationParams {
        batch: batch as u32,
        channels: channels as u32,
        h: h as u32,
        w: w as u32,
        pad_h: pad_h as u32,
        pad_w: pad_w as u32,
        hp: hp as u32,
        wp: wp as u32,
        c4: c4 as u32,
        _pad: [0; 3],
    };
    let dispatch = gpu.dispatch_bindings(
        &pack_spec(store, "pack_activation"),
        &words,
        &[Binding::Buffer(src), packed.binding()],
        g,
    )?;
    Ok(PackedOperand { packed, dispatch })
}

/// Weights `[Co, Ci, Kh, Kw]` as `[column quad][tap][rows padded to quads]`
/// vec4s, rows = Ci and columns = Co (forward), or swapped (backward data).
fn pack_weight(
    gpu: &Gpu,
    store: Store,
    s: &Conv2dShape,
    w: &Buffer,
    swap: bool,
) -> Result<PackedOperand> {
    let (rows, cols) = if swap {
        (s.out_channels, s.in_channels)
    } else {
        (s.in_channels, s.out_channels)
    };
    let (rows_p, c4) = (4 * quads(rows), quads(cols));
    let total = weight_quads(s, swap);
    let packed = Packed::allocate(gpu, store, "conv2d: the packed weights", total)?;
    let g = grid(gpu, total.div_ceil(PACK_WG as usize), 1)?;
    let words = PackWeightParams {
        cout: s.out_channels as u32,
        cin: s.in_channels as u32,
        kh: s.kernel_h as u32,
        kw: s.kernel_w as u32,
        rows_p: rows_p as u32,
        c4: c4 as u32,
        swap: swap as u32,
        total: total as u32,
        grid_x: g[0],
        _pad: [0; 3],
    };
    let dispatch = gpu.dispatch_bindings(
        &pack_spec(store, "pack_weight"),
        &words,
        &[Binding::Buffer(w), packed.binding()],
        g,
    )?;
    Ok(PackedOperand { packed, dispatch })
}

/// Whether the conv2d kernels share the loads that are the same for a whole
/// workgroup across a subgroup (the forward and backward-data kernels' weight
/// quads, the weight gradient's output-gradient quads): one vec4 load per
/// lane and `subgroupBroadcast`s or `subgroupShuffle`s instead of the same
/// load by every lane. On lavapipe a storage load costs a loop over
/// the SIMD lanes while a broadcast is a register shuffle (measured 2.4x
/// faster in a probe loop). Needs subgroups of at least 8 lanes;
/// `UVO_SUBGROUPS=off` turns it off (for side-by-side timing).
pub fn subgroup_weights(gpu: &Gpu) -> bool {
    has_subgroups_of_eight(gpu)
        && !matches!(
            std::env::var("UVO_SUBGROUPS").as_deref(),
            Ok("off") | Ok("0")
        )
}

/// Whether kernels with tiles `t` share their loads: where the adapter
/// allows it and the workgroup is whole subgroups.
fn shared_loads(gpu: &Gpu, t: &Tiles) -> bool {
    subgroup_weights(gpu) && t.wg.is_multiple_of(8)
}

/// The adapter guarantees subgroups of at least the 8 lanes a shared load spans.
fn has_subgroups_of_eight(gpu: &Gpu) -> bool {
    gpu.features.contains(wgpu::Features::SUBGROUP) && gpu.info.subgroup_min_size >= 8
}

fn check_shared_loads(gpu: &Gpu, t: &Tiles) -> Result<()> {
    ensure!(
        has_subgroups_of_eight(gpu) && t.wg.is_multiple_of(8),
        "conv2d: shared loads need subgroups of at least 8 lanes and a workgroup of a multiple of 8 (got {})",
        t.wg
    );
    Ok(())
}

/// How a conv2d kernel is launched. Each part left `None` is chosen for the
/// shape and adapter: the tuned (or default) tiles, loads shared across a
/// subgroup wherever the adapter and the tiles allow it, and the adapter's
/// store of the packed operands (buffers where a texture would not hold
/// them either way).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Launch {
    pub tiles: Option<Tiles>,
    /// Share the loads that are the same for the whole workgroup across a
    /// subgroup (the weight quads of the forward and backward-data kernels,
    /// the output-gradient quads of the weight gradient): needs
    /// [`subgroup_weights`] and whole subgroups, a workgroup of a multiple
    /// of 8 invocations, else lanes would broadcast from lanes that do not
    /// exist.
    pub subgroups: Option<bool>,
    pub store: Option<Store>,
}

impl Launch {
    /// Everything chosen for the shape and adapter.
    pub const TUNED: Launch = Launch {
        tiles: None,
        subgroups: None,
        store: None,
    };

    /// These tiles, the rest chosen.
    pub fn tiles(tiles: Tiles) -> Self {
        Launch {
            tiles: Some(tiles),
            ..Launch::TUNED
        }
    }

    fn resolve(&self, gpu: &Gpu, s: &Conv2dShape, kernel: Kernel) -> Result<(Tiles, bool, Store)> {
        let tiles = match self.tiles {
            Some(t) => t,
            None => super::conv2d_tune::tiles(gpu, s, kernel)?,
        };
        let subgroups = self.subgroups.unwrap_or_else(|| shared_loads(gpu, &tiles));
        let store = self.store.unwrap_or_else(|| Store::default_for(gpu));
        Ok((tiles, subgroups, store))
    }
}

/// y = act(conv(x, w) + b); act = LeakyReLU(0.1) when `leaky`.
#[allow(clippy::too_many_arguments)]
pub fn forward(
    gpu: &Gpu,
    s: &Conv2dShape,
    x: &Buffer,
    w: &Buffer,
    b: &Buffer,
    y: &Buffer,
    leaky: bool,
    launch: &Launch,
) -> Result<Vec<Dispatch>> {
    forward_keeping_input(gpu, s, x, w, b, y, leaky, launch).map(|(d, _)| d)
}

/// [`forward`], also handing out its packed input for the layer's weight
/// gradient ([`backward`]).
#[allow(clippy::too_many_arguments)]
pub fn forward_keeping_input(
    gpu: &Gpu,
    s: &Conv2dShape,
    x: &Buffer,
    w: &Buffer,
    b: &Buffer,
    y: &Buffer,
    leaky: bool,
    launch: &Launch,
) -> Result<(Vec<Dispatch>, PackedActivation)> {
    s.validate()?;
    let (t, subgroups, store) = launch.resolve(gpu, s, Kernel::Forward)?;
    let t = &t;
    t.validate(Kernel::Forward)?;
    check_len(x, s.input_len(), "conv2d x")?;
    check_len(w, s.weight_len(), "conv2d w")?;
    check_len(b, s.out_channels, "conv2d b")?;
    check_len(y, s.output_len(), "conv2d y")?;
    let store = store.fitting(
        gpu,
        &[
            activation_quads(s.batch, s.in_channels, s.in_h, s.in_w, s.padding, s.padding),
            weight_quads(s, false),
        ],
    );
    let xp = pack_activation(
        gpu,
        store,
        x,
        s.batch,
        s.in_channels,
        s.in_h,
        s.in_w,
        s.padding,
        s.padding,
    )?;
    let wp = pack_weight(gpu, store, s, w, false)?;
    let positions = s.batch * s.out_h() * s.out_w();
    let blocks = positions.div_ceil((t.wg * t.tn) as usize);
    let (ci4, co4) = (quads(s.in_channels), quads(s.out_channels));
    let g = grid(gpu, blocks, co4.div_ceil(t.tm4 as usize))?;
    let words = ConvFwdParams {
        dims: s.dims(),
        grid_x: g[0],
        leaky: leaky as u32,
        ci4: ci4 as u32,
        co4: co4 as u32,
        _p0: 0,
    };
    if subgroups {
        check_shared_loads(gpu, t)?;
    }
    let variant = conv2d_kernels::forward(store, subgroups);
    let spec = t
        .spec(gpu, variant, "conv2d_fwd", store)?
        .with("SLOPE", super::elementwise::LEAKY_SLOPE as f64);
    let bindings = [
        xp.packed.binding(),
        wp.packed.binding(),
        Binding::Buffer(b),
        Binding::Buffer(y),
    ];
    let conv = gpu
        .dispatch_bindings(&spec, &words, &bindings, g)?
        .with_flops(s.flops_forward());
    let kept = PackedActivation::of(&xp, store, s.padding, s.padding);
    Ok((vec![xp.dispatch, wp.dispatch, conv], kept))
}

/// dx = conv2d's input gradient from dz, the gradient of the
/// pre-activation. Overwrites dx.
pub fn backward_data(
    gpu: &Gpu,
    s: &Conv2dShape,
    dz: &Buffer,
    w: &Buffer,
    dx: &Buffer,
    launch: &Launch,
) -> Result<Vec<Dispatch>> {
    backward_data_keeping_gradient(gpu, s, dz, w, dx, launch).map(|(d, _)| d)
}

/// [`backward_data`], also handing out its packed dz for the weight gradient.
fn backward_data_keeping_gradient(
    gpu: &Gpu,
    s: &Conv2dShape,
    dz: &Buffer,
    w: &Buffer,
    dx: &Buffer,
    launch: &Launch,
) -> Result<(Vec<Dispatch>, PackedActivation)> {
    s.validate()?;
    let (t, subgroups, store) = launch.resolve(gpu, s, Kernel::BackwardData)?;
    let t = &t;
    t.validate(Kernel::BackwardData)?;
    check_len(dz, s.output_len(), "conv2d dz")?;
    check_len(w, s.weight_len(), "conv2d w")?;
    check_len(dx, s.input_len(), "conv2d dx")?;
    // A zero border of Kh rows / Kw columns covers every tap (see the kernel).
    let dz_quads = activation_quads(
        s.batch,
        s.out_channels,
        s.out_h(),
        s.out_w(),
        s.kernel_h,
        s.kernel_w,
    );
    let store = store.fitting(gpu, &[dz_quads, weight_quads(s, true)]);
    let dzp = pack_activation(
        gpu,
        store,
        dz,
        s.batch,
        s.out_channels,
        s.out_h(),
        s.out_w(),
        s.kernel_h,
        s.kernel_w,
    )?;
    let wp = pack_weight(gpu, store, s, w, true)?;
    // The largest phase (0, 0) has ceil(H/s) x ceil(W/s) positions.
    let positions = s.batch * s.in_h.div_ceil(s.stride) * s.in_w.div_ceil(s.stride);
    let blocks = positions.div_ceil((t.wg * t.tn) as usize);
    let (ci4, co4) = (quads(s.in_channels), quads(s.out_channels));
    let ci_blocks = ci4.div_ceil(t.tm4 as usize);
    let g = grid(gpu, blocks, ci_blocks * s.stride * s.stride)?;
    let words = ConvBwdDataParams {
        dims: s.dims(),
        grid_x: g[0],
        ci_blocks: ci_blocks as u32,
        ci4: ci4 as u32,
        co4: co4 as u32,
        _p0: 0,
    };
    if subgroups {
        check_shared_loads(gpu, t)?;
    }
    let variant = conv2d_kernels::backward_data(store, subgroups);
    let spec = t.spec(gpu, variant, "conv2d_bwd_data", store)?;
    let conv = gpu
        .dispatch_bindings(
            &spec,
            &words,
            &[
                dzp.packed.binding(),
                wp.packed.binding(),
                Binding::Buffer(dx),
            ],
            g,
        )?
        .with_flops(s.flops_forward());
    let kept = PackedActivation::of(&dzp, store, s.kernel_h, s.kernel_w);
    Ok((vec![dzp.dispatch, wp.dispatch, conv], kept))
}

/// A layer's whole backward from dz: dx where wanted, then dw (overwritten;
/// pass scratch when unwanted) and db where wanted (a layer without a bias
/// has none to compute). The weight gradient reads
/// the backward-data kernel's packed dz and, where given, the forward's
/// packed input ([`forward_keeping_input`]) instead of packing its own.
#[allow(clippy::too_many_arguments)]
pub fn backward(
    gpu: &Gpu,
    s: &Conv2dShape,
    x: &Buffer,
    x_packed: Option<&PackedActivation>,
    w: &Buffer,
    dz: &Buffer,
    dx: Option<&Buffer>,
    dw: &Buffer,
    db: Option<&Buffer>,
) -> Result<Vec<Dispatch>> {
    let mut out = Vec::new();
    let mut dz_packed = None;
    if let Some(dx) = dx {
        let (d, p) = backward_data_keeping_gradient(gpu, s, dz, w, dx, &Launch::TUNED)?;
        out.extend(d);
        dz_packed = Some(p);
    }
    out.extend(backward_weight_reusing(
        gpu,
        s,
        x,
        dz,
        dw,
        db,
        &Launch::TUNED,
        x_packed,
        dz_packed.as_ref(),
    )?);
    Ok(out)
}

/// dw, db = conv2d's weight and bias gradients from x and dz. Overwrites both.
#[allow(clippy::too_many_arguments)]
pub fn backward_weight(
    gpu: &Gpu,
    s: &Conv2dShape,
    x: &Buffer,
    dz: &Buffer,
    dw: &Buffer,
    db: &Buffer,
    launch: &Launch,
) -> Result<Vec<Dispatch>> {
    backward_weight_reusing(gpu, s, x, dz, dw, Some(db), launch, None, None)
}

/// Split-K factor: enough workgroups to keep every core busy, while each
/// split still sums a few hundred positions.
pub fn choose_splits(s: &Conv2dShape, base_workgroups: usize) -> usize {
    const TARGET_WORKGROUPS: usize = 64;
    const MIN_POSITIONS_PER_SPLIT: usize = 256;
    let rows = s.batch * s.out_h();
    let max_by_length = (rows * s.out_w() / MIN_POSITIONS_PER_SPLIT).max(1);
    TARGET_WORKGROUPS
        .div_ceil(base_workgroups.max(1))
        .clamp(1, max_by_length.min(rows))
}

/// The weight gradient (and the bias gradient where `db` is given), reading
/// `x_packed` and `dz_packed` where given (and in the store this kernel
/// chooses) instead of packing its own copies.
#[allow(clippy::too_many_arguments)]
fn backward_weight_reusing(
    gpu: &Gpu,
    s: &Conv2dShape,
    x: &Buffer,
    dz: &Buffer,
    dw: &Buffer,
    db: Option<&Buffer>,
    launch: &Launch,
    x_packed: Option<&PackedActivation>,
    dz_packed: Option<&PackedActivation>,
) -> Result<Vec<Dispatch>> {
    s.validate()?;
    let (t, subgroups, store) = launch.resolve(gpu, s, Kernel::BackwardWeight)?;
    let t = &t;
    t.validate(Kernel::BackwardWeight)?;
    check_len(x, s.input_len(), "conv2d x")?;
    check_len(dz, s.output_len(), "conv2d dz")?;
    check_len(dw, s.weight_len(), "conv2d dw")?;
    let x_quads = activation_quads(s.batch, s.in_channels, s.in_h, s.in_w, s.padding, s.padding);
    let store = store.fitting(
        gpu,
        &[
            x_quads,
            activation_quads(s.batch, s.out_channels, s.out_h(), s.out_w(), 0, 0),
        ],
    );
    let mut out = Vec::new();
    let reuse = |p: Option<&PackedActivation>| p.filter(|p| p.store == store).cloned();
    let xp = match reuse(x_packed).filter(|p| (p.pad_h, p.pad_w) == (s.padding, s.padding)) {
        Some(p) => p,
        None => {
            let p = pack_activation(
                gpu,
                store,
                x,
                s.batch,
                s.in_channels,
                s.in_h,
                s.in_w,
                s.padding,
                s.padding,
            )?;
            let kept = PackedActivation::of(&p, store, s.padding, s.padding);
            out.push(p.dispatch);
            kept
        }
    };
    let dzp = match reuse(dz_packed) {
        Some(p) => p,
        None => {
            let p = pack_activation(
                gpu,
                store,
                dz,
                s.batch,
                s.out_channels,
                s.out_h(),
                s.out_w(),
                0,
                0,
            )?;
            let kept = PackedActivation::of(&p, store, 0, 0);
            out.push(p.dispatch);
            kept
        }
    };
    let (ci4, co4) = (quads(s.in_channels), quads(s.out_channels));
    let cols = s.kernel_h * s.kernel_w * ci4;
    let blocks = cols.div_ceil((t.wg * t.tn) as usize);
    let co_blocks = co4.div_ceil(t.tm4 as usize);
    let rows = s.batch * s.out_h();
    let wanted = if t.splits == 0 {
        choose_splits(s, blocks * co_blocks)
    } else {
        (t.splits as usize).min(rows)
    };
    let rows_per_split = rows.div_ceil(wanted);
    let splits = rows.div_ceil(rows_per_split);
    let g = grid(gpu, blocks, co_blocks * splits)?;
    let words = ConvBwdWeightParams {
        dims: s.dims(),
        grid_x: g[0],
        co_blocks: co_blocks as u32,
        rows_per_split: rows_per_split as u32,
        ci4: ci4 as u32,
        co4: co4 as u32,
        dz_pad_h: dzp.pad_h as u32,
        dz_pad_w: dzp.pad_w as u32,
        _p0: [0; 2],
    };
    if subgroups {
        check_shared_loads(gpu, t)?;
    }
    let variant = conv2d_kernels::backward_weight(store, subgroups);
    let spec = t.spec(gpu, variant, "conv2d_bwd_weight", store)?;
    let (xq, dzq) = (xp.packed.binding(), dzp.packed.binding());
    if splits == 1 {
        out.push(
            gpu.dispatch_bindings(&spec, &words, &[xq, dzq, Binding::Buffer(dw)], g)?
                .with_flops(s.flops_forward()),
        );
    } else {
        let len = s.weight_len();
        gpu.check_buffer_bytes(
            (splits * len * 4) as u64,
            "conv2d: the split-K partial weight gradients",
        )?;
        let partials = gpu.storage_buffer("uvo.conv2d.split_k", (splits * len * 4) as u64);
        out.push(
            gpu.dispatch_bindings(&spec, &words, &[xq, dzq, Binding::Buffer(&partials)], g)?
                .with_flops(s.flops_forward()),
        );
        let rspec = KernelSpec::new(
            "conv2d_bwd_weight_reduce",
            BWD_WEIGHT_REDUCE_WGSL,
            "conv2d_bwd_weight_reduce",
        )
        .with("WG", t.wg as f64);
        let rg = grid(gpu, len.div_ceil(t.wg as usize), 1)?;
        out.push(gpu.dispatch(
            &rspec,
            &WeightReduceParams {
                len: len as u32,
                splits: splits as u32,
                grid_x: rg[0],
                _p0: 0,
            },
            &[&partials, dw],
            rg,
        )?);
    }
    if let Some(db) = db {
        out.push(bias_gradient(
            gpu,
            s.batch,
            s.out_channels,
            s.out_h() * s.out_w(),
            dz,
            db,
        )?);
    }
    Ok(out)
}

/// `db[c] = sum over (n, position) of dz[n, c, position]` for dz `[batch,
/// channels, plane]`: the bias gradient of conv2d, and of the transposed
/// convolution built on it. Overwrites db.
pub fn bias_gradient(
    gpu: &Gpu,
    batch: usize,
    channels: usize,
    plane: usize,
    dz: &Buffer,
    db: &Buffer,
) -> Result<Dispatch> {
    check_len(dz, batch * channels * plane, "conv2d dz")?;
    check_len(db, channels, "conv2d db")?;
    let bg = grid(gpu, channels, 1)?;
    ensure!(
        bg[1] == 1,
        "conv2d: {channels} output channels exceed the adapter's grid"
    );
    let bspec = KernelSpec::new("conv2d_bwd_bias", BWD_BIAS_WGSL, "conv2d_bwd_bias")
        .with("BIAS_WG", tree_workgroup(gpu, 64) as f64);
    gpu.dispatch(
        &bspec,
        &BiasParams {
            batch: batch as u32,
            cout: channels as u32,
            plane: plane as u32,
            _p0: 0,
        },
        &[dz, db],
        bg,
    )
}
