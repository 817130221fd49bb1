//! A file written in full to its temporary before it replaces its target,
//! so that no failure or kill leaves a half-written one.

use super::temporary;
use anyhow::{Context, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// A file written in full to its temporary and not yet renamed into place:
/// several of them can be staged, then committed together once all were
/// written (a full disk then fails before any of them replaced its target).
/// Dropped uncommitted, the temporary is removed.
pub struct Staged {
    tmp: PathBuf,
    target: PathBuf,
    committed: bool,
}

/// What a failed write means to the user: a full disk and the file-size
/// limit (`ulimit -f`, with SIGXFSZ ignored) are named as such.
pub fn write_error(path: &Path, bytes: usize, e: std::io::Error) -> anyhow::Error {
    let why = match e.raw_os_error() {
        #[cfg(unix)]
        Some(libc::ENOSPC) | Some(libc::EDQUOT) => " (the disk or the quota is full)",
        #[cfg(unix)]
        Some(libc::EFBIG) => " (over the file-size limit, `ulimit -f`, or the file system's)",
        _ => "",
    };
    anyhow::Error::new(e).context(format!(
        "{}: cannot write {bytes} bytes{why}",
        path.display()
    ))
}

impl Staged {
    pub fn write(path: &Path, bytes: &[u8]) -> Result<Staged> {
        let (tmp, mut f) = temporary::create_file(path)?;
        let staged = Staged {
            tmp,
            target: path.to_path_buf(),
            committed: false,
        };
        f.write_all(bytes)
            .and_then(|_| f.sync_all())
            .map_err(|e| write_error(path, bytes.len(), e))?;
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

/// Writes a file atomically (temp file in the same folder, then rename), so
/// that a failure never leaves a partial file behind, nor its temporary.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    Staged::write(path, bytes)?.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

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
