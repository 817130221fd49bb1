//! The advisory lock a command holds on each output it writes, from before
//! it reads anything to its end, so that a second uvo writing the same file
//! or folder is refused at once, naming the first, instead of both running
//! and leaving their files mixed. The lock is `flock` on `.NAME.uvo-lock`
//! beside the output (beside, so that a folder swapped in whole keeps it);
//! the file holds the holder's pid. The kernel drops the lock when its
//! holder dies, however it dies, so a kill never leaves a folder locked.

use super::temporary::folder_of;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// A held lock; dropping it releases it and removes the lock file.
#[derive(Debug)]
pub struct OutputLock {
    path: PathBuf,
    target: PathBuf,
    #[cfg(unix)]
    file: std::fs::File,
}

/// The lock file of `target`: `.NAME.uvo-lock` in the folder that really
/// holds it, so that `run`, `./run` and a link to it share one lock.
pub fn lock_file_for(target: &Path) -> Result<PathBuf> {
    let resolved = match std::fs::canonicalize(target) {
        Ok(p) => p,
        Err(_) => {
            let folder = folder_of(target);
            let folder = std::fs::canonicalize(folder).with_context(|| {
                format!(
                    "{}: the folder {} does not exist",
                    target.display(),
                    folder.display()
                )
            })?;
            match target.file_name() {
                Some(name) => folder.join(name),
                None => folder,
            }
        }
    };
    let name = resolved
        .file_name()
        .with_context(|| format!("{}: not a file or folder name", target.display()))?;
    Ok(folder_of(&resolved).join(format!(".{}.uvo-lock", name.to_string_lossy())))
}

impl OutputLock {
    /// Takes the lock of `target` (a file or folder, present or not) for the
    /// command-line option `option`, or says who holds it.
    pub fn take(target: &Path, option: &str) -> Result<OutputLock> {
        let path = lock_file_for(target)
            .with_context(|| format!("{option} {}: cannot lock", target.display()))?;
        take_at(&path, target, option)
    }

    pub fn target(&self) -> &Path {
        &self.target
    }

    pub fn lock_file(&self) -> &Path {
        &self.path
    }
}

#[cfg(unix)]
fn take_at(path: &Path, target: &Path, option: &str) -> Result<OutputLock> {
    use std::io::{Read, Seek, Write};
    use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
    use std::os::unix::io::AsRawFd;
    // A holder removes the lock file as it lets go; a lock taken on the
    // removed file would guard nothing, so take it again on the new one.
    for _ in 0..64 {
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
            .mode(0o644)
            .open(path)
            .with_context(|| {
                format!(
                    "{option} {}: cannot open its lock file {}",
                    target.display(),
                    path.display()
                )
            })?;
        // SAFETY: a valid open descriptor.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            let e = std::io::Error::last_os_error();
            if e.raw_os_error() != Some(libc::EWOULDBLOCK) {
                return Err(e).with_context(|| format!("{}: cannot lock", path.display()));
            }
            let mut text = String::new();
            file.read_to_string(&mut text).ok();
            let holder = match text.trim().parse::<u32>() {
                Ok(pid) => format!("uvo process {pid}"),
                Err(_) => "another uvo process".to_string(),
            };
            bail!(
                "{option} {}: in use by {holder} (lock {}); wait for it to end or choose another {option}",
                target.display(),
                path.display()
            );
        }
        let same = match (file.metadata(), std::fs::symlink_metadata(path)) {
            (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
            _ => false,
        };
        if !same {
            continue;
        }
        file.set_len(0)
            .and_then(|_| file.rewind())
            .and_then(|_| writeln!(file, "{}", std::process::id()))
            .with_context(|| format!("{}: cannot write the lock's pid", path.display()))?;
        return Ok(OutputLock {
            path: path.to_path_buf(),
            target: target.to_path_buf(),
            file,
        });
    }
    bail!("{}: the lock file keeps being replaced", path.display())
}

#[cfg(not(unix))]
fn take_at(path: &Path, target: &Path, _option: &str) -> Result<OutputLock> {
    Ok(OutputLock {
        path: path.to_path_buf(),
        target: target.to_path_buf(),
    })
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        // Removed while still held, so that no one locks the file after us
        // but before it goes (they would check and find it replaced).
        #[cfg(unix)]
        {
            use std::os::unix::fs::MetadataExt;
            let ours = match (self.file.metadata(), std::fs::symlink_metadata(&self.path)) {
                (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
                _ => false,
            };
            if ours {
                std::fs::remove_file(&self.path).ok();
            }
        }
    }
}

#[cfg(all(test, unix))]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_is_refused_naming_the_holder_and_freed_on_drop() {
        let dir = std::env::temp_dir().join(format!("uvo-lock-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let target = dir.join("run");
        let first = OutputLock::take(&target, "--out").unwrap();
        assert_eq!(
            std::fs::read_to_string(first.lock_file()).unwrap().trim(),
            std::process::id().to_string()
        );
        // flock locks belong to the open file, so a second open in one process is refused too.
        let e = format!(
            "{:#}",
            OutputLock::take(&dir.join("./run"), "--out").unwrap_err()
        );
        assert!(
            e.contains("--out") && e.contains(&format!("uvo process {}", std::process::id())),
            "{e}"
        );
        let lock_file = first.lock_file().to_path_buf();
        drop(first);
        assert!(!lock_file.exists());
        let again = OutputLock::take(&target, "--out").unwrap();
        drop(again);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_missing_folder_is_named() {
        let e = OutputLock::take(Path::new("/nonexistent-uvo-dir/out.txt"), "--out").unwrap_err();
        let e = format!("{e:#}");
        assert!(e.contains("/nonexistent-uvo-dir does not exist"), "{e}");
    }
}
