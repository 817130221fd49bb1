// The synthetic street renderer: one invocation per pixel and frame casts
// the pinhole ray through a grid of ground cells (2-level DDA: 8x8-cell
// blocks are skipped when the ray passes above everything in them) and
// shades the first surface hit. No atomics, no races: the same inputs give
// the same bytes.
//
// Map frame = KITTI camera axes: x right, y DOWN, z forward; the ground is
// the x-z plane at a height (y) stored per cell.
//
// Cell words (3 u32, see src/data/synth/world.rs):
//   w0 = s (f32 bits), arc length of the nearest road-centreline point
//   w1 = d (i16, 1/512 m, signed offset, + right) | ground y (i16, 4 mm, relative to ground_ref) << 16
//   w2 = ground kind (2) | object kind (3) << 2 | variant (4) << 5 | object top (u16 cm) << 16

struct Params { width: u32, height: u32, frame0: u32, nframes: u32 }
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> cells: array<u32>;
@group(0) @binding(2) var<storage, read> blocks: array<f32>;
// Per frame 16 floats: R camera-to-map (row-major, 9), centre (3), fx, fy, cx, cy.
@group(0) @binding(3) var<storage, read> cams: array<f32>;
@group(0) @binding(4) var<storage, read> scene: array<f32>;
// `render` writes packed RGBA8 here, `depth` the bits of an f32 depth.
@group(0) @binding(5) var<storage, read_write> out_words: array<u32>;

// Samples per pixel along each axis (SS x SS supersampling).
override SS: u32 = 1u;
override MAX_STEPS: u32 = 1400u;
override SHADOW_STEPS: u32 = 400u;
const BLOCK: i32 = 8;
const CANOPY_BOTTOM: f32 = 2.4;

fn sc(i: u32) -> f32 { return scene[i]; }
fn sc3(i: u32) -> vec3<f32> { return vec3<f32>(scene[i], scene[i + 1u], scene[i + 2u]); }

// ---- hashing and value noise (integer hash: identical on every run) ----
fn pcg(v: u32) -> u32 {
    let s = v * 747796405u + 2891336453u;
    let w = ((s >> ((s >> 28u) + 4u)) ^ s) * 277803737u;
    return (w >> 22u) ^ w;
}
fn hash3i(a: i32, b: i32, c: i32) -> f32 {
    let seed = u32(sc(12u));
    let h = pcg(u32(a) ^ pcg(u32(b) ^ pcg(u32(c) ^ seed)));
    return f32(h >> 8u) / 16777216.0;
}
fn noise2(p: vec2<f32>, salt: i32) -> f32 {
    let i = floor(p);
    let f = p - i;
    let u = f * f * (3.0 - 2.0 * f);
    let ix = i32(i.x);
    let iy = i32(i.y);
    let a = hash3i(ix, iy, salt);
    let b = hash3i(ix + 1, iy, salt);
    let c = hash3i(ix, iy + 1, salt);
    let d = hash3i(ix + 1, iy + 1, salt);
    return mix(mix(a, b, u.x), mix(c, d, u.x), u.y);
}
fn fbm2(p: vec2<f32>, salt: i32) -> f32 {
    var sum = 0.0;
    var amp = 0.5;
    var q = p;
    for (var o = 0; o < 4; o++) {
        sum += amp * noise2(q, salt + o * 17);
        q = q * 2.03 + vec2<f32>(1.7, 9.2);
        amp *= 0.5;
    }
    return sum;
}
fn noise3(p: vec3<f32>, salt: i32) -> f32 {
    // Two offset 2D layers are enough for leaves and bark.
    return 0.5 * (noise2(p.xz + vec2<f32>(p.y * 0.7, 0.0), salt) + noise2(p.zy + vec2<f32>(0.0, p.x * 0.6), salt + 5));
}

// ---- cells ----
struct Cell { s: f32, d: f32, ground: f32, gkind: u32, okind: u32, variant: u32, top: f32 }

