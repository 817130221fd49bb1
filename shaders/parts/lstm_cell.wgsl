// The LSTM cell (PyTorch gate order i, f, g, o) shared by the step kernels
// (shaders/lstm_forward*.wgsl, lstm_backward*.wgsl), which differ only in
// where the recurrent weights and the state they multiply come from.

struct Params { batch: u32, steps: u32, hidden: u32, t: u32 }
@group(0) @binding(0) var<uniform> params: Params;

override WG: u32 = 64u;

fn sigmoid(v: f32) -> f32 { return 1.0 / (1.0 + exp(-v)); }

// tanh without exp overflow for large |v| (e^{2v} / e^{2v} would be inf/inf).
fn tanh_stable(v: f32) -> f32 {
    let e = exp(-2.0 * abs(v));
    return sign(v) * (1.0 - e) / (1.0 + e);
}

// The linear invocation index over a grid split into rows (kernel::grid_1d).
fn linear_id(wid: vec3<u32>, nwg: vec3<u32>, lid: vec3<u32>) -> u32 {
    return (wid.x + wid.y * nwg.x) * WG + lid.x;
}

// One cell update from the gates' pre-activations: the activated gates
// (i, f, g, o), the new cell state c and output h.
struct Cell { gates: vec4<f32>, c: f32, h: f32 }

fn cell_forward(pre: vec4<f32>, c_prev: f32) -> Cell {
    let i = sigmoid(pre.x);
    let f = sigmoid(pre.y);
    let g = tanh_stable(pre.z);
    let o = sigmoid(pre.w);
    let c = f * c_prev + i * g;
    return Cell(vec4<f32>(i, f, g, o), c, o * tanh_stable(c));
}

// Backprop through one cell: the pre-activation gate gradients and the
// gradient reaching c_{t-1}, from dL/dh_t (dh), dL/dc_t carried from step
// t+1 (dc_next), the saved activated gates and c_{t-1}.
struct CellGrad { dgates: vec4<f32>, dc_prev: f32 }

fn cell_backward(dh: f32, dc_next: f32, gates: vec4<f32>, cp: f32) -> CellGrad {
    let i = gates.x;
    let f = gates.y;
    let g = gates.z;
    let o = gates.w;
    let tc = tanh_stable(f * cp + i * g);
    let dc = dc_next + dh * o * (1.0 - tc * tc);
    let d = vec4<f32>(
        dc * g * i * (1.0 - i),
        dc * cp * f * (1.0 - f),
        dc * i * (1.0 - g * g),
        dh * tc * o * (1.0 - o),
    );
    return CellGrad(d, dc * f);
}
