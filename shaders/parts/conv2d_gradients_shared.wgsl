// The weight gradient's output-gradient quads shared across a subgroup of at
// least 8 lanes: for a group of 8 / TM4 positions of a row, lane l loads
// quad (l mod TM4) of position l / TM4 once, and every lane takes the quad it
// needs from the lane that holds it. On lavapipe a storage or texture load is
// far dearer than a register shuffle.

fn gradient_group() -> u32 {
    return 8u / TM4;
}

fn own_gradient_quad(dzrow: u32, ox0: u32, dq: vec4<u32>, sl: u32) -> vec4<f32> {
    let lane = sl & 7u;
    // With TM4 = 3 the last two lanes repeat a quad of the last position.
    let u = min(lane / TM4, gradient_group() - 1u);
    let ox = min(ox0 + u, p.ow - 1u);
    return load_dzp(dzrow + ox * p.co4 + dq[lane % TM4]);
}

fn gradient_quad(dpix: u32, q: u32, u: u32, i: u32, own: vec4<f32>) -> vec4<f32> {
    return subgroupShuffle(own, u * TM4 + i);
}
