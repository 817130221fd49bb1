//! Camera trajectories for the synthetic world: a procedural driving model
//! (10 Hz, speeds 0-15 m/s with bounded accelerations, stops, turns of
//! different radii, pitch and roll from the road and the body) or the poses
//! of a KITTI pose file.
//!
//! Everything here lives in the *map frame*: KITTI's camera axes (x right,
//! y down, z forward), the ground roughly the plane y = +1.65 under the
//! first camera. The written poses are relative to frame 0
//! (`P_i = M_0^-1 M_i`), as KITTI's are.

use crate::lie::Pose;
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Camera height above the road (KITTI's colour cameras: about 1.65 m).
pub const CAMERA_HEIGHT: f64 = 1.65;
/// Frame rate of the driving model and of `times.txt`.
pub const FRAME_HZ: f64 = 10.0;
/// Spacing of the centreline polyline the world is built around.
pub const PATH_SPACING: f64 = 1.0;

/// A point of the road centreline (where the camera drives) in the map frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathPoint {
    pub x: f64,
    pub z: f64,
    /// Ground height (map y, pointing down) under this point.
    pub ground_y: f64,
    /// Arc length from the start of the path.
    pub s: f64,
}

/// What the world and the written files need from a trajectory.
#[derive(Clone, Debug)]
pub struct Trajectory {
    /// Camera-to-map pose of every frame.
    pub map_poses: Vec<Pose>,
    /// The road centreline, at roughly [`PATH_SPACING`].
    pub path: Vec<PathPoint>,
    /// Where it came from, for `synth.json`.
    pub source: String,
    /// Road height over the plane, when it is a function of position
    /// (procedural worlds); else the road follows `path`'s heights.
    pub terrain: Option<Terrain>,
}

impl Trajectory {
    /// KITTI poses: camera-to-world of frame 0.
    pub fn kitti_poses(&self) -> Vec<Pose> {
        let m0_inv = self.map_poses[0].inverse();
        self.map_poses.iter().map(|m| &m0_inv * m).collect()
    }
}

/// Knobs of the procedural model.
#[derive(Clone, Debug, serde::Serialize)]
pub struct DrivingModel {
    pub max_speed: f64,
    pub max_accel: f64,
    pub max_brake: f64,
    pub lateral_accel: f64,
    pub stop_probability: f64,
    /// Insert closed block loops so that routes revisit earlier places.
    pub loops: bool,
}

impl Default for DrivingModel {
    fn default() -> Self {
        DrivingModel {
            max_speed: 15.0,
            max_accel: 2.0,
            max_brake: 3.5,
            lateral_accel: 2.5,
            stop_probability: 0.12,
            loops: false,
        }
    }
}

/// Piecewise-constant curvature: straight (`curvature` 0) or circular arc.
#[derive(Clone, Copy, Debug)]
struct Piece {
    length: f64,
    curvature: f64,
}

fn route(rng: &mut ChaCha8Rng, min_length: f64, loops: bool) -> Vec<Piece> {
    let mut pieces = Vec::new();
    let mut total = 0.0;
    let mut since_loop = 0.0;
    let mut loops_made = 0;
    pieces.push(Piece {
        length: rng.random_range(20.0..60.0),
        curvature: 0.0,
    });
    while total < min_length {
        let before = pieces.len();
        // The first loop starts early so that short sequences revisit too.
        let loop_gap = if loops_made == 0 {
            rng.random_range(30.0..80.0)
        } else {
            rng.random_range(150.0..300.0)
        };
        if loops && since_loop > loop_gap {
            // A block loop: four equal-radius turns the same way with equal
            // opposite sides comes back exactly onto the first side, which
            // is then driven again (as KITTI 00 revisits its streets).
            let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let radius: f64 = rng.random_range(8.0..15.0);
            let a = rng.random_range(40.0..90.0);
            let b = rng.random_range(30.0..70.0);
            let quarter = std::f64::consts::FRAC_PI_2 * radius;
            for side in [a, b, a, b] {
                pieces.push(Piece {
                    length: side,
                    curvature: 0.0,
                });
                pieces.push(Piece {
                    length: quarter,
                    curvature: sign / radius,
                });
            }
            pieces.push(Piece {
                length: a * rng.random_range(0.6..1.0),
                curvature: 0.0,
            });
            since_loop = 0.0;
            loops_made += 1;
        } else {
            match rng.random_range(0..10) {
                0..=3 => pieces.push(Piece {
                    length: rng.random_range(30.0..180.0),
                    curvature: 0.0,
                }),
                4..=6 => {
                    // A junction turn, left or right, tight or wide.
                    let radius: f64 = rng.random_range(8.0..45.0);
                    let angle: f64 = rng.random_range(30.0f64..100.0).to_radians();
                    let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                    pieces.push(Piece {
                        length: radius * angle,
                        curvature: sign / radius,
                    });
                }
                _ => {
                    // A long gentle bend.
                    let radius: f64 = rng.random_range(120.0..400.0);
                    let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                    pieces.push(Piece {
                        length: rng.random_range(40.0..140.0),
                        curvature: sign / radius,
                    });
                }
            }
        }
        for p in &pieces[before..] {
            total += p.length;
            since_loop += p.length;
        }
    }
    pieces
}

