// Weight quads shared across a subgroup of at least 8 lanes: lane l loads
// quad (l & 3) of the first block (l & 7 < 4) or of the second, once, and
// every lane takes the eight from the lanes that hold them. On lavapipe a
// storage load is a loop over the SIMD lanes, a broadcast a register shuffle.

struct WeightQuads { q0: vec4<f32>, q1: vec4<f32>, q2: vec4<f32>, q3: vec4<f32> }

fn own_weight_quad(base0: u32, base1: u32, wrow: u32, sl: u32) -> vec4<f32> {
    return load_wp(select(base0, base1, (sl & 7u) >= 4u) + wrow + (sl & 3u));
}

fn first_weight_quads(base: u32, wrow: u32, mine: vec4<f32>) -> WeightQuads {
    return WeightQuads(
        subgroupBroadcast(mine, 0u),
        subgroupBroadcast(mine, 1u),
        subgroupBroadcast(mine, 2u),
        subgroupBroadcast(mine, 3u),
    );
}

fn second_weight_quads(base: u32, wrow: u32, mine: vec4<f32>) -> WeightQuads {
    return WeightQuads(
        subgroupBroadcast(mine, 4u),
        subgroupBroadcast(mine, 5u),
        subgroupBroadcast(mine, 6u),
        subgroupBroadcast(mine, 7u),
    );
}
