//! Per-sequence look of the synthetic world: sun, sky, fog, exposure and the
//! colours of every material, drawn from the sequence's seed, and packed
//! with the grid description into the renderer's `scene` buffer.

use super::world::{StreetLayout, WorldMap};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[derive(Clone, Debug, serde::Serialize)]
pub struct Appearance {
    /// Unit vector towards the sun in the map frame (y down: negative y is up).
    pub sun_dir: [f64; 3],
    pub sun_colour: [f64; 3],
    pub ambient: [f64; 3],
    pub sky_zenith: [f64; 3],
    pub sky_horizon: [f64; 3],
    pub asphalt: [f64; 3],
    pub asphalt_variation: f64,
    pub marking: [f64; 3],
    pub sidewalk: [f64; 3],
    pub kerb: [f64; 3],
    pub grass: [f64; 3],
    pub pole: [f64; 3],
    pub trunk: [f64; 3],
    pub leaves: [f64; 3],
    pub window: [f64; 3],
    pub buildings: Vec<[f64; 3]>,
    pub cars: Vec<[f64; 3]>,
    pub fog_density: f64,
    pub exposure: f64,
    pub sensor_noise: f64,
    pub cloudiness: f64,
    pub texture_seed: u32,
    pub max_distance: f64,
}

fn jitter(rng: &mut ChaCha8Rng, c: [f64; 3], amount: f64) -> [f64; 3] {
    let k = 1.0 + rng.random_range(-amount..amount);
    c.map(|v| (v * k * (1.0 + rng.random_range(-amount..amount) * 0.5)).clamp(0.0, 1.5))
}

impl Appearance {
    pub fn random(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xa99e_a7a2);
        let elevation: f64 = rng.random_range(15.0f64..65.0).to_radians();
        let azimuth: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let sun_dir = [
            elevation.cos() * azimuth.sin(),
            -elevation.sin(),
            elevation.cos() * azimuth.cos(),
        ];
        let overcast: f64 = rng.random_range(0.0..1.0);
        let warm = rng.random_range(0.0..0.25);
        let sun_strength = 1.6 - 1.1 * overcast;
        let sun_colour = [
            sun_strength * (1.0 + warm * 0.3),
            sun_strength,
            sun_strength * (1.0 - warm * 0.5),
        ];
        let ambient_strength = 0.3 + 0.4 * overcast;
        let sky_zenith = jitter(
            &mut rng,
            [
                0.25 + 0.4 * overcast,
                0.42 + 0.3 * overcast,
                0.75 + 0.05 * overcast,
            ],
            0.1,
        );
        let sky_horizon = jitter(
            &mut rng,
            [0.7 + 0.15 * overcast, 0.75 + 0.1 * overcast, 0.82],
            0.06,
        );
        let ambient = [
            ambient_strength * sky_zenith[0].max(0.5),
            ambient_strength * sky_zenith[1].max(0.55),
            ambient_strength * sky_zenith[2],
        ];
        let grey = rng.random_range(0.18..0.38);
        let asphalt = jitter(&mut rng, [grey, grey, grey * 1.04], 0.05);
        let buildings = (0..16)
            .map(|_| {
                let base = match rng.random_range(0..5) {
                    0 => [0.75, 0.7, 0.62],  // sandstone
                    1 => [0.62, 0.32, 0.24], // brick
                    2 => [0.8, 0.8, 0.78],   // render
                    3 => [0.5, 0.52, 0.55],  // concrete
                    _ => [0.72, 0.6, 0.45],  // ochre
                };
                jitter(&mut rng, base, 0.18)
            })
            .collect();
        let cars = (0..16)
            .map(|_| {
                let base = match rng.random_range(0..7) {
                    0 => [0.85, 0.85, 0.85],
                    1 => [0.08, 0.08, 0.09],
                    2 => [0.45, 0.46, 0.48],
                    3 => [0.55, 0.08, 0.07],
                    4 => [0.1, 0.18, 0.45],
                    5 => [0.2, 0.35, 0.25],
                    _ => [0.65, 0.6, 0.5],
                };
                jitter(&mut rng, base, 0.12)
            })
            .collect();
        Appearance {
            sun_dir,
            sun_colour,
            ambient,
            sky_zenith,
            sky_horizon,
            asphalt,
            asphalt_variation: rng.random_range(0.05..0.25),
            marking: jitter(&mut rng, [0.9, 0.9, 0.86], 0.08),
            sidewalk: jitter(&mut rng, [0.62, 0.6, 0.57], 0.12),
            kerb: jitter(&mut rng, [0.7, 0.7, 0.68], 0.08),
            grass: jitter(&mut rng, [0.22, 0.38, 0.12], 0.2),
            pole: jitter(&mut rng, [0.45, 0.47, 0.5], 0.15),
            trunk: jitter(&mut rng, [0.32, 0.22, 0.14], 0.15),
            leaves: jitter(&mut rng, [0.16, 0.34, 0.1], 0.25),
            window: jitter(&mut rng, [0.16, 0.2, 0.26], 0.2),
            buildings,
            cars,
            fog_density: rng.random_range(0.001..0.005),
            exposure: rng.random_range(1.2..2.0),
            sensor_noise: rng.random_range(0.004..0.02),
            cloudiness: rng.random_range(0.0..1.0),
            texture_seed: rng.random(),
            max_distance: 160.0,
        }
    }
}

