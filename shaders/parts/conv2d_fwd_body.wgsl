// conv2d forward as an implicit GEMM over packed operands (see
// conv2d_pack.wgsl): rows = output channels, columns = output positions
// (n, oh, ow), reduction = (kh, kw, ci). Bias + optional LeakyReLU(0.1) are
// fused into the epilogue, which writes y in NCHW.
//
// Each invocation owns 4*TM4 output channels x TN positions (register
// blocking). Per tap and input-channel quad it makes TN vec4 loads of the
// packed input (per lane) and 4*TM4 vec4 loads of the packed weights (the
// same address for the whole workgroup) and does 16*TM4*TN FMAs: on lavapipe
// loads, not FMAs, are the cost, so the tile is as large as the registers
// allow (see conv2d::default_tiles). The padded input needs no bounds checks
// in the loop. No workgroup memory, no barriers (on lavapipe they cost more
// than they save).
//
// The channel-quad blocks are separate arrays (acc .. acc3), each with its
// own call of fma_block (parts/conv2d_blocks.wgsl), rather than one array
// looped over: a loop over them kept the accumulators out of registers on
// lavapipe (measured 10x slower); `TM4 > k` is a constant, so the unused
// blocks vanish.
//
// This is the body; the kernels are its variants (shaders/conv2d_fwd*.wgsl),
// each naming its parts on its first line: where the packed operands live
// (load_xp, load_wp over storage buffers or textures) and how the weight
// quads are loaded (parts/conv2d_weights_*.wgsl: by every lane, or once per
// lane of a subgroup and broadcast), plus the entry point.

struct Params {
    batch: u32, cin: u32, h: u32, w: u32,
    cout: u32, kh: u32, kw: u32, stride: u32,
    pad: u32, oh: u32, ow: u32, grid_x: u32,
    leaky: u32, ci4: u32, co4: u32, _p0: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
// Binding 1: xp, [N][H + 2 pad][W + 2 pad][ci4] channel quads (load_xp);
// binding 2: wp, [co4][Kh * Kw][4 ci4] output-channel quads (load_wp).
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read_write> y: array<f32>;

override WG: u32 = 64u;
// Output-channel quads per invocation: 1 to 4.
override TM4: u32 = 2u;
// Output positions per invocation (<= MAX_TN), WG apart.
override TN: u32 = 8u;
// Input-channel quads per reduction chunk.
override CHUNK: u32 = 8u;
// The LeakyReLU slope of the fused activation, set from `ops::elementwise::LEAKY_SLOPE`.
override SLOPE: f32;

// Private arrays need constant sizes; loops run to TM4 / TN only, so after
// specialisation the unused slots are dead.
const MAX_TN: u32 = 16u;

// sl: the lane's index in its subgroup (0 where subgroups are not used).
fn conv2d_fwd_body(wid: vec3<u32>, lid: u32, sl: u32) {
    let plane = p.oh * p.ow;
    let positions = p.batch * plane;
    let hp = p.h + 2u * p.pad;
    let wpad = p.w + 2u * p.pad;
    let block = wid.x + wid.y * p.grid_x;
    let q40 = wid.z * TM4;

    var pos: array<u32, MAX_TN>;
    var xbase: array<u32, MAX_TN>;
    for (var j = 0u; j < TN; j++) {
        let q = (block * TN + j) * WG + lid;
        pos[j] = q;
        let qc = min(q, positions - 1u);
        let n = qc / plane;
        let r = qc - n * plane;
        let oy = r / p.ow;
        let ox = r - oy * p.ow;
        xbase[j] = ((n * hp + oy * p.stride) * wpad + ox * p.stride) * p.ci4;
    }
    // Start of each channel quad's weights (clamped: a partial tile reads
    // valid memory and stores nothing).
    let taps = p.kh * p.kw;
    let rows_p = 4u * p.ci4;
    let wq = block_quads(q40, p.co4) * (taps * rows_p);

    var acc: array<vec4<f32>, MAX_TN>;
    var acc1: array<vec4<f32>, MAX_TN>;
    var acc2: array<vec4<f32>, MAX_TN>;
    var acc3: array<vec4<f32>, MAX_TN>;
    var xv: array<vec4<f32>, MAX_TN>;
    // The reduction runs over chunks of CHUNK channel quads, all taps of a
    // chunk before the next, so the input pixels a workgroup reads stay in
    // cache across its taps (wide layers otherwise stream from memory).
    for (var cb = 0u; cb < p.ci4; cb += CHUNK) {
    let ce = min(cb + CHUNK, p.ci4);
    for (var ky = 0u; ky < p.kh; ky++) {
        for (var kx = 0u; kx < p.kw; kx++) {
            let xoff = (ky * wpad + kx) * p.ci4;
            let tap = (ky * p.kw + kx) * rows_p;
            for (var c4 = cb; c4 < ce; c4++) {
                for (var j = 0u; j < TN; j++) {
                    xv[j] = load_xp(xbase[j] + xoff + c4);
                }
                let wrow = tap + 4u * c4;
                let own = own_weight_quads(wq, wrow, sl);
                fma_block(&acc, weight_quads_0(wq, wrow, own), &xv);
                if (TM4 > 1u) {
                    fma_block(&acc1, weight_quads_1(wq, wrow, own), &xv);
                }
                if (TM4 > 2u) {
                    fma_block(&acc2, weight_quads_2(wq, wrow, own), &xv);
                }
                if (TM4 > 3u) {
                    fma_block(&acc3, weight_quads_3(wq, wrow, own), &xv);
                }
            }
        }
    }
    }

    for (var i = 0u; i < TM4; i++) {
        for (var k = 0u; k < 4u; k++) {
            let co = 4u * (q40 + i) + k;
            if (co < p.cout) {
                let b = bias[co];
                for (var j = 0u; j < TN; j++) {
                    let q = pos[j];
                    if (q < positions) {
                        let n = q / plane;
                        let r = q - n * plane;
                        var o = pick_block(i, acc[j], acc1[j], acc2[j], acc3[j])[k] + b;
                        if (p.leaky != 0u) {
                            o = select(o, SLOPE * o, o < 0.0);
                        }
                        y[(n * p.cout + co) * plane + r] = o;
                    }
                }
            }
        }
    }
}