/// Heading angle theta: forward = (sin theta, 0, cos theta); positive
/// curvature turns right (towards +x).
fn integrate(pieces: &[Piece], step: f64) -> Vec<(f64, f64, f64, f64)> {
    // (x, z, heading, s), sampled every `step` with exact arc geometry.
    let mut out = vec![(0.0, 0.0, 0.0, 0.0)];
    let (mut x, mut z, mut th, mut s) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for p in pieces {
        let n = (p.length / step).ceil().max(1.0) as usize;
        let ds = p.length / n as f64;
        for _ in 0..n {
            if p.curvature == 0.0 {
                x += ds * th.sin();
                z += ds * th.cos();
            } else {
                let th1 = th + p.curvature * ds;
                x += (th.cos() - th1.cos()) / p.curvature;
                z += (th1.sin() - th.sin()) / p.curvature;
                th = th1;
            }
            s += ds;
            out.push((x, z, th, s));
        }
    }
    out
}

/// Rotation camera-to-map from heading (about y), pitch (about x), roll (about z).
pub fn camera_rotation(heading: f64, pitch: f64, roll: f64) -> Matrix3<f64> {
    let (sh, ch) = heading.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sr, cr) = roll.sin_cos();
    let yaw = Matrix3::new(ch, 0.0, sh, 0.0, 1.0, 0.0, -sh, 0.0, ch);
    let pit = Matrix3::new(1.0, 0.0, 0.0, 0.0, cp, -sp, 0.0, sp, cp);
    let rol = Matrix3::new(cr, -sr, 0.0, sr, cr, 0.0, 0.0, 0.0, 1.0);
    yaw * pit * rol
}

/// Smooth random signal: a few sinusoids of random phase.
struct Wiggle {
    terms: Vec<(f64, f64, f64)>,
}

impl Wiggle {
    fn new(rng: &mut ChaCha8Rng, amplitude: f64, min_period: f64, max_period: f64) -> Self {
        let terms = (0..3)
            .map(|_| {
                let period: f64 = rng.random_range(min_period..max_period);
                (
                    amplitude / 3.0,
                    std::f64::consts::TAU / period,
                    rng.random_range(0.0..std::f64::consts::TAU),
                )
            })
            .collect();
        Wiggle { terms }
    }
    fn at(&self, u: f64) -> f64 {
        self.terms
            .iter()
            .map(|(a, w, p)| a * (w * u + p).sin())
            .sum()
    }
}

/// Smooth terrain height over the ground plane: a few plane waves of random
/// direction. A function of position (not of arc length), so a route that
/// comes back to a place finds the road at the same height.
#[derive(Clone, Debug)]
pub struct Terrain {
    waves: Vec<(f64, f64, f64, f64)>,
}

impl Terrain {
    fn new(rng: &mut ChaCha8Rng, amplitude: f64, min_period: f64, max_period: f64) -> Self {
        let waves = (0..3)
            .map(|_| {
                let period: f64 = rng.random_range(min_period..max_period);
                let angle: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                let k = std::f64::consts::TAU / period;
                (
                    amplitude / 3.0,
                    k * angle.cos(),
                    k * angle.sin(),
                    rng.random_range(0.0..std::f64::consts::TAU),
                )
            })
            .collect();
        Terrain { waves }
    }
    /// Height offset (map y, down) of the road surface at (x, z).
    pub fn at(&self, x: f64, z: f64) -> f64 {
        self.waves
            .iter()
            .map(|(a, kx, kz, p)| a * (kx * x + kz * z + p).sin())
            .sum()
    }
    /// Slope along the unit direction (fx, fz).
    fn slope(&self, x: f64, z: f64, fx: f64, fz: f64) -> f64 {
        self.waves
            .iter()
            .map(|(a, kx, kz, p)| a * (kx * fx + kz * fz) * (kx * x + kz * z + p).cos())
            .sum()
    }
}

