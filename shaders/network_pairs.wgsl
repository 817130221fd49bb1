// Stacks consecutive frames on channels: images [B, T+1, 3, H, W] ->
// pairs [B*T, 6, H, W], pair (b, t) = frame t (channels 0-2), frame t+1
// (channels 3-5), so step t sees the motion from frame t to frame t+1.

struct Params { batch: u32, steps: u32, plane: u32, row_threads: u32 }
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> images: array<f32>;
@group(0) @binding(2) var<storage, read_write> pairs: array<f32>;

override WG: u32 = 256u;

@compute @workgroup_size(WG)
fn frame_pairs(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * params.row_threads;
    let per_pair = 6u * params.plane;
    if (i >= params.batch * params.steps * per_pair) { return; }
    let pair = i / per_pair;
    let rest = i % per_pair;
    let c = rest / params.plane;
    let p = rest % params.plane;
    let b = pair / params.steps;
    let t = pair % params.steps;
    let frame = b * (params.steps + 1u) + t + c / 3u;
    pairs[i] = images[(frame * 3u + c % 3u) * params.plane + p];
}
