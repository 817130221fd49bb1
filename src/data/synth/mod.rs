//! `uvo synth`: a synthetic driving world rendered by the engine's own WGSL
//! ray caster and written in the KITTI odometry layout with exact poses.
//!
//! Per sequence: a trajectory (procedural driving model or a pose file), a
//! street layout and a look drawn from the sequence seed, a world grid built
//! around the road, frames rendered on the GPU, then
//! `sequences/NN/{image_2/*.png, calib.txt, times.txt, loops.txt}`,
//! `poses/NN.txt` and one `synth.json` with every parameter and the seed;
//! with `flow`, also the ground-truth optical flow of every frame pair
//! (`sequences/NN/flow/*.png`, see [`crate::data::flow`]).

pub mod appearance;
pub mod depth_flow;
pub mod render;
pub mod trajectory;
pub mod world;

use crate::data::calib::{Calib, Intrinsics, CAMERA_OFFSETS};
use crate::data::flow::{flow_path, write_flow_png, FlowField};
use crate::files::write_atomic;
use crate::gpu::Gpu;
use crate::lie::c_format::format_c_exp;
use crate::lie::pose_file::format_poses;
use crate::lie::Pose;
use anyhow::{bail, Context, Result};
use appearance::Appearance;
use std::path::{Path, PathBuf};
use trajectory::{DrivingModel, Trajectory};
use world::{StreetLayout, WorldMap};

/// Frames at least this far apart count as a revisit when within `LOOP_RADIUS`.
pub const LOOP_MIN_GAP: usize = 300;
pub const LOOP_RADIUS: f64 = 4.0;

#[derive(Clone, Debug, serde::Serialize)]
pub struct SynthConfig {
    /// Not recorded in `synth.json`: the same world written elsewhere is the same bytes.
    #[serde(skip)]
    pub out: PathBuf,
    pub sequences: usize,
    /// Frames per sequence; with a trajectory file, None takes all its poses.
    pub frames: Option<usize>,
    pub width: u32,
    pub height: u32,
    pub seed: u64,
    pub trajectory: Option<PathBuf>,
    pub loops: bool,
    /// Supersampling per axis (1 = one ray per pixel).
    pub samples: u32,
    /// Number of the first sequence written (`00` by default).
    pub first_sequence: usize,
    /// Preferred world cell size (metres); large worlds get coarser cells.
    pub cell_size: f64,
    /// Magenta ground discs (x, z, radius) in the map frame, for geometry tests.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub markers: Vec<[f64; 3]>,
    /// Also write the ground-truth flow of every frame pair. Left out of
    /// `synth.json` when off, so a run without it writes the bytes it always did.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub flow: bool,
    /// Replace a non-empty `out` (refused otherwise). Not recorded.
    #[serde(skip)]
    pub overwrite: bool,
}

impl SynthConfig {
    pub fn new(out: impl Into<PathBuf>) -> Self {
        SynthConfig {
            out: out.into(),
            sequences: 1,
            frames: None,
            width: 416,
            height: 128,
            seed: 0,
            trajectory: None,
            loops: false,
            samples: 1,
            first_sequence: 0,
            cell_size: 0.25,
            markers: Vec::new(),
            flow: false,
            overwrite: false,
        }
    }
}

/// Default frames of a procedural sequence.
pub const DEFAULT_FRAMES: usize = 500;

/// Everything that decides one sequence, before rendering.
pub struct SequencePlan {
    pub name: String,
    pub seed: u64,
    pub trajectory: Trajectory,
    pub layout: StreetLayout,
    pub look: Appearance,
    pub world: WorldMap,
    /// KITTI poses (camera 0 to frame-0 camera 0).
    pub poses: Vec<Pose>,
    pub revisits: Vec<(usize, usize, f64)>,
    pub calib: Calib,
}

