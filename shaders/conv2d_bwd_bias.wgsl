// conv2d backward to the bias (deterministic fixed-shape reduction).
//
// db[co] = sum over (n, oh, ow) of dz[n, co, oh, ow]; one workgroup per
// channel, each lane a strided partial sum, then a fixed-shape tree.
struct BiasParams { batch: u32, cout: u32, plane: u32, _p0: u32 }
@group(0) @binding(0) var<uniform> bp: BiasParams;
@group(0) @binding(1) var<storage, read> gz: array<f32>;
@group(0) @binding(2) var<storage, read_write> db: array<f32>;

// A power of two <= MAX_BIAS_WG (ops::conv2d::bias_gradient chooses it).
override BIAS_WG: u32 = 64u;
const MAX_BIAS_WG: u32 = 64u;
var<workgroup> bias_part: array<f32, MAX_BIAS_WG>;

@compute @workgroup_size(BIAS_WG)
fn conv2d_bwd_bias(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let co = wid.x;
    let total = bp.batch * bp.plane;
    var s = 0.0;
    for (var q = lid; q < total; q += BIAS_WG) {
        let n = q / bp.plane;
        let r = q - n * bp.plane;
        s += gz[(n * bp.cout + co) * bp.plane + r];
    }
    bias_part[lid] = s;
    workgroupBarrier();
    for (var half = BIAS_WG / 2u; half > 0u; half /= 2u) {
        if (lid < half) {
            bias_part[lid] += bias_part[lid + half];
        }
        workgroupBarrier();
    }
    if (lid == 0u) {
        db[co] = bias_part[0];
    }
}
