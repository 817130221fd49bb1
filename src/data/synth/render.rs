//! Host side of the GPU street renderer (`shaders/synth_render.wgsl`):
//! uploads the grid, the scene constants and every frame's camera once,
//! then renders frames in batches (one dispatch per batch, workgroups over
//! x, y and the frames of the batch) and reads the RGBA8 pixels back; on
//! request also each pixel's camera-frame depth (a second entry point,
//! `depth`, casting only the pixel-centre ray).

use super::world::WorldMap;
use crate::data::calib::Intrinsics;
use crate::gpu::{Gpu, KernelSpec};
use crate::lie::Pose;
use anyhow::{bail, Result};
use nalgebra::Vector3;

const SHADER: &str = uvo_engine::shaders::SYNTH_RENDER.source;

crate::kernel_params! {
    /// `shaders/synth_render.wgsl`
    struct RenderParams { width: u32, height: u32, frame0: u32, nframes: u32 }
}

/// The renderer's kernel with its supersampling factor.
pub fn kernel(samples: u32) -> KernelSpec {
    KernelSpec::new("synth_render", SHADER, "render").with("SS", samples as f64)
}

/// The depth kernel: one pixel-centre ray, whatever the supersampling.
pub fn depth_kernel() -> KernelSpec {
    KernelSpec::new("synth_render", SHADER, "depth")
}

/// Depth the `depth` kernel writes where the pixel-centre ray hits nothing
/// (sky); every hit has a positive depth.
pub const NO_HIT: f32 = 0.0;

/// Camera words for the shader: R (row-major), centre, fx, fy, cx, cy.
pub fn camera_words(pose: &Pose, k: &Intrinsics) -> [f32; 16] {
    let r = &pose.r;
    [
        r[(0, 0)] as f32,
        r[(0, 1)] as f32,
        r[(0, 2)] as f32,
        r[(1, 0)] as f32,
        r[(1, 1)] as f32,
        r[(1, 2)] as f32,
        r[(2, 0)] as f32,
        r[(2, 1)] as f32,
        r[(2, 2)] as f32,
        pose.t.x as f32,
        pose.t.y as f32,
        pose.t.z as f32,
        k.fx as f32,
        k.fy as f32,
        k.cx as f32,
        k.cy as f32,
    ]
}

/// The pose of a camera `offset_x` metres along camera 0's x axis.
pub fn offset_camera(pose: &Pose, offset_x: f64) -> Pose {
    Pose::new(pose.r, pose.t + pose.r * Vector3::new(offset_x, 0.0, 0.0))
}

pub struct RenderJob<'a> {
    pub world: &'a WorldMap,
    pub scene: &'a [f32],
    /// Camera-to-map poses of the rendered camera.
    pub cameras: &'a [Pose],
    pub intrinsics: Intrinsics,
    pub width: u32,
    pub height: u32,
    pub samples: u32,
}

/// Renders every camera of `job`; `sink(frame, rgba)` gets each frame's
/// pixels (row-major RGBA8) in order.
pub fn render(
    gpu: &Gpu,
    job: &RenderJob,
    mut sink: impl FnMut(usize, &[u8]) -> Result<()>,
) -> Result<()> {
    render_frames(gpu, job, false, &mut |k, rgba, _| sink(k, rgba))
}

/// As [`render`], and `sink(frame, rgba, depth)` also gets each pixel's
/// camera-frame depth (z along the optical axis, metres) of the pixel-centre
/// ray, [`NO_HIT`] where it meets no surface.
pub fn render_with_depth(
    gpu: &Gpu,
    job: &RenderJob,
    mut sink: impl FnMut(usize, &[u8], &[f32]) -> Result<()>,
) -> Result<()> {
    render_frames(gpu, job, true, &mut |k, rgba, depth| {
        sink(k, rgba, depth.unwrap_or(&[]))
    })
}

