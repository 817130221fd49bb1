// conv2d backward to the weights over packed operands (see
// conv2d_pack.wgsl).
//
// dw[co, ci, kh, kw] = sum over (n, oh, ow) of dz[n, co, oh, ow] *
// x[n, ci, oh*s - pad + kh, ow*s - pad + kw]: an implicit GEMM with rows =
// output channels, columns = (tap, input-channel quad), and a reduction over
// every output position of the batch, which is long, so it is split
// (split-K): grid z slice `split` sums its own range of (n, oh) rows into
// partials[split], and `conv2d_bwd_weight_reduce` adds the partials in a
// fixed order (deterministic, no float atomics). With one split this kernel
// writes dw directly.
//
// Per position an invocation makes TM4 vec4 loads of the packed gradient
// (4*TM4 output channels, one address per workgroup) and TN vec4 loads of the
// padded packed input (4 input channels of one tap each, per lane, no bounds
// checks) and does 16*TM4*TN FMAs into 4*TM4*TN vec4 accumulators; the two
// channel-quad blocks are written out, as in the forward.
//
// This is the body; the kernels are its variants
// (shaders/conv2d_bwd_weight*.wgsl), which say where the packed operands live.

struct Params {
    batch: u32, cin: u32, h: u32, w: u32,
    cout: u32, kh: u32, kw: u32, stride: u32,
    pad: u32, oh: u32, ow: u32, grid_x: u32,
    co_blocks: u32, rows_per_split: u32, ci4: u32, co4: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
// Binding 1: xp, [N][H + 2 pad][W + 2 pad][ci4] channel quads (load_xp);
// binding 2: dzp, [N][Ho][Wo][co4] channel quads (load_dzp).
@group(0) @binding(3) var<storage, read_write> out: array<f32>;

override WG: u32 = 64u;
// Output-channel quads per invocation: 1 or 2.
override TM4: u32 = 2u;
// Columns (tap, input-channel quad) per invocation (<= MAX_TN), WG apart.
override TN: u32 = 2u;

const MAX_TN: u32 = 4u;

@compute @workgroup_size(WG)
fn conv2d_bwd_weight(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let kk = p.kh * p.kw;
    let cols = kk * p.ci4;
    let hpad = p.h + 2u * p.pad;
    let wpad = p.w + 2u * p.pad;
    let q40 = (wid.z % p.co_blocks) * TM4;
    let split = wid.z / p.co_blocks;
    let block = wid.x + wid.y * p.grid_x;
    let rows = p.batch * p.oh;
    let r0 = min(split * p.rows_per_split, rows);
    let r1 = min(r0 + p.rows_per_split, rows);

    var col: array<u32, MAX_TN>;
    var xoff: array<u32, MAX_TN>;
    for (var j = 0u; j < TN; j++) {
        let c = (block * TN + j) * WG + lid;
        col[j] = c;
        let cc = min(c, cols - 1u);
        let tap = cc / p.ci4;
        let q = cc - tap * p.ci4;
        let ky = tap / p.kw;
        let kx = tap - ky * p.kw;
        xoff[j] = (ky * wpad + kx) * p.ci4 + q;
    }
    let d0 = min(q40, p.co4 - 1u);
    let d1 = min(q40 + 1u, p.co4 - 1u);

    // aC[j]: output channel 4 * q40 + C of column j, over its 4 input
    // channels; bC[j] the same for the second channel quad. (One array per
    // channel, indexed by the column only, keeps them in registers.)
    var a0: array<vec4<f32>, MAX_TN>;
    var a1: array<vec4<f32>, MAX_TN>;
    var a2: array<vec4<f32>, MAX_TN>;
    var a3: array<vec4<f32>, MAX_TN>;
    var b0: array<vec4<f32>, MAX_TN>;
    var b1: array<vec4<f32>, MAX_TN>;
    var b2: array<vec4<f32>, MAX_TN>;
    var b3: array<vec4<f32>, MAX_TN>;
    var xv: array<vec4<f32>, MAX_TN>;
    for (var row = r0; row < r1; row++) {
        let n = row / p.oh;
        let oy = row - n * p.oh;
        let xrow = (n * hpad + oy * p.stride) * wpad * p.ci4;
        let dzrow = (n * p.oh + oy) * p.ow * p.co4;
        for (var ox = 0u; ox < p.ow; ox++) {
            let xpix = xrow + ox * p.stride * p.ci4;
            for (var j = 0u; j < TN; j++) {
                xv[j] = load_xp(xpix + xoff[j]);
            }
            let dpix = dzrow + ox * p.co4;
            let g = load_dzp(dpix + d0);
            for (var j = 0u; j < TN; j++) {
                a0[j] = fma(vec4<f32>(g.x), xv[j], a0[j]);
                a1[j] = fma(vec4<f32>(g.y), xv[j], a1[j]);
                a2[j] = fma(vec4<f32>(g.z), xv[j], a2[j]);
                a3[j] = fma(vec4<f32>(g.w), xv[j], a3[j]);
            }
            if (TM4 > 1u) {
                let h = load_dzp(dpix + d1);
                for (var j = 0u; j < TN; j++) {
                    b0[j] = fma(vec4<f32>(h.x), xv[j], b0[j]);
                    b1[j] = fma(vec4<f32>(h.y), xv[j], b1[j]);
                    b2[j] = fma(vec4<f32>(h.z), xv[j], b2[j]);
                    b3[j] = fma(vec4<f32>(h.w), xv[j], b3[j]);
                }
            }
        }
    }

    let dst = split * p.cout * p.cin * kk;
    for (var i = 0u; i < TM4; i++) {
        for (var c = 0u; c < 4u; c++) {
            let co = 4u * (q40 + i) + c;
            if (co < p.cout) {
                for (var j = 0u; j < TN; j++) {
                    if (col[j] < cols) {
                        let tap = col[j] / p.ci4;
                        let q = col[j] - tap * p.ci4;
                        var v = select(a0[j], b0[j], i == 1u);
                        if (c == 1u) { v = select(a1[j], b1[j], i == 1u); }
                        if (c == 2u) { v = select(a2[j], b2[j], i == 1u); }
                        if (c == 3u) { v = select(a3[j], b3[j], i == 1u); }
                        for (var e = 0u; e < 4u; e++) {
                            let ci = 4u * q + e;
                            if (ci < p.cin) {
                                out[dst + (co * p.cin + ci) * kk + tap] = v[e];
                            }
                        }
                    }
                }
            }
        }
    }
}
