//! The synthetic street as a grid of ground cells in the map's x-z plane,
//! built on the CPU around the road centreline and ray-marched on the GPU.
//!
//! Every cell knows its nearest centreline point: arc length `s` and signed
//! lateral offset `d` (positive to the right of the driving direction). The
//! street is a pure function of (s, d) and a per-sequence layout: lanes,
//! parking strips, kerbs, sidewalks, poles, trees, parked cars and building
//! blocks. Since cells are fixed in the world, so is everything drawn on
//! them: appearance is consistent from frame to frame.

use super::trajectory::{PathPoint, Terrain, CAMERA_HEIGHT};
use anyhow::{bail, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;

/// Ground surfaces (2 bits in a cell).
pub const GROUND_GRASS: u32 = 0;
pub const GROUND_ROAD: u32 = 1;
pub const GROUND_SIDEWALK: u32 = 2;
pub const GROUND_KERB: u32 = 3;
/// Things standing on the ground (3 bits).
pub const OBJ_NONE: u32 = 0;
pub const OBJ_BUILDING: u32 = 1;
pub const OBJ_POLE: u32 = 2;
pub const OBJ_TRUNK: u32 = 3;
pub const OBJ_CANOPY: u32 = 4;
pub const OBJ_CAR: u32 = 5;
/// Tree canopies float from this height above the ground (the shader knows it too).
pub const CANOPY_BOTTOM: f64 = 2.4;
/// Fixed-point scales of the packed cell words (the shader knows them too).
pub const D_UNITS_PER_M: f64 = 512.0;
pub const GROUND_M_PER_UNIT: f64 = 0.004;
/// Cells in one side of a coarse block (the shader's skip structure).
pub const BLOCK: usize = 8;
/// The largest grid built; bigger worlds get coarser cells.
pub const MAX_CELLS: f64 = 8.0e6;

/// The street cross-section and object spacing of one sequence.
#[derive(Clone, Debug, serde::Serialize)]
pub struct StreetLayout {
    pub lane_width: f64,
    pub parking_width: f64,
    pub kerb_width: f64,
    pub kerb_height: f64,
    pub sidewalk_width: f64,
    pub line_width: f64,
    pub dash_length: f64,
    pub dash_period: f64,
    pub car_density: f64,
    pub tree_density: f64,
    pub pole_spacing: f64,
    pub building_block: f64,
    pub building_min_height: f64,
    pub building_max_height: f64,
    pub open_lot_probability: f64,
    pub salt: u64,
}

impl StreetLayout {
    pub fn random(rng: &mut ChaCha8Rng) -> Self {
        StreetLayout {
            lane_width: rng.random_range(3.2..3.8),
            parking_width: rng.random_range(2.0..2.5),
            kerb_width: 0.25,
            kerb_height: rng.random_range(0.10..0.16),
            sidewalk_width: rng.random_range(2.5..4.5),
            line_width: rng.random_range(0.10..0.16),
            dash_length: rng.random_range(2.0..4.0),
            dash_period: 8.0,
            car_density: rng.random_range(0.2..0.7),
            tree_density: rng.random_range(0.3..0.8),
            pole_spacing: rng.random_range(20.0..40.0),
            building_block: rng.random_range(12.0..26.0),
            building_min_height: rng.random_range(3.5..7.0),
            building_max_height: rng.random_range(10.0..24.0),
            open_lot_probability: rng.random_range(0.05..0.3),
            salt: rng.random(),
        }
    }
    /// Right and left kerb lines (offsets of the road edge).
    pub fn kerbs(&self) -> (f64, f64) {
        (
            0.5 * self.lane_width + self.parking_width,
            -1.5 * self.lane_width - self.parking_width,
        )
    }
    /// Farthest offset at which anything is built.
    pub fn reach(&self) -> f64 {
        let (_, l) = self.kerbs();
        -l + self.sidewalk_width + 3.0 + 16.0
    }
}

fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
    z ^ (z >> 31)
}