fn sequence_seed(seed: u64, index: usize) -> u64 {
    let mut z = seed ^ (index as u64).wrapping_mul(0x9e3779b97f4a7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
    z ^ (z >> 31)
}

pub fn sequence_name(index: usize) -> String {
    format!("{index:02}")
}

/// Plans sequence `index` (0-based within this run).
pub fn plan_sequence(
    cfg: &SynthConfig,
    index: usize,
    file_poses: Option<&[Pose]>,
) -> Result<SequencePlan> {
    let seed = sequence_seed(cfg.seed, index);
    let trajectory = match file_poses {
        Some(all) => {
            let n = cfg.frames.unwrap_or(all.len());
            if n < 2 || n > all.len() {
                bail!(
                    "--frames {n}: the trajectory file has {} poses (need 2..={})",
                    all.len(),
                    all.len()
                );
            }
            let source = cfg
                .trajectory
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default();
            trajectory::from_poses(&all[..n], &source)
        }
        None => {
            let n = cfg.frames.unwrap_or(DEFAULT_FRAMES);
            if n < 2 {
                bail!("--frames {n}: a sequence needs at least 2 frames");
            }
            let model = DrivingModel {
                loops: cfg.loops,
                ..DrivingModel::default()
            };
            trajectory::procedural(n, &model, seed)
        }
    };
    let layout = world::layout_for(seed);
    let look = Appearance::random(seed);
    let world = WorldMap::build(
        &trajectory.path,
        &layout,
        cfg.cell_size,
        trajectory.terrain.as_ref(),
    )?;
    let poses = trajectory.kitti_poses();
    let revisits = trajectory::revisits(&poses, LOOP_MIN_GAP, LOOP_RADIUS);
    let calib = Calib::stereo_rig(Intrinsics::kitti_scaled(cfg.width, cfg.height));
    Ok(SequencePlan {
        name: sequence_name(cfg.first_sequence + index),
        seed,
        trajectory,
        layout,
        look,
        world,
        poses,
        revisits,
        calib,
    })
}

/// Encodes RGBA8 pixels as an RGB PNG (deterministic: fixed settings).
pub fn encode_png(rgba: &[u8], width: u32, height: u32) -> Result<Vec<u8>> {
    use image::ImageEncoder;
    let rgb: Vec<u8> = rgba
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    let mut bytes = Vec::new();
    image::codecs::png::PngEncoder::new_with_quality(
        &mut bytes,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Sub,
    )
    .write_image(&rgb, width, height, image::ExtendedColorType::Rgb8)
    .context("PNG encoding failed")?;
    Ok(bytes)
}

#[derive(serde::Serialize)]
struct SequenceRecord<'a> {
    name: &'a str,
    seed: u64,
    frames: usize,
    trajectory: &'a str,
    distance_m: f64,
    revisits: usize,
    world_from_frame0: [f64; 12],
    world: WorldRecord,
    layout: &'a StreetLayout,
    appearance: &'a Appearance,
    #[serde(skip_serializing_if = "Option::is_none")]
    flow_valid_share: Option<f64>,
}

#[derive(serde::Serialize)]
struct WorldRecord {
    origin_x: f64,
    origin_z: f64,
    cell_m: f64,
    nx: usize,
    nz: usize,
}

#[derive(serde::Serialize)]
struct SynthRecord<'a> {
    generator: &'static str,
    version: u32,
    config: &'a SynthConfig,
    camera: CameraRecord,
    #[serde(skip_serializing_if = "Option::is_none")]
    flow: Option<FlowRecord>,
    sequences: Vec<SequenceRecord<'a>>,
}

#[derive(serde::Serialize)]
struct FlowRecord {
    files: &'static str,
    format: &'static str,
    invalid: &'static str,
    depth_tolerance: f64,
}

#[derive(serde::Serialize)]
struct CameraRecord {
    image: &'static str,
    width: u32,
    height: u32,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    height_above_road_m: f64,
    rate_hz: f64,
    pixel_centres: &'static str,
}

/// What a run produced.
pub struct SynthSummary {
    pub frames: usize,
    pub render_seconds: f64,
    pub sequences: Vec<String>,
    /// Flow files written (0 without `flow`).
    pub flow_pairs: usize,
    /// Share of valid vectors over all flow files (None without `flow`).
    pub flow_valid_share: Option<f64>,
    /// Time spent computing flow fields from the depth maps (the render
    /// time includes the depth pass and the flow files' writing).
    pub flow_seconds: f64,
}