/// Interpolates the sampled centreline at arc length `s`.
fn sample_at(samples: &[(f64, f64, f64, f64)], s: f64) -> (f64, f64, f64) {
    let step = samples[1].3 - samples[0].3;
    let i = ((s / step) as usize).min(samples.len() - 2);
    // Pieces have slightly different sample spacings; walk to the bracket.
    let mut i = i;
    while i > 0 && samples[i].3 > s {
        i -= 1;
    }
    while i + 2 < samples.len() && samples[i + 1].3 < s {
        i += 1;
    }
    let (a, b) = (samples[i], samples[i + 1]);
    let f = ((s - a.3) / (b.3 - a.3)).clamp(0.0, 1.0);
    (
        a.0 + f * (b.0 - a.0),
        a.1 + f * (b.1 - a.1),
        a.2 + f * (b.2 - a.2),
    )
}

/// The procedural driving model: `frames` poses at 10 Hz.
pub fn procedural(frames: usize, model: &DrivingModel, seed: u64) -> Trajectory {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let max_length = frames as f64 * model.max_speed / FRAME_HZ + 100.0;
    let pieces = route(&mut rng, max_length, model.loops);
    let samples = integrate(&pieces, 0.25);
    let curvature_at = |s: f64| -> f64 {
        let mut acc = 0.0;
        for p in &pieces {
            if s < acc + p.length {
                return p.curvature;
            }
            acc += p.length;
        }
        0.0
    };
    let elevation = Terrain::new(&mut rng, 2.5, 150.0, 450.0);
    let pitch_noise = Wiggle::new(&mut rng, 0.006, 1.5, 6.0);
    let roll_noise = Wiggle::new(&mut rng, 0.005, 1.5, 6.0);
    let bounce = Wiggle::new(&mut rng, 0.012, 0.8, 3.0);

    // Speed: cruise targets held for a while, occasional stops, slowed by
    // the curvature ahead so the lateral acceleration stays bounded.
    let dt = 1.0 / FRAME_HZ;
    let mut v: f64 = rng.random_range(0.0..8.0);
    let mut s = 0.0;
    let mut target: f64 = rng.random_range(4.0..model.max_speed);
    let mut hold = rng.random_range(30..150);
    let mut accel_prev = 0.0f64;
    let mut states = Vec::with_capacity(frames);
    for _ in 0..frames {
        if hold == 0 {
            if rng.random_bool(model.stop_probability) {
                target = 0.0;
                hold = rng.random_range(40..100);
            } else {
                target = rng.random_range(2.0..model.max_speed);
                hold = rng.random_range(40..200);
            }
        }
        hold -= 1;
        let mut limit = target;
        for ahead in [0.0, 10.0, 20.0, 30.0] {
            let k = curvature_at(s + ahead).abs();
            if k > 0.0 {
                limit = limit.min((model.lateral_accel / k).sqrt().max(3.0) + ahead * 0.15);
            }
        }
        let wanted = (limit - v) * 0.8;
        let accel_raw = wanted.clamp(-model.max_brake, model.max_accel);
        // Bounded jerk so speed changes look like a driver, not a step.
        let accel = accel_prev + (accel_raw - accel_prev).clamp(-0.6, 0.6);
        accel_prev = accel;
        let lateral = v * v * curvature_at(s);
        states.push((s, accel, lateral));
        v = (v + accel * dt).clamp(0.0, model.max_speed);
        s += v * dt;
    }

    let mut map_poses = Vec::with_capacity(frames);
    for (k, &(s, accel, lateral)) in states.iter().enumerate() {
        let (x, z, heading) = sample_at(&samples, s);
        let ground = CAMERA_HEIGHT + elevation.at(x, z);
        let grade = elevation.slope(x, z, heading.sin(), heading.cos());
        let time = k as f64 * dt;
        // Body pitch: nose dips when braking; roll outwards in turns.
        let pitch = -grade.atan() + pitch_noise.at(time) + 0.004 * accel;
        let roll = roll_noise.at(time) - 0.006 * lateral;
        let r = camera_rotation(heading, pitch, roll);
        let c = Vector3::new(x, ground - CAMERA_HEIGHT + bounce.at(time), z);
        map_poses.push(Pose::new(r, c));
    }
    let end = states.last().map(|s| s.0).unwrap_or(0.0) + 80.0;
    let mut path = Vec::new();
    let mut next = 0.0;
    for &(x, z, _, s) in &samples {
        if s + 1e-9 >= next && s <= end {
            path.push(PathPoint {
                x,
                z,
                ground_y: CAMERA_HEIGHT + elevation.at(x, z),
                s,
            });
            next = s + PATH_SPACING;
        }
    }
    Trajectory {
        map_poses,
        path,
        source: "procedural".into(),
        terrain: Some(elevation),
    }
}

