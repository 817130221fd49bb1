// conv2d backward to the input as an implicit GEMM over packed operands (see
// conv2d_pack.wgsl): rows = input channels, columns = input positions
// (n, ih, iw), reduction = (kh, kw, co) over the output-gradient taps that
// touch each input. Writes dx in NCHW, overwriting it.
//
// With stride s only the taps kh = (ih + pad) mod s (mod s steps) reach a
// given input row. Positions are therefore split into s*s phases
// (ih mod s, iw mod s), one per grid z slice; inside a phase the valid taps
// are the same for every lane, so no lane multiplies by a structural zero
// and the loops stay uniform. The output gradient is packed with a zero
// border of Kh (Kw) rows (columns), wide enough for every tap, so the loop
// has no bounds checks.
//
// Register blocking as in the forward: 4*TM4 input channels (weights, one
// address per workgroup) x TN positions (gradients, per lane), one array per
// channel-quad block because a loop over them kept the accumulators out of
// registers on lavapipe.
//
// This is the body; the kernels are its variants
// (shaders/conv2d_bwd_data*.wgsl), assembled as the forward's are (see
// parts/conv2d_fwd_body.wgsl).

struct Params {
    batch: u32, cin: u32, h: u32, w: u32,
    cout: u32, kh: u32, kw: u32, stride: u32,
    pad: u32, oh: u32, ow: u32, grid_x: u32,
    ci_blocks: u32, ci4: u32, co4: u32, _p0: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
// Binding 1: dzp, [N][Ho + 2 Kh][Wo + 2 Kw][co4] channel quads (load_dzp);
// binding 2: wp, [ci4][Kh * Kw][4 co4] input-channel quads (load_wp).
@group(0) @binding(3) var<storage, read_write> dx: array<f32>;

override WG: u32 = 64u;
// Input-channel quads per invocation: 1 to 4.
override TM4: u32 = 2u;
// Input positions per invocation (<= MAX_TN), WG apart.
override TN: u32 = 8u;
// Output-channel quads per reduction chunk.
override CHUNK: u32 = 8u;

const MAX_TN: u32 = 16u;

// sl: the lane's index in its subgroup (0 where subgroups are not used).
fn conv2d_bwd_data_body(wid: vec3<u32>, lid: u32, sl: u32) {
    let s = p.stride;
    let q40 = (wid.z % p.ci_blocks) * TM4;
    let phase = wid.z / p.ci_blocks;
    let ph = phase / s;
    let pw = phase % s;
    // Rows / columns of this phase: ih = ph + s * i' < h.
    let hp = (p.h - min(ph, p.h) + s - 1u) / s;
    let wpp = (p.w - min(pw, p.w) + s - 1u) / s;
    let plane_p = hp * wpp;
    let positions = p.batch * plane_p;
    let hq = p.oh + 2u * p.kh;
    let wq = p.ow + 2u * p.kw;
    let block = wid.x + wid.y * p.grid_x;

    // First valid tap of this phase: kh = (ph + pad) mod s, reaching output
    // row (ih + pad - kh) / s; each further valid tap (kh += s) one row up.
    let ky0 = (ph + p.pad) % s;
    let kx0 = (pw + p.pad) % s;

    var pos: array<u32, MAX_TN>;
    var live: array<bool, MAX_TN>;
    var base: array<u32, MAX_TN>;
    for (var j = 0u; j < TN; j++) {
        let q = (block * TN + j) * WG + lid;
        live[j] = q < positions;
        let qc = min(q, max(positions, 1u) - 1u);
        let n = qc / max(plane_p, 1u);
        let r = qc - n * plane_p;
        let iy = r / max(wpp, 1u);
        let ix = r - iy * wpp;
        let ih = ph + s * iy;
        let iw = pw + s * ix;
        pos[j] = n * p.cin * p.h * p.w + ih * p.w + iw;
        let orow = (ih + p.pad - ky0) / s + p.kh;
        let ocol = (iw + p.pad - kx0) / s + p.kw;
        base[j] = ((n * hq + orow) * wq + ocol) * p.co4;
    }
    // Start of each channel quad's weights (clamped: a partial tile reads
    // valid memory and stores nothing).
    let taps = p.kh * p.kw;
    let rows_p = 4u * p.co4;
    let wb = block_quads(q40, p.ci4) * (taps * rows_p);

    var acc: array<vec4<f32>, MAX_TN>;
    var acc1: array<vec4<f32>, MAX_TN>;
    var acc2: array<vec4<f32>, MAX_TN>;
    var acc3: array<vec4<f32>, MAX_TN>;
    var dv: array<vec4<f32>, MAX_TN>;
    // Chunks of CHUNK output-channel quads, all taps of a chunk before the
    // next, so the gradient pixels a workgroup reads stay in cache.
    for (var cb = 0u; cb < p.co4; cb += CHUNK) {
    let ce = min(cb + CHUNK, p.co4);
    var m = 0u;
    for (var ky = ky0; ky < p.kh; ky += s) {
        var l = 0u;
        for (var kx = kx0; kx < p.kw; kx += s) {
            let back = (m * wq + l) * p.co4;
            let tap = (ky * p.kw + kx) * rows_p;
            for (var c4 = cb; c4 < ce; c4++) {
                for (var j = 0u; j < TN; j++) {
                    dv[j] = load_dzp(base[j] - back + c4);
                }
                let wrow = tap + 4u * c4;
                let own = own_weight_quads(wb, wrow, sl);
                fma_block(&acc, weight_quads_0(wb, wrow, own), &dv);
                if (TM4 > 1u) {
                    fma_block(&acc1, weight_quads_1(wb, wrow, own), &dv);
                }
                if (TM4 > 2u) {
                    fma_block(&acc2, weight_quads_2(wb, wrow, own), &dv);
                }
                if (TM4 > 3u) {
                    fma_block(&acc3, weight_quads_3(wb, wrow, own), &dv);
                }
            }
            l++;
        }
        m++;
    }
    }

    let hw = p.h * p.w;
    for (var i = 0u; i < TM4; i++) {
        for (var k = 0u; k < 4u; k++) {
            let ci = 4u * (q40 + i) + k;
            if (ci < p.cin) {
                for (var j = 0u; j < TN; j++) {
                    if (live[j]) {
                        dx[pos[j] + ci * hw] = pick_block(i, acc[j], acc1[j], acc2[j], acc3[j])[k];
                    }
                }
            }
        }
    }
}
