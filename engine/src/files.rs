//! Writing files so that no failure or kill leaves a half-written one: a
//! temporary file in the same folder, renamed into place; and removing the
//! temporaries that a killed process (kill -9, a full disk) left behind.
//! Every temporary, file or folder, is named `.NAME.tmpPID` after its target
//! and the process writing it, so a later run can tell a stale one.

use anyhow::{Context, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// `.NAME.tmpPID` beside `path` (a file or a folder): hidden, and naming the
/// process that writes it.
pub fn temporary_for(path: &Path) -> Result<PathBuf> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .with_context(|| format!("{}: not a file path", path.display()))?;
    Ok(dir.join(format!(
        ".{}.tmp{}",
        name.to_string_lossy(),
        std::process::id()
    )))
}

/// Moves the finished folder `staged` to `target`, replacing what was there
/// only now that the new one is complete: the two are swapped in one atomic
/// exchange where the system has one (Linux), else the old one is renamed
/// aside first; the old contents are then removed. A kill at any moment
/// leaves the old or the new folder at `target`.
pub fn replace_folder(staged: &Path, target: &Path) -> Result<()> {
    if target.exists() && exchange(staged, target).is_ok() {
        // `staged` now holds the old contents.
        return std::fs::remove_dir_all(staged)
            .with_context(|| format!("{}: cannot remove the replaced contents", staged.display()));
    }
    if target.exists() {
        let aside = temporary_for(&target.with_file_name(
            format!("{}.old", target.file_name().map(|n| n.to_string_lossy()).unwrap_or_default()),
        ))?;
        std::fs::rename(target, &aside)
            .with_context(|| format!("{}: cannot move the old contents aside", target.display()))?;
        std::fs::rename(staged, target).with_context(|| {
            format!(
                "{}: cannot move {} into place",
                target.display(),
                staged.display()
            )
        })?;
        std::fs::remove_dir_all(&aside)
            .with_context(|| format!("{}: cannot remove the replaced contents", aside.display()))?;
    } else {
        std::fs::rename(staged, target).with_context(|| {
            format!(
                "{}: cannot move {} into place",
                target.display(),
                staged.display()
            )
        })?;
    }
    Ok(())
}

#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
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
            libc::RENAME_EXCHANGE,
        )
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

#[cfg(not(target_os = "linux"))]
fn exchange(_a: &Path, _b: &Path) -> std::io::Result<()> {
    Err(std::io::Error::from(std::io::ErrorKind::Unsupported))
}

/// Writes a file atomically (temp file in the same folder, then rename), so
/// that a failure never leaves a partial file behind, nor its temporary.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    Staged::write(path, bytes)?.commit()
}

/// A file written in full to its temporary and not yet renamed into place:
/// several of them can be staged, then committed together once all were
/// written (a full disk then fails before any of them replaced its target).
/// Dropped uncommitted, the temporary is removed.
pub struct Staged {
    tmp: PathBuf,
    target: PathBuf,
    committed: bool,
}

impl Staged {
    pub fn write(path: &Path, bytes: &[u8]) -> Result<Staged> {
        let tmp = temporary_for(path)?;
        let staged = Staged {
            tmp: tmp.clone(),
            target: path.to_path_buf(),
            committed: false,
        };
        let mut f = std::fs::File::create(&tmp)
            .with_context(|| format!("{}: cannot create", tmp.display()))?;
        f.write_all(bytes)
            .with_context(|| format!("{}: cannot write {} bytes", path.display(), bytes.len()))?;
        f.sync_all()
            .with_context(|| format!("{}: cannot write {} bytes", path.display(), bytes.len()))?;
        Ok(staged)
    }

    pub fn target(&self) -> &Path {
        &self.target
    }

    pub fn commit(mut self) -> Result<()> {
        std::fs::rename(&self.tmp, &self.target)
            .with_context(|| format!("{}: cannot rename into place", self.target.display()))?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.committed {
            std::fs::remove_file(&self.tmp).ok();
        }
    }
}

/// The process id in a temporary's name `.NAME.tmpPID`, if it is one.
fn temporary_owner(name: &str) -> Option<u32> {
    let rest = name.strip_prefix('.')?;
    let (_, pid) = rest.rsplit_once(".tmp")?;
    pid.parse().ok()
}

/// Whether process `pid` is alive (unknown where `/proc` is missing: assumed alive).
fn process_alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    let proc = Path::new("/proc");
    !proc.is_dir() || proc.join(pid.to_string()).exists()
}

/// Removes the temporaries in `dir` whose writing process is gone; returns them.
/// A missing folder has none.
pub fn remove_stale_temporaries(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut removed = Vec::new();
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(pid) = name.to_str().and_then(temporary_owner) else {
            continue;
        };
        let path = entry.path();
        if process_alive(pid) {
            continue;
        }
        let gone = if path.is_dir() {
            std::fs::remove_dir_all(&path)
        } else {
            std::fs::remove_file(&path)
        };
        if gone.is_ok() {
            removed.push(path);
        }
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temporary_names_parse() {
        assert_eq!(temporary_owner(".last.safetensors.tmp1234"), Some(1234));
        assert_eq!(temporary_owner("last.safetensors.tmp1234"), None);
        assert_eq!(temporary_owner(".notes.tmpx"), None);
    }

    #[test]
    fn stale_temporaries_go_and_live_ones_stay() {
        let dir = std::env::temp_dir().join(format!("uvo-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // Linux pids stay below 2^22: no process 999999999 exists, so its temporary is stale.
        let stale = dir.join(".a.txt.tmp999999999");
        let own = dir.join(format!(".b.txt.tmp{}", std::process::id()));
        let kept = dir.join("c.txt");
        for p in [&stale, &own, &kept] {
            std::fs::write(p, b"x").unwrap();
        }
        let removed = remove_stale_temporaries(&dir);
        assert_eq!(removed, vec![stale.clone()]);
        assert!(!stale.exists() && own.exists() && kept.exists());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_failed_write_leaves_no_temporary() {
        let dir = std::env::temp_dir().join(format!("uvo-files-fail-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("target_is_a_folder")).unwrap();
        // Renaming a file onto a non-empty folder fails after the temporary was written.
        std::fs::write(dir.join("target_is_a_folder/x"), b"x").unwrap();
        assert!(write_atomic(&dir.join("target_is_a_folder"), b"data").is_err());
        let left: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name())
            .collect();
        assert_eq!(left.len(), 1, "{left:?}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
