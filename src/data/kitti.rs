//! The KITTI odometry layout, read faithfully:
//! `ROOT/sequences/NN/image_2/000000.png ...` (left colour; `image_0` grey
//! as an option), `ROOT/sequences/NN/calib.txt`, `ROOT/sequences/NN/times.txt`,
//! `ROOT/poses/NN.txt` (absent for the test sequences 11-21).
//!
//! Every problem is an error naming the file (and line): a missing or
//! misnumbered frame, an unreadable or differently sized image, a pose file
//! with fewer or more poses than images, a malformed line or a NaN.

use super::calib::Calib;
use crate::lie::pose_file::{parse_numbers, read_poses};
use crate::lie::Pose;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// Which camera's images to read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Camera {
    /// `image_2`: the left colour camera (default).
    #[default]
    LeftColour,
    /// `image_0`: the left grey camera (read as RGB with equal channels).
    LeftGrey,
}

impl Camera {
    pub fn folder(self) -> &'static str {
        match self {
            Camera::LeftColour => "image_2",
            Camera::LeftGrey => "image_0",
        }
    }
    /// Index of the projection matrix (`P2` or `P0`) of this camera.
    pub fn projection_index(self) -> usize {
        match self {
            Camera::LeftColour => 2,
            Camera::LeftGrey => 0,
        }
    }
}

/// One sequence of a KITTI-format dataset, with its images listed and
/// checked, and poses / times / calibration when present.
#[derive(Clone, Debug)]
pub struct KittiSequence {
    pub root: PathBuf,
    pub name: String,
    pub camera: Camera,
    pub images: Vec<PathBuf>,
    /// Size of the first image; every image must have it.
    pub width: u32,
    pub height: u32,
    /// Ground-truth poses (camera-to-world of frame 0), if `poses/NN.txt` exists.
    pub poses: Option<Vec<Pose>>,
    pub times: Option<Vec<f64>>,
    pub calib: Option<Calib>,
}

pub fn sequence_dir(root: &Path, name: &str) -> PathBuf {
    root.join("sequences").join(name)
}

pub fn pose_path(root: &Path, name: &str) -> PathBuf {
    root.join("poses").join(format!("{name}.txt"))
}

/// The PNGs of an image folder, which must be numbered 000000.png, 000001.png, ...
fn list_images(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot read image folder", dir.display()))?;
    let mut numbered = Vec::new();
    for e in entries {
        let e = e.with_context(|| format!("{}: cannot list", dir.display()))?;
        let path = e.path();
        if path.extension().and_then(|x| x.to_str()) != Some("png") {
            continue;
        }
        let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("");
        let n: usize = stem
            .parse()
            .with_context(|| format!("{}: image name is not a frame number", path.display()))?;
        numbered.push((n, path));
    }
    numbered.sort();
    if numbered.is_empty() {
        bail!("{}: no PNG images", dir.display());
    }
    for (k, (n, path)) in numbered.iter().enumerate() {
        if *n != k {
            let missing = dir.join(format!("{k:06}.png"));
            bail!("{}: missing image (frames must be numbered from 000000 without gaps; next found is {})", missing.display(), path.display());
        }
    }
    Ok(numbered.into_iter().map(|(_, p)| p).collect())
}

/// Parses `times.txt`: one number (seconds) a line.
pub fn read_times(path: &Path) -> Result<Vec<f64>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let v = parse_numbers(line, path, i + 1)?;
        if v.len() != 1 {
            bail!(
                "{}:{}: expected one time stamp, found {} numbers",
                path.display(),
                i + 1,
                v.len()
            );
        }
        out.push(v[0]);
    }
    Ok(out)
}

