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
// Per position an invocation needs TM4 quads of the packed gradient (4*TM4
// output channels, the same for the whole workgroup) and makes TN vec4 loads
// of the padded packed input (4 input channels of one tap each, per lane, no
// bounds checks), and does 16*TM4*TN FMAs into 4*TM4*TN vec4 accumulators,
// one array per output channel (a loop over channel blocks kept them out of
// registers on lavapipe, as in the forward).
//
// The gradient quads come through parts/conv2d_gradients_*.wgsl: loaded by
// every lane, or, on subgroups of 8 lanes, once per lane for a group of
// 8 / TM4 positions and handed round with subgroupShuffle (same values in
// the same order, so the same sums).
//
// This is the body; the kernels are its variants
// (shaders/conv2d_bwd_weight*.wgsl), which say where the packed operands live
// and how the gradient quads are loaded.

struct Params {
    batch: u32, cin: u32, h: u32, w: u32,
    cout: u32, kh: u32, kw: u32, stride: u32,
    pad: u32, oh: u32, ow: u32, grid_x: u32,
    co_blocks: u32, rows_per_split: u32, ci4: u32, co4: u32,
    // The zero border of the packed gradient: none where this kernel packs
    // it, Kh / Kw where it reads the backward-data kernel's copy.
    dz_pad_h: u32, dz_pad_w: u32, _p0: u32, _p1: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
// Binding 1: xp, [N][H + 2 pad][W + 2 pad][ci4] channel quads (load_xp);
// binding 2: dzp, [N][Ho + 2 dz_pad_h][Wo + 2 dz_pad_w][co4] channel quads (load_dzp).
@group(0) @binding(3) var<storage, read_write> out: array<f32>;

override WG: u32 = 64u;
// Output-channel quads per invocation: 1 to 4.
override TM4: u32 = 2u;
// Columns (tap, input-channel quad) per invocation (<= MAX_TN), WG apart.
override TN: u32 = 2u;

const MAX_TN: u32 = 4u;

// acc0..acc3[j] += g.x * x[j], ..., g.w * x[j]: one gradient quad (4
// output channels) times the TN input quads of one position.
fn fma_gradient_quad(
    acc0: ptr<function, array<vec4<f32>, MAX_TN>>,
    acc1: ptr<function, array<vec4<f32>, MAX_TN>>,
    acc2: ptr<function, array<vec4<f32>, MAX_TN>>,
    acc3: ptr<function, array<vec4<f32>, MAX_TN>>,
    g: vec4<f32>,
    xv: ptr<function, array<vec4<f32>, MAX_TN>>,
) {
    for (var j = 0u; j < TN; j++) {
        let x = (*xv)[j];
        (*acc0)[j] = fma(vec4<f32>(g.x), x, (*acc0)[j]);
        (*acc1)[j] = fma(vec4<f32>(g.y), x, (*acc1)[j]);
        (*acc2)[j] = fma(vec4<f32>(g.z), x, (*acc2)[j]);
        (*acc3)[j] = fma(vec4<f32>(g.w), x, (*acc3)[j]);
    }
}

// sl: the lane's index in its subgroup (0 where subgroups are not used).
fn conv2d_bwd_weight_body(wid: vec3<u32>, lid: u32, sl: u32) {
    let kk = p.kh * p.kw;
    let cols = kk * p.ci4;
    let hpad = p.h + 2u * p.pad;
    let wpad = p.w + 2u * p.pad;
    let hq = p.oh + 2u * p.dz_pad_h;
    let wq = p.ow + 2u * p.dz_pad_w;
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
    let dq = block_quads(q40, p.co4);

    // aC[j]: output channel 4 * q40 + C of column j over its 4 input
    // channels; bC, cC, dC the same for the second to fourth channel quads.
    var a0: array<vec4<f32>, MAX_TN>;
    var a1: array<vec4<f32>, MAX_TN>;
    var a2: array<vec4<f32>, MAX_TN>;
    var a3: array<vec4<f32>, MAX_TN>;
    var b0: array<vec4<f32>, MAX_TN>;
    var b1: array<vec4<f32>, MAX_TN>;
    var b2: array<vec4<f32>, MAX_TN>;
    var b3: array<vec4<f32>, MAX_TN>;
    var c0: array<vec4<f32>, MAX_TN>;
    var c1: array<vec4<f32>, MAX_TN>;
    var c2: array<vec4<f32>, MAX_TN>;
    var c3: array<vec4<f32>, MAX_TN>;
    var d0: array<vec4<f32>, MAX_TN>;
    var d1: array<vec4<f32>, MAX_TN>;
    var d2: array<vec4<f32>, MAX_TN>;
    var d3: array<vec4<f32>, MAX_TN>;
    var xv: array<vec4<f32>, MAX_TN>;
    for (var row = r0; row < r1; row++) {
        let n = row / p.oh;
        let oy = row - n * p.oh;
        let xrow = (n * hpad + oy * p.stride) * wpad * p.ci4;
        let dzrow = ((n * hq + oy + p.dz_pad_h) * wq + p.dz_pad_w) * p.co4;
        let group = gradient_group();
        for (var ox0 = 0u; ox0 < p.ow; ox0 += group) {
            let own = own_gradient_quad(dzrow, ox0, dq, sl);
            for (var u = 0u; u < group; u++) {
                let ox = ox0 + u;
                if (ox < p.ow) {
                    let xpix = xrow + ox * p.stride * p.ci4;
                    for (var j = 0u; j < TN; j++) {
                        xv[j] = load_xp(xpix + xoff[j]);
                    }
                    let dpix = dzrow + ox * p.co4;
                    fma_gradient_quad(&a0, &a1, &a2, &a3, gradient_quad(dpix, dq.x, u, 0u, own), &xv);
                    if (TM4 > 1u) {
                        fma_gradient_quad(&b0, &b1, &b2, &b3, gradient_quad(dpix, dq.y, u, 1u, own), &xv);
                    }
                    if (TM4 > 2u) {
                        fma_gradient_quad(&c0, &c1, &c2, &c3, gradient_quad(dpix, dq.z, u, 2u, own), &xv);
                    }
                    if (TM4 > 3u) {
                        fma_gradient_quad(&d0, &d1, &d2, &d3, gradient_quad(dpix, dq.w, u, 3u, own), &xv);
                    }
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
                        var v = pick_block(i, a0[j], b0[j], c0[j], d0[j]);
                        if (c == 1u) { v = pick_block(i, a1[j], b1[j], c1[j], d1[j]); }
                        if (c == 2u) { v = pick_block(i, a2[j], b2[j], c2[j], d2[j]); }
                        if (c == 3u) { v = pick_block(i, a3[j], b3[j], c3[j], d3[j]); }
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
