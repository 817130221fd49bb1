// The adapter's FMA ceiling: every invocation runs independent chains of
// fused multiply-adds on values that stay near 1 (no overflow, no
// denormals), with no memory traffic inside the loop. CHAINS accumulators
// hide the FMA latency; the multiplier and addend come from the uniform
// block so the compiler cannot fold the loop away.

struct Params { iterations: u32, grid_x: u32, m: f32, c: f32 }

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read_write> sink: array<f32>;

override WG: u32 = 64u;

@compute @workgroup_size(WG)
fn fma_probe(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let g = (wid.x + wid.y * p.grid_x) * WG + lid;
    let seed = f32(lid) * 1e-3;
    var a0 = vec4<f32>(0.1 + seed, 0.2, 0.3, 0.4);
    var a1 = vec4<f32>(0.5, 0.6 + seed, 0.7, 0.8);
    let m = vec4<f32>(p.m);
    let c = vec4<f32>(p.c);
    // 8 FMAs per chain step (2 x vec4), unrolled 4 times: 32 FMAs = 64 flops.
    for (var i = 0u; i < p.iterations; i++) {
        a0 = fma(a0, m, c);
        a1 = fma(a1, m, c);
        a0 = fma(a0, m, c);
        a1 = fma(a1, m, c);
        a0 = fma(a0, m, c);
        a1 = fma(a1, m, c);
        a0 = fma(a0, m, c);
        a1 = fma(a1, m, c);
    }
    let s = a0 + a1;
    sink[g] = s.x + s.y + s.z + s.w;
}