impl KittiSequence {
    /// Opens sequence `name` under `root`. Poses are optional (test
    /// sequences have none); when present they must match the images.
    pub fn open(root: &Path, name: &str, camera: Camera) -> Result<KittiSequence> {
        let dir = sequence_dir(root, name);
        if !dir.is_dir() {
            bail!(
                "{}: no such sequence folder (expected ROOT/sequences/{name})",
                dir.display()
            );
        }
        let image_dir = dir.join(camera.folder());
        let images = list_images(&image_dir)?;
        check_against_world_record(root, name, images.len())?;
        let (width, height) = image::image_dimensions(&images[0])
            .with_context(|| format!("{}: cannot read image", images[0].display()))?;
        let pose_file = pose_path(root, name);
        let poses = if pose_file.exists() {
            let poses = read_poses(&pose_file)?;
            if poses.len() != images.len() {
                bail!(
                    "{}: {} poses for {} images in {} (one pose per image required)",
                    pose_file.display(),
                    poses.len(),
                    images.len(),
                    image_dir.display()
                );
            }
            Some(poses)
        } else {
            None
        };
        let times_file = dir.join("times.txt");
        let times = if times_file.exists() {
            let t = read_times(&times_file)?;
            if t.len() != images.len() {
                bail!(
                    "{}: {} time stamps for {} images",
                    times_file.display(),
                    t.len(),
                    images.len()
                );
            }
            Some(t)
        } else {
            None
        };
        let calib_file = dir.join("calib.txt");
        let calib = if calib_file.exists() {
            Some(Calib::read(&calib_file)?)
        } else {
            None
        };
        Ok(KittiSequence {
            root: root.to_path_buf(),
            name: name.to_string(),
            camera,
            images,
            width,
            height,
            poses,
            times,
            calib,
        })
    }

    pub fn len(&self) -> usize {
        self.images.len()
    }

    pub fn is_empty(&self) -> bool {
        self.images.is_empty()
    }

    /// Decodes frame `i` as RGB8 at its native size (checked against the first).
    pub fn read_rgb(&self, i: usize) -> Result<image::RgbImage> {
        let path = self.images.get(i).with_context(|| {
            format!("sequence {}: no frame {i} (has {})", self.name, self.len())
        })?;
        let img = image::open(path)
            .with_context(|| format!("{}: cannot decode image", path.display()))?;
        if img.width() != self.width || img.height() != self.height {
            bail!(
                "{}: image is {}x{}, but {} is {}x{} (all frames of a sequence must have one size)",
                path.display(),
                img.width(),
                img.height(),
                self.images[0].display(),
                self.width,
                self.height
            );
        }
        Ok(img.to_rgb8())
    }

    /// Ground-truth poses, or an error naming the missing file.
    pub fn poses_required(&self) -> Result<&[Pose]> {
        self.poses.as_deref().with_context(|| {
            format!(
                "{}: no ground-truth poses for sequence {} (needed for training)",
                pose_path(&self.root, &self.name).display(),
                self.name
            )
        })
    }

    /// Relative poses `T_i = P_{i-1}^-1 P_i`, i = 1..N-1.
    pub fn relative_poses(&self) -> Result<Vec<Pose>> {
        Ok(crate::lie::pose_file::relative_poses(
            self.poses_required()?,
        ))
    }
}

/// A world written by `uvo synth` records every sequence and its frame count
/// in `ROOT/synth.json`, written last: a sequence it does not list, or with
/// another number of images, is incomplete or was changed since. A root
/// without the record (KITTI itself) is taken as it is.
fn check_against_world_record(root: &Path, name: &str, images: usize) -> Result<()> {
    let record = root.join("synth.json");
    let Ok(text) = std::fs::read_to_string(&record) else {
        return Ok(());
    };
    let parsed: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("{}: not JSON (a damaged world record)", record.display()))?;
    let listed = parsed
        .get("sequences")
        .and_then(|s| s.as_array())
        .and_then(|list| {
            list.iter()
                .find(|s| s.get("name").and_then(|n| n.as_str()) == Some(name))
                .map(|s| s.get("frames").and_then(|f| f.as_u64()))
        });
    match listed {
        None => bail!("sequence {name}: {} does not list it (the world is incomplete, or the sequence was added by hand); render the world again with `uvo synth --overwrite`", record.display()),
        Some(Some(frames)) if frames as usize != images => bail!(
            "sequence {name}: {} images in {}, but {} records {frames} frames (the world is incomplete or was changed); render it again with `uvo synth --overwrite`",
            images,
            sequence_dir(root, name).display(),
            record.display()
        ),
        _ => Ok(()),
    }
}

/// Names of the sequences present under `ROOT/sequences`, sorted.
pub fn list_sequences(root: &Path) -> Result<Vec<String>> {
    let dir = root.join("sequences");
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .with_context(|| {
            format!(
                "{}: cannot read (expected a KITTI odometry root)",
                dir.display()
            )
        })?
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir())
        .filter_map(|e| e.file_name().to_str().map(str::to_string))
        .collect();
    names.sort();
    Ok(names)
}