/// Per-sequence outcome of [`write_sequence`].
struct SequenceOutcome {
    flow_pairs: usize,
    flow_valid: usize,
    flow_pixels: usize,
    flow_seconds: f64,
}

/// Generates the whole dataset. `progress(frames_done_total)` after every frame.
///
/// The world is written into a temporary folder beside `out` and moved into
/// place once `synth.json` closes it, so `out` is never a half-written world:
/// a kill or a full disk leaves the old contents (or nothing) and a stale
/// temporary that the next run removes. A non-empty `out` is refused unless
/// `overwrite` is set.
pub fn generate(gpu: &Gpu, cfg: &SynthConfig, progress: impl FnMut(usize)) -> Result<SynthSummary> {
    check_config(gpu, cfg)?;
    let target = &cfg.out;
    let non_empty = std::fs::read_dir(target)
        .map(|mut d| d.next().is_some())
        .unwrap_or(false);
    if target.exists() && !target.is_dir() {
        bail!("--out {}: exists and is not a folder", target.display());
    }
    if non_empty && !cfg.overwrite {
        let what = if target.join("synth.json").is_file() {
            "a world"
        } else {
            "files"
        };
        bail!("--out {}: the folder is not empty (it holds {what}); pass --overwrite to replace it, or choose another --out", target.display());
    }
    let parent = target
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent)
        .with_context(|| format!("{}: cannot create", parent.display()))?;
    let before = crate::files::FolderTarget::observe(target)?;
    crate::files::remove_stale_temporaries(parent);
    let staged = crate::files::create_temporary_folder(target)?;
    let mut staged_cfg = cfg.clone();
    staged_cfg.out = staged.clone();
    let summary = generate_into(gpu, &staged_cfg, progress)
        .and_then(|s| crate::files::replace_folder(&staged, target, before).map(|_| s));
    if summary.is_err() {
        std::fs::remove_dir_all(&staged).ok();
    }
    summary
}

/// The options that need no rendering, checked before anything is written.
fn check_config(gpu: &Gpu, cfg: &SynthConfig) -> Result<()> {
    check_options(cfg)?;
    render::check_image_size(gpu, cfg.width, cfg.height)
}

/// The options that need no adapter either (run before one is opened).
pub fn check_options(cfg: &SynthConfig) -> Result<()> {
    if cfg.sequences == 0 {
        bail!("--sequences must be at least 1");
    }
    if cfg.width < 8 || cfg.height < 8 {
        bail!(
            "--size {}x{}: images must be at least 8x8",
            cfg.width,
            cfg.height
        );
    }
    if cfg.samples == 0 || cfg.samples > 4 {
        bail!(
            "--samples {}: use 1..=4 rays per pixel and axis",
            cfg.samples
        );
    }
    if cfg.frames == Some(0) {
        bail!("--frames must be at least 1");
    }
    Ok(())
}

