// Copies a block of channels between two NCHW tensors of one batch size:
//   dst[n, dst_c0 + c, h, w] = src[n, src_c0 + c, h, w]
// for c < channels, h < dst_h, w < dst_w, with zero where (h, w) falls
// outside src (h >= src_h or w >= src_w). One kernel serves channel
// concatenation (forward: each input into its channel range; backward: each
// range back out) and the top-left crop (forward: the window; backward: the
// window's gradient, zero-padded back to the input's size). Every dst
// element of the block is written, so nothing needs clearing first.

struct Params {
    total: u32,
    row_threads: u32,
    channels: u32,
    _pad: u32,
    dst_c: u32,
    dst_c0: u32,
    dst_h: u32,
    dst_w: u32,
    src_c: u32,
    src_c0: u32,
    src_h: u32,
    src_w: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;

override WG: u32 = 256u;

@compute @workgroup_size(WG)
fn place_block(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * p.row_threads;
    if (i >= p.total) { return; }
    let w = i % p.dst_w;
    let rest = i / p.dst_w;
    let h = rest % p.dst_h;
    let nc = rest / p.dst_h;
    let c = nc % p.channels;
    let n = nc / p.channels;
    var v = 0.0;
    if (h < p.src_h && w < p.src_w) {
        v = src[((n * p.src_c + p.src_c0 + c) * p.src_h + h) * p.src_w + w];
    }
    dst[((n * p.dst_c + p.dst_c0 + c) * p.dst_h + h) * p.dst_w + w] = v;
}
