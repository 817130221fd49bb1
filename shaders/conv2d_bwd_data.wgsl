// conv2d backward to the input, NCHW, as an implicit GEMM: rows = input
// channels, columns = input positions (n, ih, iw), reduction = (co, kh, kw)
// over the output-gradient taps that touch each input.
//
// With stride s only the taps kh = (ih + pad) mod s (mod s steps) reach a
// given input row. Positions are therefore split into s*s phases
// (ih mod s, iw mod s), one per grid z slice; inside a phase the valid taps are
// the same for every lane, so no lane multiplies by a structural zero, and the
// loops over kh, kw stay uniform. As in the forward, the TM input channels of an
// invocation are shared by its workgroup, so weight loads are uniform and only
// the gradient value is a per-lane load. No workgroup memory, no barriers.

struct Params {
    batch: u32, cin: u32, h: u32, w: u32,
    cout: u32, kh: u32, kw: u32, stride: u32,
    pad: u32, oh: u32, ow: u32, grid_x: u32,
    ci_blocks: u32, _p0: u32, _p1: u32, _p2: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> dz: array<f32>;
@group(0) @binding(2) var<storage, read> wt: array<f32>;
@group(0) @binding(3) var<storage, read_write> dx: array<f32>;

override WG: u32 = 64u;
// Input channels per invocation (<= MAX_TM).
override TM: u32 = 8u;
// Input positions per invocation (<= MAX_TN), WG apart.
override TN: u32 = 1u;

const MAX_TM: u32 = 16u;
const MAX_TN: u32 = 4u;

@compute @workgroup_size(WG)
fn conv2d_bwd_data(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let s = p.stride;
    let ci0 = (wid.z % p.ci_blocks) * TM;
    let phase = wid.z / p.ci_blocks;
    let ph = phase / s;
    let pw = phase % s;
    // Rows / columns of this phase: ih = ph + s * i' < h.
    let hp = (p.h - min(ph, p.h) + s - 1u) / s;
    let wp = (p.w - min(pw, p.w) + s - 1u) / s;
    let plane_p = hp * wp;
    let positions = p.batch * plane_p;
    let oplane = p.oh * p.ow;
    let kk = p.kh * p.kw;
    let block = wid.x + wid.y * p.grid_x;

    // First valid tap in this phase: kh = (ph + pad) mod s; for it,
    // oh = i' + (ph + pad - kh) / s.
    let ky0 = (ph + p.pad) % s;
    let kx0 = (pw + p.pad) % s;

    var pos: array<u32, MAX_TN>;
    var orow: array<i32, MAX_TN>; // oh of tap ky0
    var ocol: array<i32, MAX_TN>; // ow of tap kx0
    var base: array<u32, MAX_TN>; // dz index of (n, co=0)
    var live: array<bool, MAX_TN>;
    for (var j = 0u; j < TN; j++) {
        let q = (block * TN + j) * WG + lid;
        live[j] = q < positions;
        let qc = min(q, max(positions, 1u) - 1u);
        let n = qc / max(plane_p, 1u);
        let r = qc - n * plane_p;
        let iy = r / max(wp, 1u);
        let ix = r - iy * wp;
        let ih = ph + s * iy;
        let iw = pw + s * ix;
        pos[j] = (n * p.cin) * p.h * p.w + ih * p.w + iw;
        orow[j] = (i32(ih + p.pad) - i32(ky0)) / i32(s);
        ocol[j] = (i32(iw + p.pad) - i32(kx0)) / i32(s);
        base[j] = n * p.cout * oplane;
    }
    var wcol: array<u32, MAX_TM>;
    for (var i = 0u; i < TM; i++) {
        wcol[i] = min(ci0 + i, p.cin - 1u) * kk;
    }

    var acc: array<f32, 64>;
    var v: array<f32, MAX_TN>;
    var rowok: array<bool, MAX_TN>;
    var rowoff: array<i32, MAX_TN>;
    for (var co = 0u; co < p.cout; co++) {
        let wco = co * p.cin * kk;
        // Each further valid tap (ky += s) moves one output row up.
        var dy = 0;
        for (var ky = ky0; ky < p.kh; ky += s) {
            for (var j = 0u; j < TN; j++) {
                let oy = orow[j] - dy;
                rowok[j] = u32(oy) < p.oh;
                rowoff[j] = oy * i32(p.ow);
            }
            var dxx = 0;
            for (var kx = kx0; kx < p.kw; kx += s) {
                for (var j = 0u; j < TN; j++) {
                    let ox = ocol[j] - dxx;
                    let ok = rowok[j] && u32(ox) < p.ow;
                    let idx = select(0u, base[j] + co * oplane + u32(rowoff[j] + ox), ok);
                    v[j] = select(0.0, dz[idx], ok);
                }
                let wk = wco + ky * p.kw + kx;
                for (var i = 0u; i < TM; i++) {
                    let wv = wt[wk + wcol[i]];
                    for (var j = 0u; j < TN; j++) {
                        acc[i * MAX_TN + j] = fma(wv, v[j], acc[i * MAX_TN + j]);
                    }
                }
                dxx++;
            }
            dy++;
        }
    }

    let hw = p.h * p.w;
    for (var i = 0u; i < TM; i++) {
        let ci = ci0 + i;
        if (ci < p.cin) {
            for (var j = 0u; j < TN; j++) {
                if (live[j]) {
                    dx[pos[j] + ci * hw] = acc[i * MAX_TN + j];
                }
            }
        }
    }
}