fn generate_into(
    gpu: &Gpu,
    cfg: &SynthConfig,
    mut progress: impl FnMut(usize),
) -> Result<SynthSummary> {
    let file_poses = match &cfg.trajectory {
        Some(p) => Some(crate::lie::pose_file::read_poses(p)?),
        None => None,
    };
    let root = &cfg.out;
    std::fs::create_dir_all(root.join("poses"))
        .with_context(|| format!("{}: cannot create", root.join("poses").display()))?;
    let mut plans = Vec::new();
    let mut total = 0usize;
    let mut render_seconds = 0.0;
    let mut outcomes = Vec::new();
    for index in 0..cfg.sequences {
        let plan = plan_sequence(cfg, index, file_poses.as_deref())?;
        let outcome = write_sequence(
            gpu,
            cfg,
            &plan,
            &mut |_| {
                total += 1;
                progress(total);
            },
            &mut render_seconds,
        )?;
        plans.push(plan);
        outcomes.push(outcome);
    }
    let k = Intrinsics::kitti_scaled(cfg.width, cfg.height);
    let record = SynthRecord {
        generator: "uvo synth",
        version: 1,
        config: cfg,
        camera: CameraRecord {
            image: "image_2 (P2: camera 0 pose, 0.06 m to its left)",
            width: cfg.width,
            height: cfg.height,
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
            height_above_road_m: trajectory::CAMERA_HEIGHT,
            rate_hz: trajectory::FRAME_HZ,
            pixel_centres: "integer pixel coordinates (KITTI/OpenCV)",
        },
        flow: cfg.flow.then_some(FlowRecord {
            files: "sequences/NN/flow/IIIIII.png: flow of image_2 frame i-1 to frame i (i >= 1), in pixels of frame i-1",
            format: "KITTI flow_occ: 16-bit RGB PNG, R = u*64 + 2^15, G = v*64 + 2^15, B = 1 valid / 0 invalid",
            invalid: "sky in frame i-1, landing behind or outside frame i, or occluded there (depth mismatch)",
            depth_tolerance: depth_flow::DEPTH_TOLERANCE,
        }),
        sequences: plans
            .iter()
            .zip(&outcomes)
            .map(|(p, o)| SequenceRecord {
                name: &p.name,
                seed: p.seed,
                frames: p.poses.len(),
                trajectory: &p.trajectory.source,
                distance_m: p.poses.windows(2).map(|w| (w[1].t - w[0].t).norm()).sum(),
                revisits: p.revisits.len(),
                world_from_frame0: p.trajectory.map_poses[0].to_kitti_row(),
                world: WorldRecord { origin_x: p.world.origin_x, origin_z: p.world.origin_z, cell_m: p.world.cell, nx: p.world.nx, nz: p.world.nz },
                layout: &p.layout,
                appearance: &p.look,
                flow_valid_share: cfg.flow.then(|| o.flow_valid as f64 / o.flow_pixels.max(1) as f64),
            })
            .collect(),
    };
    let json = serde_json::to_string_pretty(&record)?;
    write_atomic(&root.join("synth.json"), json.as_bytes())?;
    let flow_pixels: usize = outcomes.iter().map(|o| o.flow_pixels).sum();
    let flow_valid: usize = outcomes.iter().map(|o| o.flow_valid).sum();
    Ok(SynthSummary {
        frames: total,
        render_seconds,
        sequences: plans.iter().map(|p| p.name.clone()).collect(),
        flow_pairs: outcomes.iter().map(|o| o.flow_pairs).sum(),
        flow_valid_share: cfg
            .flow
            .then(|| flow_valid as f64 / flow_pixels.max(1) as f64),
        flow_seconds: outcomes.iter().map(|o| o.flow_seconds).sum(),
    })
}

/// What the writer thread writes.
enum Output {
    Image(PathBuf, Vec<u8>),
    Flow(PathBuf, FlowField),
}