fn nx() -> i32 { return i32(sc(3u)); }
fn nz() -> i32 { return i32(sc(4u)); }

fn load_cell(ix: i32, iz: i32) -> Cell {
    let i = u32(iz * nx() + ix) * 3u;
    let w0 = cells[i];
    let w1 = cells[i + 1u];
    let w2 = cells[i + 2u];
    var c: Cell;
    c.s = bitcast<f32>(w0);
    c.d = f32((i32(w1 << 16u)) >> 16u) / 512.0;
    c.ground = f32(i32(w1) >> 16u) * 0.004 + sc(7u);
    c.gkind = w2 & 3u;
    c.okind = (w2 >> 2u) & 7u;
    c.variant = (w2 >> 5u) & 15u;
    c.top = f32(w2 >> 16u) / 100.0;
    return c;
}

fn clamp_cell(ix: i32, iz: i32) -> vec2<i32> {
    return vec2<i32>(clamp(ix, 0, nx() - 1), clamp(iz, 0, nz() - 1));
}

// s and d at a world point, bilinear between cell centres (smooth lines).
fn street_coords(p: vec3<f32>) -> vec2<f32> {
    let cs = sc(2u);
    let g = vec2<f32>((p.x - sc(0u)) / cs - 0.5, (p.z - sc(1u)) / cs - 0.5);
    let i = floor(g);
    let f = g - i;
    let a = clamp_cell(i32(i.x), i32(i.y));
    let b = clamp_cell(i32(i.x) + 1, i32(i.y) + 1);
    let c00 = load_cell(a.x, a.y);
    let c10 = load_cell(b.x, a.y);
    let c01 = load_cell(a.x, b.y);
    let c11 = load_cell(b.x, b.y);
    // Arc length jumps where two streets meet; interpolate only nearby values.
    var s10 = c10.s; if (abs(s10 - c00.s) > 4.0) { s10 = c00.s; }
    var s01 = c01.s; if (abs(s01 - c00.s) > 4.0) { s01 = c00.s; }
    var s11 = c11.s; if (abs(s11 - c00.s) > 4.0) { s11 = c00.s; }
    var d10 = c10.d; if (abs(d10 - c00.d) > 4.0) { d10 = c00.d; }
    var d01 = c01.d; if (abs(d01 - c00.d) > 4.0) { d01 = c00.d; }
    var d11 = c11.d; if (abs(d11 - c00.d) > 4.0) { d11 = c00.d; }
    let s = mix(mix(c00.s, s10, f.x), mix(s01, s11, f.x), f.y);
    let d = mix(mix(c00.d, d10, f.x), mix(d01, d11, f.x), f.y);
    return vec2<f32>(s, d);
}

// ---- materials ----
fn palette(base: u32, v: u32) -> vec3<f32> { return sc3(base + v * 3u); }

fn marking(s: f32, d: f32) -> f32 {
    let lane = sc(59u);
    let w = 0.5 * sc(60u);
    let aa = 0.02;
    let right = 1.0 - smoothstep(w - aa, w + aa, abs(d - 0.5 * lane));
    let left = 1.0 - smoothstep(w - aa, w + aa, abs(d + 1.5 * lane));
    let period = sc(62u);
    let dash = step(fract(s / period), sc(61u) / period);
    let centre = (1.0 - smoothstep(w - aa, w + aa, abs(d + 0.5 * lane))) * dash;
    // Parking bay ticks across the parking strip every 6.5 m.
    let park = sc(63u);
    let in_strip = step(0.5 * lane, d) * step(d, 0.5 * lane + park);
    let tick = (1.0 - smoothstep(0.06, 0.1, abs(fract(s / 6.5 + 0.5) - 0.5) * 6.5)) * in_strip * 0.6;
    return max(max(right, left), max(centre, tick));
}

