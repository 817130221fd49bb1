// One LSTM layer, batch-first [B, T, .], PyTorch gate order i, f, g, o.
// Per time step ONE dispatch: the recurrent product W_hh h_{t-1} for the
// four gates of (b, j) fused with the gate activations and the cell update
// (the input projection of all steps comes before, in one GEMM). The
// backward walks the steps in reverse with the saved gates and c_{t-1}.

struct Params { batch: u32, steps: u32, hidden: u32, t: u32 }
@group(0) @binding(0) var<uniform> params: Params;

override WG: u32 = 64u;

fn sigmoid(v: f32) -> f32 { return 1.0 / (1.0 + exp(-v)); }

// tanh without exp overflow for large |v| (e^{2v} / e^{2v} would be inf/inf).
fn tanh_stable(v: f32) -> f32 {
    let e = exp(-2.0 * abs(v));
    return sign(v) * (1.0 - e) / (1.0 + e);
}

fn linear_id(wid: vec3<u32>, nwg: vec3<u32>, lid: vec3<u32>) -> u32 {
    return (wid.x + wid.y * nwg.x) * WG + lid.x;
}
