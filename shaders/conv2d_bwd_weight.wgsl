// conv2d backward to the weights and bias, NCHW.
//
// dw[co, (ci, kh, kw)] = sum over (n, oh, ow) of dz[n, co, oh, ow] *
// x[n, ci, oh*s - pad + kh, ow*s - pad + kw]: an implicit GEMM whose reduction
// runs over every output position of the batch, which is long, so it is split
// (split-K): grid z slice `split` sums its own range of (n, oh) rows into
// partials[split], and `conv2d_bwd_weight_reduce` adds the partials in a fixed
// order (deterministic, no float atomics). With one split the first kernel
// writes dw directly.
//
// Each invocation owns TM output channels (shared by the workgroup, so the dz
// loads are uniform) x TN weight columns (per-lane input gathers).

struct Params {
    batch: u32, cin: u32, h: u32, w: u32,
    cout: u32, kh: u32, kw: u32, stride: u32,
    pad: u32, oh: u32, ow: u32, grid_x: u32,
    co_blocks: u32, rows_per_split: u32, splits: u32, _p0: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> dz: array<f32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;

override WG: u32 = 64u;
override TM: u32 = 8u;
override TN: u32 = 1u;

const MAX_TM: u32 = 16u;
const MAX_TN: u32 = 4u;

@compute @workgroup_size(WG)
fn conv2d_bwd_weight(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let kk = p.kh * p.kw;
    let cols = p.cin * kk;
    let hw = p.h * p.w;
    let oplane = p.oh * p.ow;
    let co0 = (wid.z % p.co_blocks) * TM;
    let split = wid.z / p.co_blocks;
    let block = wid.x + wid.y * p.grid_x;
    let rows = p.batch * p.oh;
    let r0 = min(split * p.rows_per_split, rows);
    let r1 = min(r0 + p.rows_per_split, rows);

    var col: array<u32, MAX_TN>;
    var ky: array<i32, MAX_TN>; // kh - pad
    var kx: array<i32, MAX_TN>; // kw - pad
    var xoff: array<i32, MAX_TN>; // x index of (n=0, ci, kh - pad, kw - pad)
    for (var j = 0u; j < TN; j++) {
        let c = (block * TN + j) * WG + lid;
        col[j] = c;
        let cc = min(c, cols - 1u);
        let ci = cc / kk;
        let r = cc - ci * kk;
        let a = r / p.kw;
        ky[j] = i32(a) - i32(p.pad);
        kx[j] = i32(r - a * p.kw) - i32(p.pad);
        xoff[j] = i32(ci * hw) + ky[j] * i32(p.w) + kx[j];
    }
    var dzrow: array<u32, MAX_TM>;
    for (var i = 0u; i < TM; i++) {
        dzrow[i] = min(co0 + i, p.cout - 1u) * oplane;
    }

    var acc: array<f32, 64>;
    var v: array<f32, MAX_TN>;
    var rowok: array<bool, MAX_TN>;
    for (var row = r0; row < r1; row++) {
        let n = row / p.oh;
        let oy = row - n * p.oh;
        let iy0 = i32(oy * p.stride);
        let xbase = i32(n * p.cin * hw) + iy0 * i32(p.w);
        let dzbase = n * p.cout * oplane + oy * p.ow;
        for (var j = 0u; j < TN; j++) {
            rowok[j] = u32(iy0 + ky[j]) < p.h;
        }
        for (var ox = 0u; ox < p.ow; ox++) {
            let ix0 = i32(ox * p.stride);
            for (var j = 0u; j < TN; j++) {
                let ok = rowok[j] && u32(ix0 + kx[j]) < p.w;
                let idx = select(0u, u32(xbase + ix0 + xoff[j]), ok);
                v[j] = select(0.0, x[idx], ok);
            }
            for (var i = 0u; i < TM; i++) {
                let g = dz[dzbase + dzrow[i] + ox];
                for (var j = 0u; j < TN; j++) {
                    acc[i * MAX_TN + j] = fma(g, v[j], acc[i * MAX_TN + j]);
                }
            }
        }
    }

    let dst = split * p.cout * cols;
    for (var i = 0u; i < TM; i++) {
        let co = co0 + i;
        if (co < p.cout) {
            for (var j = 0u; j < TN; j++) {
                if (col[j] < cols) {
                    out[dst + co * cols + col[j]] = acc[i * MAX_TN + j];
                }
            }
        }
    }
}
