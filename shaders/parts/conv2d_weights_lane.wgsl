// Weight quads as every lane loads them: four consecutive quads from
// `base + wrow` (the same address for the whole workgroup).

struct WeightQuads { q0: vec4<f32>, q1: vec4<f32>, q2: vec4<f32>, q3: vec4<f32> }

// Nothing to share: the lane loads all it uses itself.
fn own_weight_quad(base0: u32, base1: u32, wrow: u32, sl: u32) -> vec4<f32> {
    return vec4<f32>(0.0);
}

fn first_weight_quads(base: u32, wrow: u32, mine: vec4<f32>) -> WeightQuads {
    return WeightQuads(
        load_wp(base + wrow),
        load_wp(base + wrow + 1u),
        load_wp(base + wrow + 2u),
        load_wp(base + wrow + 3u),
    );
}

fn second_weight_quads(base: u32, wrow: u32, mine: vec4<f32>) -> WeightQuads {
    return first_weight_quads(base, wrow, mine);
}
