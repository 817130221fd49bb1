// Global average pooling over the spatial plane of NCHW tensors:
// y[n, c] = mean over (h, w) of x[n, c, h, w]. Each plane is summed in a
// fixed order by one invocation (planes are small: H*W of a feature map).

struct Params { planes: u32, plane_size: u32, row_threads: u32, _pad: u32 }

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;

override WG: u32 = 64u;

@compute @workgroup_size(WG)
fn global_avg_pool(@builtin(global_invocation_id) gid: vec3<u32>) {
    let plane = gid.x + gid.y * p.row_threads;
    if (plane >= p.planes) { return; }
    var s = 0.0;
    let base = plane * p.plane_size;
    for (var i = 0u; i < p.plane_size; i++) { s += src[base + i]; }
    dst[plane] = s / f32(p.plane_size);
}

// dx[n, c, h, w] = dy[n, c] / (H * W); src = dy, dst = dx (overwritten).
@compute @workgroup_size(WG)
fn global_avg_pool_bwd(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * p.row_threads;
    if (i >= p.planes * p.plane_size) { return; }
    dst[i] = src[i / p.plane_size] / f32(p.plane_size);
}
