// Per-step optimizer scalars, one invocation: step += 1, learning rate from
// the schedule (linear warm-up, then cosine decay to final_fraction * lr at
// total_steps, constant after; total_steps = 0 keeps it constant), global
// gradient norm and clip scale, Adam bias corrections.
//
// scalars: [0] step (an integer held exactly as f32 up to 2^24), [1] lr,
// [2] clip scale, [3] global gradient norm (before clipping),
// [4] 1 - beta1^step, [5] 1 - beta2^step, [6] 1 when this step is skipped.
//
// A gradient whose global norm is not finite (NaN or infinite anywhere) skips
// the step: the counter stays, [6] = 1, and the update kernels (and the batch
// norm running statistics) leave every parameter and moment as it was. So a
// training step can run forward, loss, backward and update in one submit and
// still never apply a non-finite gradient.

struct Params {
    count: u32,          // gradient tensors (partials)
    warmup_steps: u32,
    total_steps: u32,
    _p0: u32,
    lr: f32,
    final_fraction: f32,
    clip_norm: f32,      // <= 0: no clipping
    beta1: f32,
    beta2: f32,
    _p1: u32, _p2: u32, _p3: u32,
}
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> partials: array<f32>;
@group(0) @binding(2) var<storage, read_write> scalars: array<f32>;

const PI: f32 = 3.14159265358979;

@compute @workgroup_size(1)
fn begin_step() {
    var total = 0.0;
    for (var i = 0u; i < params.count; i = i + 1u) {
        total = total + partials[i];
    }
    let norm = sqrt(total);
    scalars[3] = norm;
    // All exponent bits set: infinite or NaN (a bit test, which fast-math cannot fold away).
    if ((bitcast<u32>(norm) & 0x7f800000u) == 0x7f800000u) {
        scalars[6] = 1.0;
        return;
    }
    scalars[6] = 0.0;
    let step = scalars[0] + 1.0;
    scalars[0] = step;
    var lr = params.lr;
    let warm = f32(params.warmup_steps);
    if (params.warmup_steps > 0u && step < warm) {
        lr = params.lr * step / warm;
    } else if (params.total_steps > params.warmup_steps) {
        let span = f32(params.total_steps - params.warmup_steps);
        let progress = min((step - warm) / span, 1.0);
        let lo = params.lr * params.final_fraction;
        lr = lo + (params.lr - lo) * 0.5 * (1.0 + cos(PI * progress));
    }
    scalars[1] = lr;
    var scale = 1.0;
    if (params.clip_norm > 0.0 && norm > params.clip_norm) {
        scale = params.clip_norm / (norm + 1e-6);
    }
    scalars[2] = scale;
    scalars[4] = 1.0 - pow(params.beta1, step);
    scalars[5] = 1.0 - pow(params.beta2, step);
}
