// Weight quads as every lane loads them: four consecutive quads of channel
// block k from `bases[k] + wrow` (the same address for the whole workgroup).

// Nothing to share: the lane loads all it uses itself.
fn own_weight_quads(bases: vec4<u32>, wrow: u32, sl: u32) -> OwnQuads {
    return OwnQuads(vec4<f32>(0.0), vec4<f32>(0.0));
}

fn lane_weight_quads(base: u32, wrow: u32) -> WeightQuads {
    return WeightQuads(
        load_wp(base + wrow),
        load_wp(base + wrow + 1u),
        load_wp(base + wrow + 2u),
        load_wp(base + wrow + 3u),
    );
}

fn weight_quads_0(bases: vec4<u32>, wrow: u32, own: OwnQuads) -> WeightQuads {
    return lane_weight_quads(bases.x, wrow);
}

fn weight_quads_1(bases: vec4<u32>, wrow: u32, own: OwnQuads) -> WeightQuads {
    return lane_weight_quads(bases.y, wrow);
}

fn weight_quads_2(bases: vec4<u32>, wrow: u32, own: OwnQuads) -> WeightQuads {
    return lane_weight_quads(bases.z, wrow);
}

fn weight_quads_3(bases: vec4<u32>, wrow: u32, own: OwnQuads) -> WeightQuads {
    return lane_weight_quads(bases.w, wrow);
}
