// Split-K epilogue of conv2d_bwd_weight.wgsl.
// dw[e] = sum over splits of partials[split, e], in split order.
override WG: u32 = 64u;

struct ReduceParams { len: u32, splits: u32, grid_x: u32, _p0: u32 }
@group(0) @binding(0) var<uniform> rp: ReduceParams;
@group(0) @binding(1) var<storage, read> partials: array<f32>;
@group(0) @binding(2) var<storage, read_write> dw: array<f32>;

@compute @workgroup_size(WG)
fn conv2d_bwd_weight_reduce(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let e = (wid.x + wid.y * rp.grid_x) * WG + lid;
    if (e >= rp.len) {
        return;
    }
    var s = 0.0;
    for (var k = 0u; k < rp.splits; k++) {
        s += partials[k * rp.len + e];
    }
    dw[e] = s;
}