fn ground_albedo(c: Cell, p: vec3<f32>, sd: vec2<f32>) -> vec3<f32> {
    let s = sd.x;
    let d = sd.y;
    let var_amp = sc(58u);
    if (c.gkind == 1u) {
        let fine = fbm2(p.xz * 6.0, 1);
        let blotch = noise2(p.xz * 0.25, 2);
        let tracks = 0.5 + 0.5 * cos(6.2831 * (d - 0.0) / 1.7);
        var col = sc3(31u) * (0.75 + var_amp * (fine - 0.5) * 1.6 + 0.25 * (blotch - 0.5) - 0.06 * tracks * step(abs(d), 1.7));
        let m = marking(s, d) * (0.75 + 0.25 * noise2(p.xz * 3.0, 3));
        col = mix(col, sc3(34u), m);
        return col;
    }
    if (c.gkind == 3u) {
        return sc3(40u) * (0.85 + 0.3 * (fbm2(p.xz * 5.0, 4) - 0.5)) * (0.9 + 0.1 * step(0.5, fract(s / 1.0)));
    }
    if (c.gkind == 2u) {
        // Paving slabs aligned with the street.
        let tile = vec2<f32>(s / 0.6, d / 0.6);
        let ti = floor(tile);
        let tf = fract(tile);
        let grout = step(0.06, tf.x) * step(0.06, tf.y) * step(tf.x, 0.94) * step(tf.y, 0.94);
        let jitter = hash3i(i32(ti.x), i32(ti.y), 7) - 0.5;
        return sc3(37u) * (0.72 + 0.28 * grout + 0.12 * jitter + 0.1 * (fbm2(p.xz * 8.0, 5) - 0.5));
    }
    let g = fbm2(p.xz * 1.5, 6);
    return sc3(43u) * (0.6 + 0.7 * g) + vec3<f32>(0.05, 0.03, 0.0) * noise2(p.xz * 0.2, 8);
}

fn building_albedo(c: Cell, u: f32, v: f32, on_roof: bool, p: vec3<f32>) -> vec3<f32> {
    let wall = palette(64u, c.variant) * (0.85 + 0.3 * (fbm2(vec2<f32>(u, v) * 2.0, 11 + i32(c.variant)) - 0.5));
    if (on_roof) { return wall * 0.55; }
    let floor_h = 3.0;
    let bay = 2.2 + 0.1 * f32(c.variant & 3u);
    let fu = fract(u / bay);
    let fv = fract(v / floor_h);
    let storey = floor(v / floor_h);
    var col = wall;
    if (v < floor_h) {
        // Ground floor: shop fronts and doors.
        let shop = step(0.1, fu) * step(fu, 0.9) * step(0.3, v) * step(v, 2.5);
        col = mix(wall * 0.9, sc3(55u) * 0.6, shop * step(0.4, hash3i(i32(floor(u / bay)), 0, 21 + i32(c.variant))));
    } else if (v < c.top - 0.6) {
        let win = step(0.25, fu) * step(fu, 0.75) * step(0.3, fv) * step(fv, 0.78);
        let lit = hash3i(i32(floor(u / bay)), i32(storey), 23 + i32(c.variant));
        col = mix(wall, sc3(55u) * (0.7 + 0.6 * lit), win);
        // Sills and a cornice line per storey.
        col = col * (1.0 - 0.25 * step(0.92, fv));
    } else {
        col = wall * 0.8;
    }
    return col;
}

fn car_albedo(c: Cell, h: f32, on_roof: bool) -> vec3<f32> {
    let body = palette(112u, c.variant);
    if (on_roof) { return body * 0.9; }
    if (h < 0.35) { return vec3<f32>(0.03, 0.03, 0.035); }
    if (h > c.top - 0.55 && h < c.top - 0.08) { return sc3(55u) * 0.35; }
    return body;
}

struct Hit { t: f32, n: vec3<f32>, cell: Cell, ix: i32, iz: i32, kind: u32, face_top: bool }

