//! Moving a finished folder into place over what stood at its target when
//! the command began, and only over that: a folder someone made or filled
//! there meanwhile is left as it is and the move refused.

use anyhow::{bail, Context, Result};
use std::path::Path;

/// What stood at a folder output when its command took the lock.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FolderTarget {
    /// Nothing: the new folder may only go where nothing still is.
    Absent,
    /// An empty folder: it may be replaced only while still empty.
    Empty,
    /// A folder with contents to replace (`--overwrite`): only that folder,
    /// by its device and inode, is swapped out.
    Filled { dev: u64, ino: u64 },
}

impl FolderTarget {
    pub fn observe(target: &Path) -> Result<FolderTarget> {
        let meta = match std::fs::symlink_metadata(target) {
            Ok(m) => m,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(FolderTarget::Absent),
            Err(e) => return Err(e).with_context(|| format!("{}: cannot read", target.display())),
        };
        if !meta.is_dir() {
            bail!("{}: exists and is not a folder", target.display());
        }
        let empty = std::fs::read_dir(target)
            .with_context(|| format!("{}: cannot read", target.display()))?
            .next()
            .is_none();
        Ok(if empty {
            FolderTarget::Empty
        } else {
            let (dev, ino) = identity(&meta);
            FolderTarget::Filled { dev, ino }
        })
    }
}

#[cfg(unix)]
fn identity(meta: &std::fs::Metadata) -> (u64, u64) {
    use std::os::unix::fs::MetadataExt;
    (meta.dev(), meta.ino())
}

#[cfg(not(unix))]
fn identity(_meta: &std::fs::Metadata) -> (u64, u64) {
    (0, 0)
}

fn changed(target: &Path) -> anyhow::Error {
    anyhow::anyhow!(
        "{}: changed while the command ran (made, filled or replaced by someone else); it was left as it is",
        target.display()
    )
}

/// Moves the finished folder `staged` to `target`, which must still be as
/// `before` saw it. Over a filled folder the two are swapped in one atomic
/// exchange where the system has one (Linux), and the old contents removed;
/// a kill at any moment leaves the old or the new folder at `target`.
pub fn replace_folder(staged: &Path, target: &Path, before: FolderTarget) -> Result<()> {
    let moved = |e: std::io::Error| {
        anyhow::Error::new(e).context(format!(
            "{}: cannot move the finished folder into place",
            target.display()
        ))
    };
    match before {
        FolderTarget::Absent | FolderTarget::Empty => {
            // rmdir removes only an empty folder: one filled meanwhile stays.
            if before == FolderTarget::Empty && std::fs::remove_dir(target).is_err() {
                return Err(changed(target));
            }
            match rename_no_replace(staged, target) {
                Ok(()) => Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Err(changed(target)),
                Err(e) => Err(moved(e)),
            }
        }
        FolderTarget::Filled { dev, ino } => {
            let now = std::fs::symlink_metadata(target).map_err(|_| changed(target))?;
            if !now.is_dir() || identity(&now) != (dev, ino) {
                return Err(changed(target));
            }
            match exchange(staged, target) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::Unsupported => {
                    return replace_by_two_renames(staged, target);
                }
                Err(e) => return Err(moved(e)),
            }
            // `staged` now holds the old folder; if it is not the one seen
            // at the start, someone replaced it in the instant between: put it back.
            let old = std::fs::symlink_metadata(staged).map_err(moved)?;
            if identity(&old) != (dev, ino) {
                exchange(staged, target).ok();
                return Err(changed(target));
            }
            std::fs::remove_dir_all(staged).with_context(|| {
                format!("{}: cannot remove the replaced contents", staged.display())
            })
        }
    }
}

/// Where there is no atomic exchange: the old folder renamed aside, the new
/// one in, the old removed.
fn replace_by_two_renames(staged: &Path, target: &Path) -> Result<()> {
    let aside = super::temporary::create_folder(&target.with_file_name(format!(
        "{}.old",
        target
            .file_name()
            .map(|n| n.to_string_lossy())
            .unwrap_or_default()
    )))?;
    std::fs::remove_dir(&aside).ok();
    std::fs::rename(target, &aside)
        .with_context(|| format!("{}: cannot move the old contents aside", target.display()))?;
    std::fs::rename(staged, target).with_context(|| {
        format!(
            "{}: cannot move the finished folder into place",
            target.display()
        )
    })?;
    std::fs::remove_dir_all(&aside)
        .with_context(|| format!("{}: cannot remove the replaced contents", aside.display()))
}

