// Repacking for the conv2d kernels, run at the start of each conv dispatch
// list. On software adapters such as lavapipe every storage-buffer load costs
// about the same whatever its width or uniformity, so the GEMM kernels want
// few, wide loads: activations become zero-padded NHWC with channels in vec4
// quads (one vec4 load = 4 channels of one pixel, no bounds checks, padding
// already in memory), and weights become [tap][row][col quad] so that one
// vec4 load gives 4 output (or input) channels of one tap, with the weights
// of one channel quad contiguous (the GEMM walks them in order).
//
// This is the body; the kernels are its variants (shaders/conv2d_pack*.wgsl),
// which say where the packed copies go (store_dst, binding 2).

struct Params {
    // pack_activation: batch, channels, h, w, pad_top, pad_left, hp, wp, c4
    // pack_weight:     cout,  cin,      kh, kw, rows_p,  c4,      swap, -, -
    a: u32, b: u32, c: u32, d: u32,
    e: u32, f: u32, g: u32, h: u32,
    i: u32, total: u32, grid_x: u32, _p0: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;

override WG: u32 = 64u;

// dst[((n * hp + y) * wp + x) * c4 + q] = src[n, 4q..4q+3, y - pad_top, x - pad_left],
// zero outside the image or past the last channel. The grid is (row
// quads / WG, hp, batch), so that only (x, q) is divided out per lane (an
// integer division is scalar on a CPU adapter's SIMD lanes).
@compute @workgroup_size(WG)
fn pack_activation(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let channels = p.b;
    let h = p.c;
    let w = p.d;
    let hp = p.g;
    let wp = p.h;
    let c4 = p.i;
    let r = wid.x * WG + lid;
    if (r >= wp * c4) {
        return;
    }
    let y = wid.y;
    let n = wid.z;
    let o = (n * hp + y) * wp * c4 + r;
    let q = r % c4;
    let x = r / c4;
    let iy = i32(y) - i32(p.e);
    let ix = i32(x) - i32(p.f);
    var v = vec4<f32>(0.0);
    if (u32(iy) < h && u32(ix) < w) {
        let base = (n * channels) * h * w + u32(iy) * w + u32(ix);
        for (var k = 0u; k < 4u; k++) {
            let ch = 4u * q + k;
            if (ch < channels) {
                v[k] = src[base + ch * h * w];
            }
        }
    }
    store_dst(o, v);
}

// Weights [Co, Ci, Kh, Kw] to dst[(q * taps + tap) * rows_p + r] = the 4
// entries (r, 4q..4q+3), where (r, c) = (ci, co) (forward) or (co, ci)
// (backward to the input, swap = 1); zero past the last row or column.
@compute @workgroup_size(WG)
fn pack_weight(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let o = (wid.x + wid.y * p.grid_x) * WG + lid;
    if (o >= p.total) {
        return;
    }
    let cout = p.a;
    let cin = p.b;
    let kk = p.c * p.d;
    let rows_p = p.e;
    let c4 = p.f;
    let swap = p.g != 0u;
    let r = o % rows_p;
    let t = o / rows_p;
    let tap = t % kk;
    let q = t / kk;
    let rows = select(cin, cout, swap);
    let cols = select(cout, cin, swap);
    var v = vec4<f32>(0.0);
    if (r < rows) {
        for (var k = 0u; k < 4u; k++) {
            let c = 4u * q + k;
            if (c < cols) {
                let co = select(c, r, swap);
                let ci = select(r, c, swap);
                v[k] = src[(co * cin + ci) * kk + tap];
            }
        }
    }
    store_dst(o, v);
}