// Interval of the ray's y over [t0, t1] against a solid [ya, yb] (y down).
fn interval_hit(oy: f32, dy: f32, t0: f32, t1: f32, ya: f32, yb: f32) -> vec2<f32> {
    let y0 = oy + dy * t0;
    let y1 = oy + dy * t1;
    if (y0 >= ya && y0 <= yb) { return vec2<f32>(t0, 0.0); }        // side face
    if (y0 < ya && y1 >= ya) { return vec2<f32>((ya - oy) / dy, 1.0); } // top face
    if (y0 > yb && y1 <= yb) { return vec2<f32>((yb - oy) / dy, 2.0); } // bottom face
    return vec2<f32>(-1.0, 0.0);
}

fn outside_hit(o: vec3<f32>, dir: vec3<f32>, t: f32, tmax: f32) -> Hit {
    // Outside the grid: open ground at the default height.
    var hit: Hit;
    hit.t = -1.0;
    if (dir.y > 0.0) {
        let tg = (sc(8u) - o.y) / dir.y;
        if (tg >= t && tg < tmax) {
            hit.t = tg;
            hit.n = vec3<f32>(0.0, -1.0, 0.0);
            hit.kind = 100u;
            hit.face_top = true;
        }
    }
    return hit;
}

fn trace(o: vec3<f32>, dir: vec3<f32>, max_t: f32, max_steps: u32) -> Hit {
    var hit: Hit;
    hit.t = -1.0;
    let cs = sc(2u);
    let ox = sc(0u);
    let oz = sc(1u);
    let tmax = max_t;
    let top_y = sc(9u);
    let gnx = nx();
    let gnz = nz();
    let bnx = i32(sc(5u));
    let stepx = select(-1, 1, dir.x >= 0.0);
    let stepz = select(-1, 1, dir.z >= 0.0);
    let invx = 1.0 / select(dir.x, 1e-12, abs(dir.x) < 1e-12);
    let invz = 1.0 / select(dir.z, 1e-12, abs(dir.z) < 1e-12);
    let dtx = abs(cs * invx);
    let dtz = abs(cs * invz);
    let upx = select(0, 1, stepx > 0);
    let upz = select(0, 1, stepz > 0);
    var t = 0.0;
    var axis = -1;
    var ix = i32(floor((o.x - ox) / cs));
    var iz = i32(floor((o.z - oz) / cs));
    var steps = 0u;
    // Outer loop: 8x8-cell blocks; inner loop: the cells of one block.
    loop {
        if (t > tmax || steps >= max_steps) { break; }
        if (dir.y <= 0.0 && o.y + dir.y * t < top_y) { break; } // above everything, rising
        if (ix < 0 || iz < 0 || ix >= gnx || iz >= gnz) { return outside_hit(o, dir, t, tmax); }
        let bx = ix / BLOCK;
        let bz = iz / BLOCK;
        let btx = (ox + f32((bx + upx) * BLOCK) * cs - o.x) * invx;
        let btz = (oz + f32((bz + upz) * BLOCK) * cs - o.z) * invz;
        let tb = min(btx, btz);
        steps += 1u;
        // Skip a block whose highest surface lies below the ray throughout.
        if (max(o.y + dir.y * t, o.y + dir.y * tb) < blocks[u32(bz * bnx + bx)] - 0.01) {
            t = tb;
            let p = o + dir * (t + 1e-4);
            if (btx < btz) {
                ix = select(bx * BLOCK - 1, (bx + 1) * BLOCK, stepx > 0);
                iz = i32(floor((p.z - oz) / cs));
                axis = 0;
            } else {
                iz = select(bz * BLOCK - 1, (bz + 1) * BLOCK, stepz > 0);
                ix = i32(floor((p.x - ox) / cs));
                axis = 1;
            }
            continue;
        }
        var tx = (ox + f32(ix + upx) * cs - o.x) * invx;
        var tz = (oz + f32(iz + upz) * cs - o.z) * invz;
        loop {
            steps += 1u;
            let t1 = min(min(tx, tz), tmax);
            let c = load_cell(ix, iz);
            var best = interval_hit(o.y, dir.y, t, t1, c.ground, 1e9);
            var kind = 0u;
            if (c.okind != 0u) {
                var bot = 0.0;
                // Canopies are ellipsoids: their underside rises towards the rim.
                if (c.okind == 4u) { bot = CANOPY_BOTTOM + 0.2 * f32(c.variant); }
                let oh = interval_hit(o.y, dir.y, t, t1, c.ground - c.top, c.ground - bot);
                if (oh.x >= 0.0 && (best.x < 0.0 || oh.x <= best.x)) { best = oh; kind = c.okind; }
            }
            if (best.x >= 0.0) {
                // Road grades are stored in 4 mm steps: a step that shallow is
                // still the road's top, not a wall (kerbs are 10+ cm).
                if (kind == 0u && best.y == 0.0 && (o.y + dir.y * t) - c.ground < 0.03) { best.y = 1.0; }
                hit.t = best.x;
                hit.cell = c;
                hit.ix = ix;
                hit.iz = iz;
                hit.kind = kind;
                hit.face_top = best.y == 1.0;
                if (best.y == 1.0) { hit.n = vec3<f32>(0.0, -1.0, 0.0); }
                else if (best.y == 2.0) { hit.n = vec3<f32>(0.0, 1.0, 0.0); }
                else if (axis == 0) { hit.n = vec3<f32>(-f32(stepx), 0.0, 0.0); }
                else if (axis == 1) { hit.n = vec3<f32>(0.0, 0.0, -f32(stepz)); }
                else { hit.n = -dir; }
                return hit;
            }
            if (tx < tz) { ix += stepx; t = tx; tx += dtx; axis = 0; } else { iz += stepz; t = tz; tz += dtz; axis = 1; }
            if (t > tmax || steps >= max_steps) { break; }
            if (ix < 0 || iz < 0 || ix >= gnx || iz >= gnz) { break; }
            if (ix / BLOCK != bx || iz / BLOCK != bz) { break; }
        }
    }
    return hit;
}