/// The poses of a KITTI pose file; the map frame is its frame-0 frame.
/// The road follows the camera positions (ground 1.65 m below the camera),
/// extended straight ahead past the last frame.
pub fn from_poses(poses: &[Pose], source: &str) -> Trajectory {
    let mut path: Vec<PathPoint> = Vec::new();
    let push = |path: &mut Vec<PathPoint>, x: f64, z: f64, gy: f64| {
        let s = match path.last() {
            Some(p) => p.s + ((x - p.x).powi(2) + (z - p.z).powi(2)).sqrt(),
            None => 0.0,
        };
        path.push(PathPoint {
            x,
            z,
            ground_y: gy,
            s,
        });
    };
    // The ground is below the camera along its own down axis.
    let ground_of = |p: &Pose| p.t + p.r * Vector3::new(0.0, CAMERA_HEIGHT, 0.0);
    for p in poses {
        let g = ground_of(p);
        let far = match path.last() {
            Some(last) => ((g.x - last.x).powi(2) + (g.z - last.z).powi(2)).sqrt() >= PATH_SPACING,
            None => true,
        };
        if far {
            push(&mut path, g.x, g.z, g.y);
        }
    }
    if let Some(last) = poses.last() {
        let g = ground_of(last);
        let fwd = last.r * Vector3::new(0.0, 0.0, 1.0);
        let n = (fwd.x * fwd.x + fwd.z * fwd.z).sqrt().max(1e-9);
        for k in 1..=80 {
            let d = k as f64 * PATH_SPACING;
            push(&mut path, g.x + fwd.x / n * d, g.z + fwd.z / n * d, g.y);
        }
    }
    Trajectory {
        map_poses: poses.to_vec(),
        path,
        source: source.to_string(),
        terrain: None,
    }
}

/// Revisits: for every frame j, the earliest-best frame i at least
/// `min_gap` frames earlier whose camera is within `radius` metres
/// (horizontal). Returns (j, i, distance).
pub fn revisits(poses: &[Pose], min_gap: usize, radius: f64) -> Vec<(usize, usize, f64)> {
    use std::collections::BTreeMap;
    let key = |p: &Pose| {
        (
            (p.t.x / radius).floor() as i64,
            (p.t.z / radius).floor() as i64,
        )
    };
    let mut buckets: BTreeMap<(i64, i64), Vec<usize>> = BTreeMap::new();
    for (i, p) in poses.iter().enumerate() {
        buckets.entry(key(p)).or_default().push(i);
    }
    let mut out = Vec::new();
    for (j, pj) in poses.iter().enumerate() {
        let (kx, kz) = key(pj);
        let mut best: Option<(usize, f64)> = None;
        for dx in -1..=1 {
            for dz in -1..=1 {
                if let Some(list) = buckets.get(&(kx + dx, kz + dz)) {
                    for &i in list {
                        if i + min_gap > j {
                            continue;
                        }
                        let d = ((pj.t.x - poses[i].t.x).powi(2) + (pj.t.z - poses[i].t.z).powi(2))
                            .sqrt();
                        if d <= radius && best.is_none_or(|(_, bd)| d < bd) {
                            best = Some((i, d));
                        }
                    }
                }
            }
        }
        if let Some((i, d)) = best {
            out.push((j, i, d));
        }
    }
    out
}
