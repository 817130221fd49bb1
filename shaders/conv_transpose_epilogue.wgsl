// Epilogue of the transposed convolution, whose sums the conv2d
// backward-data kernel computes: y = act(y + b[c]) in place over y
// [N, C, plane]; act = LeakyReLU(slope) when `leaky`. A separate pass
// because the backward-data kernel has no bias (conv2d's input gradient
// never needs one), and it is cheap next to the sums.

struct Params { n: u32, row_threads: u32, plane: u32, channels: u32, has_bias: u32, leaky: u32, slope: f32, _pad: u32 }

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read_write> y: array<f32>;
// A one-value stand-in when there is no bias.
@group(0) @binding(2) var<storage, read> b: array<f32>;

override WG: u32 = 256u;

@compute @workgroup_size(WG)
fn bias_leaky(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * p.row_threads;
    if (i >= p.n) { return; }
    var v = y[i];
    if (p.has_bias != 0u) { v += b[(i / p.plane) % p.channels]; }
    if (p.leaky != 0u) { v = select(p.slope * v, v, v > 0.0); }
    y[i] = v;
}
