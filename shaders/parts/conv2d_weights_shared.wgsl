// Weight quads shared across a subgroup of at least 8 lanes: lane l loads
// quad (l & 3) of block (l & 7) / 4 (`lo`) and, with more than two blocks,
// of block 2 + (l & 7) / 4 (`hi`), once, and every lane takes the quads
// from the lanes that hold them. On lavapipe a storage load is a loop over
// the SIMD lanes, a broadcast a register shuffle. (The broadcast lane must
// be a constant, hence one function per block.)

fn own_weight_quads(bases: vec4<u32>, wrow: u32, sl: u32) -> OwnQuads {
    let second = (sl & 7u) >= 4u;
    let quad = wrow + (sl & 3u);
    var own = OwnQuads(load_wp(select(bases.x, bases.y, second) + quad), vec4<f32>(0.0));
    if (TM4 > 2u) {
        own.hi = load_wp(select(bases.z, bases.w, second) + quad);
    }
    return own;
}

fn weight_quads_0(bases: vec4<u32>, wrow: u32, own: OwnQuads) -> WeightQuads {
    return WeightQuads(
        subgroupBroadcast(own.lo, 0u),
        subgroupBroadcast(own.lo, 1u),
        subgroupBroadcast(own.lo, 2u),
        subgroupBroadcast(own.lo, 3u),
    );
}

fn weight_quads_1(bases: vec4<u32>, wrow: u32, own: OwnQuads) -> WeightQuads {
    return WeightQuads(
        subgroupBroadcast(own.lo, 4u),
        subgroupBroadcast(own.lo, 5u),
        subgroupBroadcast(own.lo, 6u),
        subgroupBroadcast(own.lo, 7u),
    );
}

fn weight_quads_2(bases: vec4<u32>, wrow: u32, own: OwnQuads) -> WeightQuads {
    return WeightQuads(
        subgroupBroadcast(own.hi, 0u),
        subgroupBroadcast(own.hi, 1u),
        subgroupBroadcast(own.hi, 2u),
        subgroupBroadcast(own.hi, 3u),
    );
}

fn weight_quads_3(bases: vec4<u32>, wrow: u32, own: OwnQuads) -> WeightQuads {
    return WeightQuads(
        subgroupBroadcast(own.hi, 4u),
        subgroupBroadcast(own.hi, 5u),
        subgroupBroadcast(own.hi, 6u),
        subgroupBroadcast(own.hi, 7u),
    );
}