/// Uniform [0, 1) from integer coordinates and the layout's salt.
fn hash01(salt: u64, a: i64, b: i64, c: u64) -> f64 {
    let h = mix64(salt ^ mix64((a as u64).wrapping_add(mix64((b as u64) ^ mix64(c)))));
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// What stands on a cell at (s, d).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellContent {
    pub ground: u32,
    pub raise: f64,
    pub object: u32,
    pub variant: u32,
    pub top: f64,
}

impl StreetLayout {
    pub fn content(&self, s: f64, d: f64, cell: f64) -> CellContent {
        let (rk, lk) = self.kerbs();
        let side: i64 = if d >= 0.0 { 1 } else { 0 };
        // Distance beyond the kerb on this side (negative = on the road).
        let out = if d >= 0.0 { d - rk } else { lk - d };
        let mut c = CellContent {
            ground: GROUND_ROAD,
            raise: 0.0,
            object: OBJ_NONE,
            variant: 0,
            top: 0.0,
        };
        let hit_r = |r: f64| r.max(0.6 * cell);
        if out < 0.0 {
            // Parked cars in the parking strip.
            let period = 6.5;
            let k = (s / period).floor() as i64;
            if hash01(self.salt, k, side, 1) < self.car_density {
                let s0 = k as f64 * period + 0.9 + 0.6 * hash01(self.salt, k, side, 2);
                let centre = -(0.5 * self.parking_width + 0.05);
                if s >= s0 && s <= s0 + 4.3 && (out - centre).abs() <= 0.9 {
                    c.object = OBJ_CAR;
                    c.top = 1.4 + 0.3 * hash01(self.salt, k, side, 3);
                    c.variant = (hash01(self.salt, k, side, 4) * 16.0) as u32;
                }
            }
            return c;
        }
        c.raise = self.kerb_height;
        if out < self.kerb_width {
            c.ground = GROUND_KERB;
            return c;
        }
        c.ground = GROUND_SIDEWALK;
        let walk = out - self.kerb_width;
        // Street lights near the kerb.
        let kp = (s / self.pole_spacing).floor() as i64;
        let sp = (kp as f64 + 0.5) * self.pole_spacing;
        if hash01(self.salt, kp, side, 5) < 0.8
            && ((s - sp).powi(2) + (walk - 0.5).powi(2)).sqrt() <= hit_r(0.14)
        {
            c.object = OBJ_POLE;
            c.top = 6.5 + hash01(self.salt, kp, side, 6);
            return c;
        }
        // Trees along the back of the sidewalk.
        let tree_period = 11.0;
        let kt = (s / tree_period).floor() as i64;
        if hash01(self.salt, kt, side, 7) < self.tree_density {
            let st = kt as f64 * tree_period + 3.0 + 5.0 * hash01(self.salt, kt, side, 8);
            let wt = self.sidewalk_width - 1.0;
            let r2 = ((s - st).powi(2) + (walk - wt).powi(2)).sqrt();
            let crown = 1.5 + 1.2 * hash01(self.salt, kt, side, 9);
            let crown_height = 2.5 + 3.0 * hash01(self.salt, kt, side, 10);
            if r2 <= hit_r(0.2) {
                c.object = OBJ_TRUNK;
                c.top = CANOPY_BOTTOM + 0.5 * crown_height;
                return c;
            }
            // A ragged ellipsoid crown: half-thickness shrinks towards the
            // rim; the underside offset goes in the variant (0.2 m units).
            let ragged = crown
                * (0.85
                    + 0.3
                        * hash01(
                            self.salt,
                            (s * 2.0).floor() as i64,
                            (walk * 2.0).floor() as i64,
                            12,
                        ));
            if r2 <= ragged {
                let half = 0.5 * crown_height * (1.0 - (r2 / ragged).powi(2)).max(0.0).sqrt();
                let centre = CANOPY_BOTTOM + 0.5 * crown_height;
                let under = ((centre - half - CANOPY_BOTTOM) / 0.2)
                    .round()
                    .clamp(0.0, 15.0);
                if half > 0.2 {
                    c.object = OBJ_CANOPY;
                    c.top = centre + half;
                    c.variant = under as u32;
                }
                // A building behind still wins where they overlap (below).
            }
        }
        if walk < self.sidewalk_width {
            return c;
        }
        // Building blocks with gaps, setbacks, depths and heights.
        let beyond = walk - self.sidewalk_width;
        let kb = (s / self.building_block).floor() as i64;
        let h = |n: u64| hash01(self.salt, kb, side, 20 + n);
        if c.object == OBJ_NONE {
            c.ground = GROUND_GRASS;
        }
        if h(0) < self.open_lot_probability {
            return c;
        }
        let gap = if h(1) < 0.55 { 0.0 } else { 1.5 + 6.0 * h(2) };
        let s_in = s - kb as f64 * self.building_block;
        let setback = if h(3) < 0.5 { 0.0 } else { 3.0 * h(4) };
        let depth = 8.0 + 8.0 * h(5);
        if s_in >= gap && beyond >= setback && beyond <= setback + depth {
            c.object = OBJ_BUILDING;
            c.ground = GROUND_SIDEWALK;
            c.top = self.building_min_height
                + (self.building_max_height - self.building_min_height) * h(6);
            c.variant = (h(7) * 16.0) as u32;
        }
        c
    }
}

