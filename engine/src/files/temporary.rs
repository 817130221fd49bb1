//! The temporaries that stand in for an output until it is complete. Their
//! names, `.NAME.uvo-tmp.PID.RANDOM`, say which target they stand for, which
//! process made them and that uvo made them at all, so that the sweep of a
//! later run can remove its own leftovers and nothing a user named alike.
//! They are created only where nothing stood (O_EXCL, and no link followed),
//! so a link planted at a guessed name cannot redirect a write.

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// The marker between a temporary's target name and its owner.
const MARKER: &str = ".uvo-tmp.";

/// The folder an output lives in (`.` for a bare name).
pub fn folder_of(path: &Path) -> &Path {
    path.parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// A fresh temporary name beside `path`; nothing is created.
fn candidate(path: &Path) -> Result<PathBuf> {
    let name = path
        .file_name()
        .with_context(|| format!("{}: not a file path", path.display()))?;
    let salt: u32 = rand::random();
    Ok(folder_of(path).join(format!(
        ".{}{MARKER}{}.{salt:08x}",
        name.to_string_lossy(),
        std::process::id()
    )))
}

/// Why the folder of `path` cannot hold its temporary, in the target's terms
/// (the temporary's own name means nothing to the user).
fn creation_error(path: &Path, e: std::io::Error) -> anyhow::Error {
    let folder = folder_of(path);
    if e.kind() == std::io::ErrorKind::NotFound {
        anyhow::anyhow!(
            "{}: cannot write: the folder {} does not exist",
            path.display(),
            folder.display()
        )
    } else {
        anyhow::Error::new(e).context(format!(
            "{}: cannot write into the folder {}",
            path.display(),
            folder.display()
        ))
    }
}

/// Opens `tmp` for writing only if nothing, not even a dangling link, has that name.
fn open_new(tmp: &Path) -> std::io::Result<std::fs::File> {
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options
            .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
            .mode(0o666);
    }
    options.open(tmp)
}

/// Makes a fresh temporary for `path` with `make`, trying another name
/// while one is taken (another writer's, or a planted link).
fn create_with<T>(path: &Path, make: impl Fn(&Path) -> std::io::Result<T>) -> Result<(PathBuf, T)> {
    for _ in 0..16 {
        let tmp = candidate(path)?;
        match make(&tmp) {
            Ok(made) => return Ok((tmp, made)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(creation_error(path, e)),
        }
    }
    bail!(
        "{}: cannot find a free temporary name in {}",
        path.display(),
        folder_of(path).display()
    )
}

/// Creates a new temporary file for `path` in its folder: never an existing
/// name, never through a link. Returns its name and the open file.
pub fn create_file(path: &Path) -> Result<(PathBuf, std::fs::File)> {
    create_with(path, open_new)
}

/// Creates a new, empty temporary folder for `path` beside it (mkdir does
/// not follow a link and fails on any existing name).
pub fn create_folder(path: &Path) -> Result<PathBuf> {
    create_with(path, |p: &Path| std::fs::create_dir(p)).map(|(tmp, ())| tmp)
}

/// The process id in a temporary's name, if the name is one uvo makes.
pub fn owner(name: &str) -> Option<u32> {
    let rest = name.strip_prefix('.')?;
    let (target, tail) = rest.rsplit_once(MARKER)?;
    let (pid, salt) = tail.split_once('.')?;
    let digits = |s: &str, radix: u32| !s.is_empty() && s.chars().all(|c| c.is_digit(radix));
    if target.is_empty() || !digits(pid, 10) || salt.len() != 8 || !digits(salt, 16) {
        return None;
    }
    pid.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_uvo_names_parse() {
        assert_eq!(owner(".last.safetensors.uvo-tmp.1234.0badcafe"), Some(1234));
        assert_eq!(owner("last.safetensors.uvo-tmp.1234.0badcafe"), None);
        // The names of earlier releases and of people's own files are not uvo's.
        assert_eq!(owner(".last.safetensors.tmp1234"), None);
        assert_eq!(owner(".thesis.tmp999999"), None);
        assert_eq!(owner(".x.uvo-tmp.12.cafe"), None);
        assert_eq!(owner(".x.uvo-tmp.12.0badcafe.bak"), None);
        assert_eq!(owner("..uvo-tmp.12.0badcafe"), None);
    }

    #[test]
    fn a_planted_link_is_never_written_through() {
        let dir = std::env::temp_dir().join(format!("uvo-tmp-link-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let victim = dir.join("victim.txt");
        std::fs::write(&victim, b"precious").unwrap();
        #[cfg(unix)]
        {
            let planted = dir.join(".out.txt.uvo-tmp.1.0badcafe");
            std::os::unix::fs::symlink(&victim, &planted).unwrap();
            assert!(open_new(&planted).is_err());
            let dangling = dir.join(".out.txt.uvo-tmp.2.0badcafe");
            std::os::unix::fs::symlink(dir.join("nowhere"), &dangling).unwrap();
            assert!(open_new(&dangling).is_err());
            assert!(!dir.join("nowhere").exists());
        }
        assert_eq!(std::fs::read(&victim).unwrap(), b"precious");
        let (tmp, _f) = create_file(&dir.join("out.txt")).unwrap();
        let name = tmp.file_name().unwrap().to_string_lossy().into_owned();
        assert_eq!(owner(&name), Some(std::process::id()));
        // A second temporary for the same target gets its own name.
        let (other, _g) = create_file(&dir.join("out.txt")).unwrap();
        assert_ne!(tmp, other);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_missing_folder_is_named_not_the_temporary() {
        let e = create_file(Path::new("/nonexistent-uvo-folder/out.txt")).unwrap_err();
        let e = format!("{e:#}");
        assert!(
            e.contains("/nonexistent-uvo-folder does not exist") && !e.contains(MARKER),
            "{e}"
        );
    }
}
