// One step of LSTM backprop through time for (b, j), t = T-1 down to 0:
// the pre-activation gate gradients of step t from dL/dh_t (dy plus, but at
// the last step, the gradient through step t+1's gates) and dL/dc_t carried
// down. The variant files (shaders/lstm_backward*.wgsl) declare the
// buffers and give `recurrent_gradient(b, j, row)` (W_hh^T dgates_{t+1} at
// (b, j): where W_hh and step t+1's gate gradients are read from) and
// `pass_dgates(idx, d)` (for the next step where a variant carries them
// outside dgates).

fn lstm_step_backward_body(idx: u32) {
    let h = params.hidden;
    if (idx >= params.batch * h) { return; }
    let b = idx / h;
    let j = idx % h;
    let row = b * params.steps + params.t;
    var dh = dy[row * h + j];
    if (params.t + 1u == params.steps) {
        dh = dh + dh_carry[idx];
    } else {
        dh = dh + recurrent_gradient(b, j, row);
    }
    let gb = row * 4u * h;
    let saved = vec4<f32>(gates[gb + j], gates[gb + h + j], gates[gb + 2u * h + j], gates[gb + 3u * h + j]);
    let grad = cell_backward(dh, dc_carry[idx], saved, c_prev[row * h + j]);
    dgates[gb + j] = grad.dgates.x;
    dgates[gb + h + j] = grad.dgates.y;
    dgates[gb + 2u * h + j] = grad.dgates.z;
    dgates[gb + 3u * h + j] = grad.dgates.w;
    pass_dgates(idx, grad.dgates);
    dc_carry[idx] = grad.dc_prev;
}