fn write_sequence(
    gpu: &Gpu,
    cfg: &SynthConfig,
    plan: &SequencePlan,
    progress: &mut dyn FnMut(usize),
    render_seconds: &mut f64,
) -> Result<SequenceOutcome> {
    let seq_dir = cfg.out.join("sequences").join(&plan.name);
    let image_dir = seq_dir.join("image_2");
    std::fs::create_dir_all(&image_dir)
        .with_context(|| format!("{}: cannot create", image_dir.display()))?;
    if cfg.flow {
        let flow_dir = flow_path(&cfg.out, &plan.name, 1)
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default();
        std::fs::create_dir_all(&flow_dir)
            .with_context(|| format!("{}: cannot create", flow_dir.display()))?;
    }
    let scene = appearance::scene_buffer(&plan.world, &plan.layout, &plan.look, &cfg.markers);
    // image_2 is camera 2, offset from camera 0 (whose poses are written).
    let cameras: Vec<Pose> = plan
        .trajectory
        .map_poses
        .iter()
        .map(|p| render::offset_camera(p, CAMERA_OFFSETS[2]))
        .collect();
    let intrinsics = Intrinsics::kitti_scaled(cfg.width, cfg.height);
    let job = render::RenderJob {
        world: &plan.world,
        scene: &scene,
        cameras: &cameras,
        intrinsics,
        width: cfg.width,
        height: cfg.height,
        samples: cfg.samples,
    };
    // PNG encoding and writing overlap the next batch on a second thread.
    let (tx, rx) = std::sync::mpsc::sync_channel::<Output>(128);
    let (w, h) = (cfg.width, cfg.height);
    let writer = std::thread::spawn(move || -> Result<()> {
        for out in rx {
            match out {
                Output::Image(path, rgba) => write_atomic(&path, &encode_png(&rgba, w, h)?)?,
                Output::Flow(path, field) => write_flow_png(&path, &field)?,
            }
        }
        Ok(())
    });
    let mut outcome = SequenceOutcome {
        flow_pairs: 0,
        flow_valid: 0,
        flow_pixels: 0,
        flow_seconds: 0.0,
    };
    let mut send_image = |k: usize, rgba: &[u8]| -> Result<()> {
        tx.send(Output::Image(
            image_dir.join(format!("{k:06}.png")),
            rgba.to_vec(),
        ))
        .map_err(|_| anyhow::anyhow!("image writer stopped"))?;
        progress(k);
        Ok(())
    };
    let start = std::time::Instant::now();
    let rendered = if cfg.flow {
        let mut previous: Option<Vec<f32>> = None;
        render::render_with_depth(gpu, &job, |k, rgba, depth| {
            send_image(k, rgba)?;
            if let Some(prev) = &previous {
                let flow_start = std::time::Instant::now();
                // Pair k: frame k-1 to frame k, both seen by camera 2.
                let b_from_a = depth_flow::camera_b_from_a(
                    &plan.poses[k - 1],
                    &plan.poses[k],
                    CAMERA_OFFSETS[2],
                );
                let field = depth_flow::flow_from_depth(
                    prev,
                    depth,
                    w as usize,
                    h as usize,
                    &intrinsics,
                    &b_from_a,
                );
                outcome.flow_seconds += flow_start.elapsed().as_secs_f64();
                outcome.flow_pairs += 1;
                outcome.flow_valid += field.valid.iter().filter(|&&b| b).count();
                outcome.flow_pixels += field.valid.len();
                tx.send(Output::Flow(flow_path(&cfg.out, &plan.name, k), field))
                    .map_err(|_| anyhow::anyhow!("flow writer stopped"))?;
            }
            previous = Some(depth.to_vec());
            Ok(())
        })
    } else {
        render::render(gpu, &job, |k, rgba| send_image(k, rgba))
    };
    drop(tx);
    let written = writer
        .join()
        .map_err(|_| anyhow::anyhow!("image writer panicked"))?;
    *render_seconds += start.elapsed().as_secs_f64();
    // The writer's own error first: "writer stopped" on the render side is its consequence.
    written?;
    rendered?;
    write_atomic(&seq_dir.join("calib.txt"), plan.calib.format().as_bytes())?;
    let times: String = (0..plan.poses.len())
        .map(|k| format!("{}\n", format_c_exp(k as f64 / trajectory::FRAME_HZ, 6)))
        .collect();
    write_atomic(&seq_dir.join("times.txt"), times.as_bytes())?;
    let loops: String = plan
        .revisits
        .iter()
        .map(|(j, i, d)| format!("{j} {i} {d:.3}\n"))
        .collect();
    write_atomic(&seq_dir.join("loops.txt"), loops.as_bytes())?;
    write_atomic(
        &cfg.out.join("poses").join(format!("{}.txt", plan.name)),
        format_poses(&plan.poses).as_bytes(),
    )?;
    Ok(outcome)
}

/// Where `uvo synth` put sequence `name`'s frames.
pub fn image_path(root: &Path, name: &str, frame: usize) -> PathBuf {
    root.join("sequences")
        .join(name)
        .join("image_2")
        .join(format!("{frame:06}.png"))
}