/// The ray-marched grid: 3 words per cell (see the shader for the packing)
/// and one "highest surface" value per coarse block.
#[derive(Clone, Debug)]
pub struct WorldMap {
    pub origin_x: f64,
    pub origin_z: f64,
    pub cell: f64,
    pub nx: usize,
    pub nz: usize,
    pub ground_ref: f64,
    pub default_ground: f64,
    pub cells: Vec<u32>,
    pub blocks: Vec<f32>,
    pub block_nx: usize,
    pub block_nz: usize,
    /// The highest surface of the whole world (smallest y: y points down).
    pub top_y: f64,
}

struct Nearest {
    dist: f32,
    seg: u32,
}

impl WorldMap {
    /// Builds the grid around `path` (at least two points). With a
    /// `terrain`, the road height of a cell is the terrain's at the cell
    /// (so revisits and crossings agree); else that of the nearest path point.
    pub fn build(
        path: &[PathPoint],
        layout: &StreetLayout,
        preferred_cell: f64,
        terrain: Option<&Terrain>,
    ) -> Result<WorldMap> {
        if path.len() < 2 {
            bail!("the road centreline needs at least two points");
        }
        let margin = 60.0;
        let (mut x0, mut x1, mut z0, mut z1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in path {
            x0 = x0.min(p.x);
            x1 = x1.max(p.x);
            z0 = z0.min(p.z);
            z1 = z1.max(p.z);
        }
        let (x0, x1, z0, z1) = (x0 - margin, x1 + margin, z0 - margin, z1 + margin);
        let cell = preferred_cell.max(((x1 - x0) * (z1 - z0) / MAX_CELLS).sqrt());
        let nx = (((x1 - x0) / cell).ceil() as usize).div_ceil(BLOCK) * BLOCK;
        let nz = (((z1 - z0) / cell).ceil() as usize).div_ceil(BLOCK) * BLOCK;
        let n = nx * nz;
        let ground_ref = path.iter().map(|p| p.ground_y).sum::<f64>() / path.len() as f64;
        let band = layout.reach() + 4.0;

        // Nearest centreline segment of every cell within the band. A later
        // pass along the same street (a revisit) takes over a cell only if
        // clearly nearer, so the first pass's street is kept intact.
        let mut nearest: Vec<Nearest> = (0..n)
            .map(|_| Nearest {
                dist: f32::INFINITY,
                seg: u32::MAX,
            })
            .collect();
        let segs = path.len() - 1;
        let dir = |i: usize| {
            let (a, b) = (path[i], path[i + 1]);
            let l = ((b.x - a.x).powi(2) + (b.z - a.z).powi(2)).sqrt().max(1e-9);
            ((b.x - a.x) / l, (b.z - a.z) / l, l)
        };
        for i in 0..segs {
            let (a, b) = (path[i], path[i + 1]);
            let (ux, uz, len) = dir(i);
            let ix0 = (((a.x.min(b.x) - band - x0) / cell).floor().max(0.0)) as usize;
            let ix1 = (((a.x.max(b.x) + band - x0) / cell).ceil() as usize).min(nx - 1);
            let iz0 = (((a.z.min(b.z) - band - z0) / cell).floor().max(0.0)) as usize;
            let iz1 = (((a.z.max(b.z) + band - z0) / cell).ceil() as usize).min(nz - 1);
            for iz in iz0..=iz1 {
                let pz = z0 + (iz as f64 + 0.5) * cell;
                for ix in ix0..=ix1 {
                    let px = x0 + (ix as f64 + 0.5) * cell;
                    let u = (((px - a.x) * ux + (pz - a.z) * uz) / len).clamp(0.0, 1.0);
                    let (qx, qz) = (a.x + u * len * ux, a.z + u * len * uz);
                    let dist = ((px - qx).powi(2) + (pz - qz).powi(2)).sqrt();
                    if dist > band {
                        continue;
                    }
                    let cur = &mut nearest[iz * nx + ix];
                    let wins = if cur.seg == u32::MAX {
                        true
                    } else {
                        let j = cur.seg as usize;
                        let (vx, vz, _) = dir(j);
                        let revisit =
                            (path[i].s - path[j].s).abs() > 40.0 && (ux * vx + uz * vz).abs() > 0.8;
                        (dist as f32) < cur.dist - if revisit { 2.5 } else { 0.0 }
                    };
                    if wins {
                        *cur = Nearest {
                            dist: dist as f32,
                            seg: i as u32,
                        };
                    }
                }
            }
        }

        let mut cells = vec![0u32; n * 3];
        let mut assigned = vec![false; n];
        let mut queue = VecDeque::new();
        let mut top_y = f64::MAX;
        for iz in 0..nz {
            let pz = z0 + (iz as f64 + 0.5) * cell;
            for ix in 0..nx {
                let idx = iz * nx + ix;
                let near = &nearest[idx];
                if near.seg == u32::MAX {
                    continue;
                }
                let px = x0 + (ix as f64 + 0.5) * cell;
                let i = near.seg as usize;
                let (a, b) = (path[i], path[i + 1]);
                let (ux, uz, len) = dir(i);
                let u = (((px - a.x) * ux + (pz - a.z) * uz) / len).clamp(0.0, 1.0);
                let s = a.s + u * (b.s - a.s);
                let (qx, qz) = (a.x + u * len * ux, a.z + u * len * uz);
                // Right of the driving direction is (uz, -ux) in (x, z).
                let side = (px - qx) * uz - (pz - qz) * ux;
                let d = if side >= 0.0 {
                    near.dist as f64
                } else {
                    -(near.dist as f64)
                };
                let road_y = match terrain {
                    Some(t) => CAMERA_HEIGHT + t.at(px, pz),
                    None => a.ground_y + u * (b.ground_y - a.ground_y),
                };
                let content = layout.content(s, d, cell);
                let ground = road_y - content.raise;
                let packed = pack_cell(s, d, ground - ground_ref, &content)?;
                cells[idx * 3..idx * 3 + 3].copy_from_slice(&packed);
                top_y = top_y.min(ground - content.top);
                assigned[idx] = true;
                queue.push_back(idx);
            }
        }
        // Cells beyond the band: grass at the height of the nearest built
        // cell, so hills do not open holes behind the buildings.
        while let Some(idx) = queue.pop_front() {
            let (ix, iz) = (idx % nx, idx / nx);
            let src = [cells[idx * 3], cells[idx * 3 + 1]];
            let neighbours = [
                (ix > 0).then(|| idx - 1),
                (ix + 1 < nx).then(|| idx + 1),
                (iz > 0).then(|| idx - nx),
                (iz + 1 < nz).then(|| idx + nx),
            ];
            for nb in neighbours.into_iter().flatten() {
                if !assigned[nb] {
                    assigned[nb] = true;
                    cells[nb * 3] = src[0];
                    cells[nb * 3 + 1] = src[1];
                    cells[nb * 3 + 2] = GROUND_GRASS;
                    queue.push_back(nb);
                }
            }
        }
        let (block_nx, block_nz) = (nx / BLOCK, nz / BLOCK);
        let mut blocks = vec![f32::MAX; block_nx * block_nz];
        for iz in 0..nz {
            for ix in 0..nx {
                let idx = iz * nx + ix;
                let (ground, top) = unpack_heights(&cells[idx * 3..idx * 3 + 3], ground_ref);
                let b = &mut blocks[(iz / BLOCK) * block_nx + ix / BLOCK];
                *b = b.min((ground - top) as f32);
            }
        }
        if top_y == f64::MAX {
            top_y = ground_ref;
        }
        Ok(WorldMap {
            origin_x: x0,
            origin_z: z0,
            cell,
            nx,
            nz,
            ground_ref,
            default_ground: ground_ref,
            cells,
            blocks,
            block_nx,
            block_nz,
            top_y,
        })
    }

    /// Ground height (map y) of the cell containing (x, z), if inside.
    pub fn ground_y_at(&self, x: f64, z: f64) -> Option<f64> {
        let ix = ((x - self.origin_x) / self.cell).floor();
        let iz = ((z - self.origin_z) / self.cell).floor();
        if ix < 0.0 || iz < 0.0 || ix as usize >= self.nx || iz as usize >= self.nz {
            return None;
        }
        let idx = iz as usize * self.nx + ix as usize;
        Some(unpack_heights(&self.cells[idx * 3..idx * 3 + 3], self.ground_ref).0)
    }

    /// The (ground kind, object kind) of the cell containing (x, z).
    pub fn kinds_at(&self, x: f64, z: f64) -> Option<(u32, u32)> {
        let ix = ((x - self.origin_x) / self.cell).floor();
        let iz = ((z - self.origin_z) / self.cell).floor();
        if ix < 0.0 || iz < 0.0 || ix as usize >= self.nx || iz as usize >= self.nz {
            return None;
        }
        let w = self.cells[(iz as usize * self.nx + ix as usize) * 3 + 2];
        Some((w & 3, (w >> 2) & 7))
    }
}

fn pack_cell(s: f64, d: f64, ground_rel: f64, c: &CellContent) -> Result<[u32; 3]> {
    let d_fix = (d * D_UNITS_PER_M)
        .round()
        .clamp(i16::MIN as f64, i16::MAX as f64) as i16;
    let g = (ground_rel / GROUND_M_PER_UNIT).round();
    if g < i16::MIN as f64 || g > i16::MAX as f64 {
        bail!(
            "road height varies by more than {:.0} m: too steep for the synthetic world",
            i16::MAX as f64 * GROUND_M_PER_UNIT
        );
    }
    let g_fix = g as i16;
    let top_cm = (c.top * 100.0).round().clamp(0.0, 65535.0) as u32;
    Ok([
        (s as f32).to_bits(),
        (d_fix as u16 as u32) | ((g_fix as u16 as u32) << 16),
        (c.ground & 3) | ((c.object & 7) << 2) | ((c.variant & 15) << 5) | (top_cm << 16),
    ])
}

/// (ground y, height of the standing object) of a packed cell.
fn unpack_heights(w: &[u32], ground_ref: f64) -> (f64, f64) {
    let g = ((w[1] >> 16) as u16 as i16) as f64 * GROUND_M_PER_UNIT + ground_ref;
    let top = (w[2] >> 16) as f64 / 100.0;
    let object = (w[2] >> 2) & 7;
    (g, if object == OBJ_NONE { 0.0 } else { top })
}

/// Seeded layout of one sequence.
pub fn layout_for(seed: u64) -> StreetLayout {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_1a70);
    StreetLayout::random(&mut rng)
}
