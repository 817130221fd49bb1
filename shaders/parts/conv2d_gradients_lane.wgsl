// The weight gradient's output-gradient quads as every lane loads them: the
// quad of block i at position dpix (the same address for the whole
// workgroup), one position at a time.

fn gradient_group() -> u32 {
    return 1u;
}

// Nothing to share: the lane loads all it uses itself.
fn own_gradient_quad(dzrow: u32, ox0: u32, dq: vec4<u32>, sl: u32) -> vec4<f32> {
    return vec4<f32>(0.0);
}

fn gradient_quad(dpix: u32, q: u32, u: u32, i: u32, own: vec4<f32>) -> vec4<f32> {
    return load_dzp(dpix + q);
}