// A wall normal aligned with the street (the grid's staircase hidden):
// the direction of the d or s gradient closest to the cell face normal.
fn street_normal(ix: i32, iz: i32, n_axis: vec3<f32>) -> vec3<f32> {
    let a = clamp_cell(ix - 1, iz);
    let b = clamp_cell(ix + 1, iz);
    let c = clamp_cell(ix, iz - 1);
    let e = clamp_cell(ix, iz + 1);
    let ca = load_cell(a.x, a.y);
    let cb = load_cell(b.x, b.y);
    let cc = load_cell(c.x, c.y);
    let ce = load_cell(e.x, e.y);
    var gd = vec2<f32>(cb.d - ca.d, ce.d - cc.d);
    var gs = vec2<f32>(cb.s - ca.s, ce.s - cc.s);
    let na = n_axis.xz;
    if (dot(gd, gd) < 1e-8 || dot(gs, gs) < 1e-8 || abs(gs.x) + abs(gs.y) > 8.0 * sc(2u)) { return n_axis; }
    gd = normalize(gd);
    gs = normalize(gs);
    var best = gd * sign(dot(gd, na));
    if (abs(dot(gs, na)) > abs(dot(gd, na))) { best = gs * sign(dot(gs, na)); }
    return vec3<f32>(best.x, 0.0, best.y);
}

fn sky(dir: vec3<f32>, o: vec3<f32>) -> vec3<f32> {
    let up = max(-dir.y, 0.0);
    var col = mix(sc3(28u), sc3(25u), pow(up, 0.6));
    let sun = sc3(16u);
    let sd = max(dot(dir, sun), 0.0);
    col += sc3(19u) * (0.25 * pow(sd, 8.0) + 2.0 * step(0.9995, sd));
    if (dir.y < -0.02) {
        let tc = 800.0 / -dir.y;
        let q = (o.xz + dir.xz * tc) / 500.0;
        let cloud = smoothstep(0.45, 0.8, fbm2(q, 31)) * sc(15u);
        col = mix(col, vec3<f32>(0.92, 0.93, 0.95) * (0.6 + 0.4 * sc3(19u)), cloud * smoothstep(0.02, 0.2, up));
    }
    return col;
}

