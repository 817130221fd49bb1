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

// Each entry point reads its own block at binding 0 (the host's
// PackActivationParams and PackWeightParams in ops::conv2d).
struct ActivationPack {
    batch: u32, channels: u32, h: u32, w: u32,
    pad_h: u32, pad_w: u32, hp: u32, wp: u32,
    c4: u32, _p0: u32, _p1: u32, _p2: u32,
}
struct WeightPack {
    cout: u32, cin: u32, kh: u32, kw: u32,
    rows_p: u32, c4: u32, swap: u32, total: u32,
    grid_x: u32, _p0: u32, _p1: u32, _p2: u32,
}

@group(0) @binding(0) var<uniform> pa: ActivationPack;
@group(0) @binding(0) var<uniform> pw: WeightPack;
@group(0) @binding(1) var<storage, read> src: array<f32>;

override WG: u32 = 64u;

// dst[((n * hp + y) * wp + x) * c4 + q] = src[n, 4q..4q+3, y - pad_h, x - pad_w],
// zero outside the image or past the last channel. The grid is (row
// quads / WG, hp, batch), so that only (x, q) is divided out per lane (an
// integer division is scalar on a CPU adapter's SIMD lanes).
@compute @workgroup_size(WG)
fn pack_activation(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let channels = pa.channels;
    let h = pa.h;
    let w = pa.w;
    let hp = pa.hp;
    let wp = pa.wp;
    let c4 = pa.c4;
    let r = wid.x * WG + lid;
    if (r >= wp * c4) {
        return;
    }
    let y = wid.y;
    let n = wid.z;
    let o = (n * hp + y) * wp * c4 + r;
    let q = r % c4;
    let x = r / c4;
    let iy = i32(y) - i32(pa.pad_h);
    let ix = i32(x) - i32(pa.pad_w);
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
    let o = (wid.x + wid.y * pw.grid_x) * WG + lid;
    if (o >= pw.total) {
        return;
    }
    let cout = pw.cout;
    let cin = pw.cin;
    let kk = pw.kh * pw.kw;
    let rows_p = pw.rows_p;
    let c4 = pw.c4;
    let swap = pw.swap != 0u;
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
