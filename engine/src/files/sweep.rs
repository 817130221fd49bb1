//! Removing the temporaries that a killed uvo process (kill -9, a full disk,
//! a power cut) left behind. Only what uvo itself names (see `temporary`),
//! of a process that is gone, and made before this process started: a
//! person's `.notes.tmp12` or a live writer's temporary is never touched.

use super::temporary::owner;
use std::path::{Path, PathBuf};
use std::time::SystemTime;

/// Whether process `pid` is alive (unknown where `/proc` is missing: assumed alive).
fn process_alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    let proc = Path::new("/proc");
    !proc.is_dir() || proc.join(pid.to_string()).exists()
}

/// When this process started, as far as the sweep knows: the first call.
/// The `uvo` binary calls it first thing in `main`, so that it is the start
/// to within milliseconds (/proc's start time counts from a boot time kept
/// in whole seconds, too coarse to tell a temporary of a process killed
/// just before this one started).
pub fn process_start() -> SystemTime {
    static START: std::sync::OnceLock<SystemTime> = std::sync::OnceLock::new();
    *START.get_or_init(SystemTime::now)
}

/// Removes the stale temporaries in `dir`; returns them. A missing folder has none.
pub fn remove_stale_temporaries(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let start = process_start();
    let mut removed = Vec::new();
    for entry in entries.flatten() {
        let Some(pid) = entry.file_name().to_str().and_then(owner) else {
            continue;
        };
        if process_alive(pid) {
            continue;
        }
        // The entry itself, not what a link points at.
        let Ok(meta) = std::fs::symlink_metadata(entry.path()) else {
            continue;
        };
        if !meta.modified().is_ok_and(|m| m < start) {
            continue;
        }
        let path = entry.path();
        let gone = if meta.is_dir() {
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

    fn set_mtime(path: &Path, t: SystemTime) {
        std::fs::File::options()
            .write(true)
            .open(path)
            .unwrap()
            .set_modified(t)
            .unwrap();
    }

    #[test]
    fn only_old_uvo_temporaries_of_dead_processes_go() {
        let dir = std::env::temp_dir().join(format!("uvo-sweep-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let long_ago = SystemTime::UNIX_EPOCH + std::time::Duration::from_secs(1_000_000_000);
        // Linux pids stay below 2^22: no process 999999999 exists.
        let stale = dir.join(".a.txt.uvo-tmp.999999999.0000abcd");
        let fresh = dir.join(".b.txt.uvo-tmp.999999999.0000abce");
        let own = dir.join(format!(".c.txt.uvo-tmp.{}.0000abcf", std::process::id()));
        let old_style = dir.join(".d.txt.tmp999999999");
        let users = dir.join(".thesis.tmp999999");
        let kept = dir.join("e.txt");
        for p in [&stale, &fresh, &own, &old_style, &kept] {
            std::fs::write(p, b"x").unwrap();
        }
        std::fs::create_dir_all(&users).unwrap();
        std::fs::write(users.join("ch1.txt"), b"chapter").unwrap();
        for p in [&stale, &own, &old_style, &kept] {
            set_mtime(p, long_ago);
        }
        // `fresh` is newer than this process: a writer that started after us.
        set_mtime(
            &fresh,
            SystemTime::now() + std::time::Duration::from_secs(3600),
        );
        let removed = remove_stale_temporaries(&dir);
        assert_eq!(removed, vec![stale.clone()]);
        assert!(!stale.exists());
        for p in [&fresh, &own, &old_style, &kept, &users.join("ch1.txt")] {
            assert!(p.exists(), "{}", p.display());
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