fn shade(o: vec3<f32>, dir: vec3<f32>) -> vec3<f32> {
    let h = trace(o, dir, sc(10u), MAX_STEPS);
    if (h.t < 0.0) { return sky(dir, o); }
    let p = o + dir * h.t;
    var albedo: vec3<f32>;
    var n = h.n;
    var emissive = false;
    if (h.kind == 100u) {
        albedo = sc3(43u) * (0.6 + 0.6 * fbm2(p.xz * 1.5, 6));
    } else if (h.kind == 0u) {
        let sd = street_coords(p);
        albedo = ground_albedo(h.cell, p, sd);
        // Test markers: flat magenta discs on the ground, unlit.
        let nm = u32(sc(160u));
        for (var m = 0u; m < nm; m++) {
            let mb = 161u + m * 4u;
            if (length(p.xz - vec2<f32>(sc(mb), sc(mb + 1u))) <= sc(mb + 2u)) { emissive = true; }
        }
        if (!h.face_top) { albedo *= 0.8; }
    } else {
        let height = h.cell.ground - p.y;
        if (!h.face_top && (h.kind == 1u || h.kind == 5u)) { n = street_normal(h.ix, h.iz, n); }
        if (h.kind == 1u) {
            let sd = street_coords(p);
            // Facades run along s (d constant), side walls along d (s
            // constant): s + d runs along either.
            albedo = building_albedo(h.cell, sd.x + sd.y, height, h.face_top, p);
        } else if (h.kind == 2u) {
            albedo = sc3(46u) * (0.85 + 0.15 * noise2(vec2<f32>(p.y * 4.0, 0.0), 12));
        } else if (h.kind == 3u) {
            albedo = sc3(49u) * (0.7 + 0.5 * noise3(p * vec3<f32>(6.0, 1.5, 6.0), 13));
        } else if (h.kind == 4u) {
            let leaf = noise3(p * 2.2, 14 + i32(h.cell.variant));
            let tint = hash3i(i32(floor(p.x / 6.0)), i32(floor(p.z / 6.0)), 16);
            albedo = sc3(52u) * (0.45 + 0.9 * leaf) * (0.8 + 0.4 * tint);
            n = normalize(n + vec3<f32>(leaf - 0.5, -0.6, noise3(p * 2.7, 15) - 0.5));
        } else {
            albedo = car_albedo(h.cell, height, h.face_top);
        }
    }
    if (emissive) { return vec3<f32>(1.0, 0.0, 1.0); }
    let sun = sc3(16u);
    var diffuse = max(dot(n, sun), 0.0);
    // Sun shadows: anything between the surface and the sun (within 60 m).
    if (diffuse > 0.0 && h.t < 80.0) {
        let sh = trace(p + h.n * 0.03 + sun * 0.02, sun, 60.0, SHADOW_STEPS);
        if (sh.t >= 0.0) { diffuse = 0.0; }
    }
    // Sky light falls off near the ground at the foot of walls.
    var occl = 1.0;
    if (h.kind != 0u && h.kind != 100u && !h.face_top) {
        occl = 0.65 + 0.35 * smoothstep(0.0, 2.0, h.cell.ground - p.y);
    }
    var col = albedo * (sc3(22u) * occl * (0.75 + 0.25 * max(-n.y, 0.0)) + sc3(19u) * diffuse);
    let fog = 1.0 - exp(-h.t * sc(11u));
    col = mix(col, sc3(28u), fog);
    return col;
}

struct PixelCamera { r0: vec3<f32>, r1: vec3<f32>, r2: vec3<f32>, o: vec3<f32>, fx: f32, fy: f32, cx: f32, cy: f32 }