/// Floats in the scene buffer (the shader indexes them by these offsets).
pub const SCENE_FLOATS: usize = 196;
pub const MAX_MARKERS: usize = 8;

/// Packs the grid description, the layout and the appearance. `markers`
/// are (x, z, radius) discs in the map frame painted on the ground.
pub fn scene_buffer(
    world: &WorldMap,
    layout: &StreetLayout,
    look: &Appearance,
    markers: &[[f64; 3]],
) -> Vec<f32> {
    let mut v = vec![0f32; SCENE_FLOATS];
    let mut put = |i: usize, x: f64| v[i] = x as f32;
    put(0, world.origin_x);
    put(1, world.origin_z);
    put(2, world.cell);
    put(3, world.nx as f64);
    put(4, world.nz as f64);
    put(5, world.block_nx as f64);
    put(6, world.block_nz as f64);
    put(7, world.ground_ref);
    put(8, world.default_ground);
    put(9, world.top_y - 0.05);
    put(10, look.max_distance);
    put(11, look.fog_density);
    put(12, look.texture_seed as f64);
    put(13, look.exposure);
    put(14, look.sensor_noise);
    put(15, look.cloudiness);
    let triples = [
        (16, look.sun_dir),
        (19, look.sun_colour),
        (22, look.ambient),
        (25, look.sky_zenith),
        (28, look.sky_horizon),
        (31, look.asphalt),
        (34, look.marking),
        (37, look.sidewalk),
        (40, look.kerb),
        (43, look.grass),
        (46, look.pole),
        (49, look.trunk),
        (52, look.leaves),
        (55, look.window),
    ];
    for (i, c) in triples {
        for k in 0..3 {
            put(i + k, c[k]);
        }
    }
    put(58, look.asphalt_variation);
    put(59, layout.lane_width);
    put(60, layout.line_width);
    put(61, layout.dash_length);
    put(62, layout.dash_period);
    put(63, layout.parking_width);
    for (j, c) in look.buildings.iter().enumerate().take(16) {
        for k in 0..3 {
            put(64 + j * 3 + k, c[k]);
        }
    }
    for (j, c) in look.cars.iter().enumerate().take(16) {
        for k in 0..3 {
            put(112 + j * 3 + k, c[k]);
        }
    }
    let n = markers.len().min(MAX_MARKERS);
    put(160, n as f64);
    for (j, m) in markers.iter().take(n).enumerate() {
        put(161 + j * 4, m[0]);
        put(162 + j * 4, m[1]);
        put(163 + j * 4, m[2]);
    }
    v
}