/// Refuses an image size this adapter cannot render in one dispatch (the
/// workgroup grid, one frame's output binding) before any buffer is made.
pub fn check_image_size(gpu: &Gpu, w: u32, h: u32) -> Result<()> {
    if w == 0 || h == 0 {
        bail!("--size {w}x{h}: the image size must be positive");
    }
    let groups = gpu.limits.max_compute_workgroups_per_dimension;
    if w.div_ceil(8) > groups || h.div_ceil(8) > groups {
        bail!("--size {w}x{h}: over this adapter's limit of {} pixels a side ({groups} workgroups of 8)", groups as u64 * 8);
    }
    let frame_bytes = w as u64 * h as u64 * 4;
    let limit = gpu
        .limits
        .max_storage_buffer_binding_size
        .min(gpu.limits.max_buffer_size);
    if frame_bytes > limit {
        bail!("--size {w}x{h}: one frame needs {frame_bytes} bytes on the device, over this adapter's buffer limit of {limit} bytes; choose a smaller size");
    }
    Ok(())
}

type FrameSink<'s> = dyn FnMut(usize, &[u8], Option<&[f32]>) -> Result<()> + 's;

fn render_frames(gpu: &Gpu, job: &RenderJob, with_depth: bool, sink: &mut FrameSink) -> Result<()> {
    let (w, h) = (job.width, job.height);
    check_image_size(gpu, w, h)?;
    let max_binding = gpu.limits.max_storage_buffer_binding_size;
    let grid_bytes = (job.world.cells.len() * 4) as u64;
    if grid_bytes > max_binding {
        bail!("synthetic world grid needs {grid_bytes} bytes, over this adapter's storage binding limit of {max_binding}");
    }
    let pixels = w as u64 * h as u64;
    // Frames per dispatch: enough to keep the device busy, bounded by the
    // output binding and by the grid limit on z.
    let per_batch = ((1u64 << 22) / pixels)
        .clamp(1, 64)
        .min(gpu.limits.max_compute_workgroups_per_dimension as u64) as usize;
    let cells = gpu.storage_buffer("synth.cells", grid_bytes);
    gpu.queue
        .write_buffer(&cells, 0, bytemuck::cast_slice(&job.world.cells));
    let blocks = gpu.upload_f32("synth.blocks", &job.world.blocks);
    let cam_words: Vec<f32> = job
        .cameras
        .iter()
        .flat_map(|p| camera_words(p, &job.intrinsics))
        .collect();
    let cams = gpu.upload_f32("synth.cams", &cam_words);
    let scene = gpu.upload_f32("synth.scene", job.scene);
    let out = gpu.storage_buffer("synth.out", pixels * 4 * per_batch as u64);
    let depth_out =
        with_depth.then(|| gpu.storage_buffer("synth.depth", pixels * 4 * per_batch as u64));
    let spec = kernel(job.samples.max(1));
    let n = job.cameras.len();
    let mut frame = 0usize;
    while frame < n {
        let count = per_batch.min(n - frame);
        let params = RenderParams {
            width: w,
            height: h,
            frame0: frame as u32,
            nframes: count as u32,
        };
        let grid = [w.div_ceil(8), h.div_ceil(8), count as u32];
        let mut dispatches = vec![gpu.dispatch(
            &spec,
            &params,
            &[&cells, &blocks, &cams, &scene, &out],
            grid,
        )?];
        if let Some(d) = &depth_out {
            dispatches.push(gpu.dispatch(
                &depth_kernel(),
                &params,
                &[&cells, &blocks, &cams, &scene, d],
                grid,
            )?);
        }
        gpu.submit(&dispatches);
        let bytes = gpu.read_bytes(&out, 0, pixels * 4 * count as u64)?;
        let depths = match &depth_out {
            Some(d) => Some(gpu.read_f32(d, pixels as usize * count)?),
            None => None,
        };
        for k in 0..count {
            let a = k * pixels as usize;
            let depth = depths.as_ref().map(|d| &d[a..a + pixels as usize]);
            sink(frame + k, &bytes[a * 4..(a + pixels as usize) * 4], depth)?;
        }
        frame += count;
    }
    Ok(())
}
