// The register blocks of the conv2d kernels: four channels x TN columns,
// one array per block (the weight gradient's per channel).

// The four weight quads of one block at one tap and reduction quad, and
// what one lane loads of them where a subgroup shares the loads
// (parts/conv2d_weights_*.wgsl).
struct WeightQuads { q0: vec4<f32>, q1: vec4<f32>, q2: vec4<f32>, q3: vec4<f32> }
struct OwnQuads { lo: vec4<f32>, hi: vec4<f32> }

// One block's multiply-adds over the 4 reduction channels of one tap:
// acc[j] += w.q0 * v[j].x + ... + w.q3 * v[j].w.
fn fma_block(
    acc: ptr<function, array<vec4<f32>, MAX_TN>>,
    w: WeightQuads,
    v: ptr<function, array<vec4<f32>, MAX_TN>>,
) {
    for (var j = 0u; j < TN; j++) {
        let x = (*v)[j];
        var a = (*acc)[j];
        a = fma(w.q0, vec4<f32>(x.x), a);
        a = fma(w.q1, vec4<f32>(x.y), a);
        a = fma(w.q2, vec4<f32>(x.z), a);
        a = fma(w.q3, vec4<f32>(x.w), a);
        (*acc)[j] = a;
    }
}

// Block i's value among the four (i < TM4 is a constant after unrolling).
fn pick_block(i: u32, a0: vec4<f32>, a1: vec4<f32>, a2: vec4<f32>, a3: vec4<f32>) -> vec4<f32> {
    return select(select(a0, a1, i == 1u), select(a2, a3, i == 3u), i >= 2u);
}

// The first quad of each of up to four blocks from quad q40, clamped to the
// last of `quads` (a partial tile reads valid memory and stores nothing).
fn block_quads(q40: u32, quads: u32) -> vec4<u32> {
    let last = quads - 1u;
    return vec4<u32>(min(q40, last), min(q40 + 1u, last), min(q40 + 2u, last), min(q40 + 3u, last));
}
