// What one load costs on this adapter, by the path it takes (examples/
// load_paths.rs times each entry point): every invocation makes K dependent
// loads whose address differs per lane (or, for `*_shared_address`, is the
// same for the whole workgroup), with one FMA each, so the time per load is
// the path's cost. `conv_*` is a convolution's inner step (8 per-lane vec4
// loads and 4 shared ones per 128 multiply-adds) with its operands in a
// storage buffer or in a texture.

@group(0) @binding(1) var<storage, read> vec4s: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> floats: array<f32>;
@group(0) @binding(3) var texels: texture_2d<f32>;
@group(0) @binding(4) var<uniform> constants: array<vec4<f32>, 4096>;
@group(0) @binding(5) var<storage, read_write> out: array<vec4<f32>>;

var<workgroup> shared_vec4s: array<vec4<f32>, 1024>;

override K: u32 = 512u;
// Every table holds 65536 quads (4096 for the uniform block), 256 x 256 texels.
const MASK: u32 = 65535u;

fn next(i: u32) -> u32 {
    return (i + 13u) & MASK;
}

fn texel(i: u32) -> vec4<f32> {
    return textureLoad(texels, vec2<u32>(i & 255u, i >> 8u), 0);
}

@compute @workgroup_size(64)
fn no_load(@builtin(global_invocation_id) g: vec3<u32>) {
    var acc = vec4<f32>(f32(g.x));
    var i = g.x * 7u;
    for (var k = 0u; k < K; k++) {
        i = next(i);
        acc = fma(vec4<f32>(f32(i)), acc, vec4<f32>(1.0));
    }
    out[g.x] = acc;
}

@compute @workgroup_size(64)
fn storage_f32(@builtin(global_invocation_id) g: vec3<u32>) {
    var acc = vec4<f32>(0.0);
    var i = g.x * 7u;
    for (var k = 0u; k < K; k++) {
        i = next(i);
        acc = fma(vec4<f32>(floats[i]), acc, vec4<f32>(1.0));
    }
    out[g.x] = acc;
}

@compute @workgroup_size(64)
fn storage_vec4(@builtin(global_invocation_id) g: vec3<u32>) {
    var acc = vec4<f32>(0.0);
    var i = g.x * 7u;
    for (var k = 0u; k < K; k++) {
        i = next(i);
        acc = fma(vec4s[i], acc, vec4<f32>(1.0));
    }
    out[g.x] = acc;
}

@compute @workgroup_size(64)
fn storage_vec4_shared_address(@builtin(global_invocation_id) g: vec3<u32>, @builtin(workgroup_id) w: vec3<u32>) {
    var acc = vec4<f32>(0.0);
    var i = w.x * 7u;
    for (var k = 0u; k < K; k++) {
        i = next(i);
        acc = fma(vec4s[i], acc, vec4<f32>(1.0));
    }
    out[g.x] = acc;
}

@compute @workgroup_size(64)
fn workgroup_vec4(@builtin(global_invocation_id) g: vec3<u32>, @builtin(local_invocation_index) l: u32) {
    for (var j = l; j < 1024u; j += 64u) {
        shared_vec4s[j] = vec4s[j];
    }
    workgroupBarrier();
    var acc = vec4<f32>(0.0);
    var i = g.x * 7u;
    for (var k = 0u; k < K; k++) {
        i = next(i);
        acc = fma(shared_vec4s[i & 1023u], acc, vec4<f32>(1.0));
    }
    out[g.x] = acc;
}

@compute @workgroup_size(64)
fn uniform_vec4(@builtin(global_invocation_id) g: vec3<u32>) {
    var acc = vec4<f32>(0.0);
    var i = g.x * 7u;
    for (var k = 0u; k < K; k++) {
        i = next(i);
        acc = fma(constants[i & 4095u], acc, vec4<f32>(1.0));
    }
    out[g.x] = acc;
}

@compute @workgroup_size(64)
fn texture_vec4(@builtin(global_invocation_id) g: vec3<u32>) {
    var acc = vec4<f32>(0.0);
    var i = g.x * 7u;
    for (var k = 0u; k < K; k++) {
        i = next(i);
        acc = fma(texel(i), acc, vec4<f32>(1.0));
    }
    out[g.x] = acc;
}

@compute @workgroup_size(64)
fn conv_storage(@builtin(global_invocation_id) g: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    var acc: array<vec4<f32>, 8>;
    var xv: array<vec4<f32>, 8>;
    for (var k = 0u; k < K / 8u; k++) {
        for (var j = 0u; j < 8u; j++) {
            xv[j] = vec4s[(g.x * 3u + j * 4099u + k * 64u) & MASK];
        }
        let wb = (wid.x * 16u + k * 4u) & MASK;
        let w0 = vec4s[wb];
        let w1 = vec4s[(wb + 1u) & MASK];
        let w2 = vec4s[(wb + 2u) & MASK];
        let w3 = vec4s[(wb + 3u) & MASK];
        for (var j = 0u; j < 8u; j++) {
            acc[j] = fma(w0, vec4<f32>(xv[j].x), acc[j]);
            acc[j] = fma(w1, vec4<f32>(xv[j].y), acc[j]);
            acc[j] = fma(w2, vec4<f32>(xv[j].z), acc[j]);
            acc[j] = fma(w3, vec4<f32>(xv[j].w), acc[j]);
        }
    }
    var s = vec4<f32>(0.0);
    for (var j = 0u; j < 8u; j++) {
        s += acc[j];
    }
    out[g.x] = s;
}

@compute @workgroup_size(64)
fn conv_texture(@builtin(global_invocation_id) g: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    var acc: array<vec4<f32>, 8>;
    var xv: array<vec4<f32>, 8>;
    for (var k = 0u; k < K / 8u; k++) {
        for (var j = 0u; j < 8u; j++) {
            xv[j] = texel((g.x * 3u + j * 4099u + k * 64u) & MASK);
        }
        let wb = (wid.x * 16u + k * 4u) & MASK;
        let w0 = texel(wb);
        let w1 = texel((wb + 1u) & MASK);
        let w2 = texel((wb + 2u) & MASK);
        let w3 = texel((wb + 3u) & MASK);
        for (var j = 0u; j < 8u; j++) {
            acc[j] = fma(w0, vec4<f32>(xv[j].x), acc[j]);
            acc[j] = fma(w1, vec4<f32>(xv[j].y), acc[j]);
            acc[j] = fma(w2, vec4<f32>(xv[j].z), acc[j]);
            acc[j] = fma(w3, vec4<f32>(xv[j].w), acc[j]);
        }
    }
    var s = vec4<f32>(0.0);
    for (var j = 0u; j < 8u; j++) {
        s += acc[j];
    }
    out[g.x] = s;
}
