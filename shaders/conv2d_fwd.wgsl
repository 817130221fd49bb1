// conv2d forward, NCHW, as an implicit GEMM: rows = output channels, columns =
// output positions (n, oh, ow), reduction = (ci, kh, kw), with the input patch
// gathered on the fly (no im2col buffer). Bias + optional LeakyReLU(0.1) fused
// into the epilogue.
//
// Each invocation owns TM output channels x TN output positions (register
// blocking). The TM channels are the same for the whole workgroup, so every
// weight load has a workgroup-uniform address: software rasterisers such as
// lavapipe then issue one scalar load + broadcast instead of a per-lane gather,
// and only the input value is a per-lane load. No workgroup memory, no
// barriers (on lavapipe they cost more than they save).

struct Params {
    batch: u32, cin: u32, h: u32, w: u32,
    cout: u32, kh: u32, kw: u32, stride: u32,
    pad: u32, oh: u32, ow: u32, grid_x: u32,
    leaky: u32, _p0: u32, _p1: u32, _p2: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> wt: array<f32>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read_write> y: array<f32>;

// Invocations per workgroup.
override WG: u32 = 64u;
// Output channels per invocation (<= MAX_TM).
override TM: u32 = 8u;
// Output positions per invocation (<= MAX_TN), WG apart so that neighbouring
// lanes read neighbouring inputs.
override TN: u32 = 1u;

// Private arrays need constant sizes; loops run to TM / TN only, so after
// specialisation the unused slots are dead.
const MAX_TM: u32 = 16u;
const MAX_TN: u32 = 4u;

@compute @workgroup_size(WG)
fn conv2d_fwd(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let plane = p.oh * p.ow;
    let positions = p.batch * plane;
    let hw = p.h * p.w;
    let ksize = p.cin * p.kh * p.kw;
    let block = wid.x + wid.y * p.grid_x;
    let co0 = wid.z * TM;

    // Per position: where its receptive field starts in x.
    var pos: array<u32, MAX_TN>;
    var row0: array<i32, MAX_TN>;
    var col0: array<i32, MAX_TN>;
    var base: array<i32, MAX_TN>;
    for (var j = 0u; j < TN; j++) {
        let q = (block * TN + j) * WG + lid;
        pos[j] = q;
        let qc = min(q, positions - 1u);
        let n = qc / plane;
        let r = qc - n * plane;
        let oy = r / p.ow;
        let ox = r - oy * p.ow;
        row0[j] = i32(oy * p.stride) - i32(p.pad);
        col0[j] = i32(ox * p.stride) - i32(p.pad);
        base[j] = i32(n * p.cin * hw) + row0[j] * i32(p.w) + col0[j];
    }
    // Weight row offsets, clamped so a partial channel tile still reads valid memory.
    var wrow: array<u32, MAX_TM>;
    for (var i = 0u; i < TM; i++) {
        wrow[i] = min(co0 + i, p.cout - 1u) * ksize;
    }

    var acc: array<f32, 64>; // MAX_TM * MAX_TN
    var v: array<f32, MAX_TN>;
    var rowok: array<bool, MAX_TN>;
    var k = 0u;
    for (var ci = 0u; ci < p.cin; ci++) {
        for (var ky = 0u; ky < p.kh; ky++) {
            for (var j = 0u; j < TN; j++) {
                rowok[j] = u32(row0[j] + i32(ky)) < p.h;
            }
            let off = i32(ci * hw + ky * p.w);
            for (var kx = 0u; kx < p.kw; kx++) {
                for (var j = 0u; j < TN; j++) {
                    let ok = rowok[j] && u32(col0[j] + i32(kx)) < p.w;
                    let idx = select(0u, u32(base[j] + off + i32(kx)), ok);
                    v[j] = select(0.0, x[idx], ok);
                }
                for (var i = 0u; i < TM; i++) {
                    let wv = wt[wrow[i] + k];
                    for (var j = 0u; j < TN; j++) {
                        acc[i * MAX_TN + j] = fma(wv, v[j], acc[i * MAX_TN + j]);
                    }
                }
                k++;
            }
        }
    }

    for (var i = 0u; i < TM; i++) {
        let co = co0 + i;
        if (co < p.cout) {
            let b = bias[co];
            for (var j = 0u; j < TN; j++) {
                let q = pos[j];
                if (q < positions) {
                    let n = q / plane;
                    let r = q - n * plane;
                    var o = acc[i * MAX_TN + j] + b;
                    if (p.leaky != 0u) {
                        o = select(o, 0.1 * o, o < 0.0);
                    }
                    y[(n * p.cout + co) * plane + r] = o;
                }
            }
        }
    }
}