#[cfg(target_os = "linux")]
fn renameat2(a: &Path, b: &Path, flags: libc::c_uint) -> std::io::Result<()> {
    use std::os::unix::ffi::OsStrExt;
    let c = |p: &Path| {
        std::ffi::CString::new(p.as_os_str().as_bytes())
            .map_err(|_| std::io::Error::from(std::io::ErrorKind::InvalidInput))
    };
    let (ca, cb) = (c(a)?, c(b)?);
    // SAFETY: two valid NUL-terminated paths.
    let rc = unsafe {
        libc::renameat2(
            libc::AT_FDCWD,
            ca.as_ptr(),
            libc::AT_FDCWD,
            cb.as_ptr(),
            flags,
        )
    };
    if rc == 0 {
        Ok(())
    } else {
        let e = std::io::Error::last_os_error();
        // A file system without renameat2's flags (EINVAL) is told apart from a refusal.
        if e.raw_os_error() == Some(libc::EINVAL) {
            return Err(std::io::Error::from(std::io::ErrorKind::Unsupported));
        }
        Err(e)
    }
}

#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    renameat2(a, b, libc::RENAME_EXCHANGE)
}

#[cfg(not(target_os = "linux"))]
fn exchange(_a: &Path, _b: &Path) -> std::io::Result<()> {
    Err(std::io::Error::from(std::io::ErrorKind::Unsupported))
}

/// Renames `a` to `b` only if nothing is at `b`.
fn rename_no_replace(a: &Path, b: &Path) -> std::io::Result<()> {
    #[cfg(target_os = "linux")]
    match renameat2(a, b, libc::RENAME_NOREPLACE) {
        Err(e) if e.kind() == std::io::ErrorKind::Unsupported => {}
        other => return other,
    }
    // Elsewhere a check, then the rename: a narrow window, but no folder
    // rename replaces a non-empty folder anyway.
    if std::fs::symlink_metadata(b).is_ok() {
        return Err(std::io::Error::from(std::io::ErrorKind::AlreadyExists));
    }
    std::fs::rename(a, b)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn world(dir: &Path, name: &str, content: &str) -> std::path::PathBuf {
        let p = dir.join(name);
        std::fs::create_dir_all(&p).unwrap();
        std::fs::write(p.join("synth.json"), content).unwrap();
        p
    }

    #[test]
    fn a_folder_made_meanwhile_is_never_replaced() {
        let dir = std::env::temp_dir().join(format!("uvo-folder-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let target = dir.join("w");
        let before = FolderTarget::observe(&target).unwrap();
        assert_eq!(before, FolderTarget::Absent);
        // Someone makes the folder and puts a file in it while the command runs.
        std::fs::create_dir_all(&target).unwrap();
        std::fs::write(target.join("precious.txt"), b"x").unwrap();
        let staged = world(&dir, "staged", "new");
        let e = replace_folder(&staged, &target, before).unwrap_err();
        assert!(e.to_string().contains("changed while"), "{e}");
        assert_eq!(std::fs::read(target.join("precious.txt")).unwrap(), b"x");
        // An empty folder filled meanwhile: the same.
        let e = replace_folder(&staged, &target, FolderTarget::Empty).unwrap_err();
        assert!(e.to_string().contains("changed while"), "{e}");
        assert!(target.join("precious.txt").exists());
        // The folder seen at the start is replaced; another one put in its place is not.
        let before = FolderTarget::observe(&target).unwrap();
        std::fs::rename(&target, dir.join("moved")).unwrap();
        world(&dir, "w", "someone else's");
        assert!(replace_folder(&staged, &target, before).is_err());
        assert_eq!(
            std::fs::read_to_string(target.join("synth.json")).unwrap(),
            "someone else's"
        );
        let before = FolderTarget::observe(&target).unwrap();
        replace_folder(&staged, &target, before).unwrap();
        assert_eq!(
            std::fs::read_to_string(target.join("synth.json")).unwrap(),
            "new"
        );
        assert!(!staged.exists());
        std::fs::remove_dir_all(&dir).ok();
    }
}
