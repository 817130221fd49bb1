// The LSTM forward step of (b, j): the input projection plus the recurrent
// product W_hh h_{t-1} for the four gates, the cell update, the saved gates
// and states, the output. Step t reads its h_{t-1} and c_{t-1} from row t
// of h_prev / c_prev (row 0: the initial state) and writes row t + 1. The
// variant files (shaders/lstm_forward*.wgsl) declare the buffers and give
// `recurrent_product(b, j, hp, start)` (start + W_hh h_{t-1}, in k order:
// where W_hh and h_{t-1} are read from) and
// `pass_h(idx, h)` (h_t for the next step where a variant carries it
// outside h_prev).

fn lstm_step_body(idx: u32) {
    let h = params.hidden;
    if (idx >= params.batch * h) { return; }
    let b = idx / h;
    let j = idx % h;
    let row = b * params.steps + params.t;
    let hp = row * h;
    let xp = row * 4u * h + j;
    let projected = vec4<f32>(xproj[xp], xproj[xp + h], xproj[xp + 2u * h], xproj[xp + 3u * h]);
    let pre = recurrent_product(b, j, hp, projected);
    let cell = cell_forward(pre, c_prev[hp + j]);
    let gb = row * 4u * h;
    gates[gb + j] = cell.gates.x;
    gates[gb + h + j] = cell.gates.y;
    gates[gb + 2u * h + j] = cell.gates.z;
    gates[gb + 3u * h + j] = cell.gates.w;
    y[hp + j] = cell.h;
    pass_h(idx, cell.h);
    if (params.t + 1u < params.steps) {
        h_prev[hp + h + j] = cell.h;
        c_prev[hp + h + j] = cell.c;
    } else {
        h_last[b * h + j] = cell.h;
        c_last[b * h + j] = cell.c;
    }
}