fn load_camera(f: u32) -> PixelCamera {
    let cb = f * 16u;
    var c: PixelCamera;
    c.r0 = vec3<f32>(cams[cb], cams[cb + 1u], cams[cb + 2u]);
    c.r1 = vec3<f32>(cams[cb + 3u], cams[cb + 4u], cams[cb + 5u]);
    c.r2 = vec3<f32>(cams[cb + 6u], cams[cb + 7u], cams[cb + 8u]);
    c.o = vec3<f32>(cams[cb + 9u], cams[cb + 10u], cams[cb + 11u]);
    c.fx = cams[cb + 12u];
    c.fy = cams[cb + 13u];
    c.cx = cams[cb + 14u];
    c.cy = cams[cb + 15u];
    return c;
}

// The ray through image point (px, py) in camera coordinates (z = 1).
fn camera_ray(c: PixelCamera, px: f32, py: f32) -> vec3<f32> {
    return vec3<f32>((px - c.cx) / c.fx, (py - c.cy) / c.fy, 1.0);
}

fn to_map(c: PixelCamera, dc: vec3<f32>) -> vec3<f32> {
    return normalize(vec3<f32>(dot(c.r0, dc), dot(c.r1, dc), dot(c.r2, dc)));
}

@compute @workgroup_size(8, 8, 1)
fn render(@builtin(global_invocation_id) gid: vec3<u32>) {
    let x = gid.x;
    let y = gid.y;
    let k = gid.z;
    if (x >= params.width || y >= params.height || k >= params.nframes) { return; }
    let f = params.frame0 + k;
    let cam = load_camera(f);
    var acc = vec3<f32>(0.0);
    for (var sy = 0u; sy < SS; sy++) {
        for (var sx = 0u; sx < SS; sx++) {
            // Pixel centres at integer coordinates (KITTI / OpenCV convention).
            let px = f32(x) + (f32(sx) + 0.5) / f32(SS) - 0.5;
            let py = f32(y) + (f32(sy) + 0.5) / f32(SS) - 0.5;
            acc += shade(cam.o, to_map(cam, camera_ray(cam, px, py)));
        }
    }
    var col = acc / f32(SS * SS);
    // Exposure, a filmic shoulder, display gamma, then sensor noise.
    col = vec3<f32>(1.0) - exp(-col * sc(13u));
    col = pow(max(col, vec3<f32>(0.0)), vec3<f32>(1.0 / 2.2));
    let nz_amp = sc(14u);
    let grain = (f32(pcg(x * 73856093u ^ y * 19349663u ^ f * 83492791u ^ u32(sc(12u))) >> 8u) / 16777216.0 - 0.5) * nz_amp;
    col = clamp(col + vec3<f32>(grain), vec3<f32>(0.0), vec3<f32>(1.0));
    let ri = u32(col.r * 255.0 + 0.5);
    let gi = u32(col.g * 255.0 + 0.5);
    let bi = u32(col.b * 255.0 + 0.5);
    out_words[(k * params.height + y) * params.width + x] = ri | (gi << 8u) | (bi << 16u) | (255u << 24u);
}

// Camera-frame depth (z along the optical axis) of the first surface hit by
// the pixel-centre ray, whatever SS is (flow needs one point per pixel, not
// an average of surfaces); 0 where the ray meets nothing (sky).
@compute @workgroup_size(8, 8, 1)
fn depth(@builtin(global_invocation_id) gid: vec3<u32>) {
    let x = gid.x;
    let y = gid.y;
    let k = gid.z;
    if (x >= params.width || y >= params.height || k >= params.nframes) { return; }
    let cam = load_camera(params.frame0 + k);
    let dc = camera_ray(cam, f32(x), f32(y));
    let h = trace(cam.o, to_map(cam, dc), sc(10u), MAX_STEPS);
    var z = 0.0;
    // t runs along the unit map ray; the camera ray dc has z = 1.
    if (h.t > 0.0) { z = h.t / length(dc); }
    out_words[(k * params.height + y) * params.width + x] = bitcast<u32>(z);
}
