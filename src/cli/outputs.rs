//! What every command does before it reads or writes anything: checks that
//! its outputs are not its inputs (nor one another), and locks each output
//! for the whole run, so that a second uvo writing there is refused at once.

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use uvo::files::OutputLock;

/// An output of a command: the option that names it, its path, and whether
/// it is a folder (its parents are made, as the command would) or a file
/// (its folder must exist).
pub struct Output<'a> {
    pub option: &'a str,
    pub path: &'a Path,
    pub folder: bool,
}

pub fn file<'a>(option: &'a str, path: &'a Path) -> Output<'a> {
    Output {
        option,
        path,
        folder: false,
    }
}

pub fn folder<'a>(option: &'a str, path: &'a Path) -> Output<'a> {
    Output {
        option,
        path,
        folder: true,
    }
}

/// The locks of a command's outputs, held until it is dropped at the command's end.
pub struct Claim {
    _locks: Vec<OutputLock>,
}

/// `path` made absolute with every link resolved, as far as it exists.
fn resolved(path: &Path) -> PathBuf {
    if let Ok(p) = std::fs::canonicalize(path) {
        return p;
    }
    match (path.parent(), path.file_name()) {
        (Some(parent), Some(name)) if !parent.as_os_str().is_empty() => resolved(parent).join(name),
        (_, Some(name)) => std::env::current_dir().unwrap_or_default().join(name),
        _ => path.to_path_buf(),
    }
}

fn folder_of(path: &Path) -> &Path {
    path.parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// Checks `outputs` against each other and against `inputs` (option, path),
/// then locks every output. Nothing of the outputs is read or written before.
pub fn claim(outputs: &[Output], inputs: &[(&str, &Path)]) -> Result<Claim> {
    let mut seen: Vec<(&str, &Path, PathBuf)> = Vec::new();
    for o in outputs {
        let r = resolved(o.path);
        if let Some((option, path, _)) = seen.iter().find(|(_, _, s)| *s == r) {
            bail!(
                "{} {} and {option} {} are one file: each output needs its own path",
                o.option,
                o.path.display(),
                path.display()
            );
        }
        for (option, input) in inputs {
            let i = resolved(input);
            if i == r {
                bail!(
                    "{} {} is the input {option} {}: writing it would replace what is read; choose another {}",
                    o.option,
                    o.path.display(),
                    input.display(),
                    o.option
                );
            }
            if o.folder && i.starts_with(&r) {
                bail!(
                    "{} {}: holds the input {option} {}; choose an output folder outside the inputs",
                    o.option,
                    o.path.display(),
                    input.display()
                );
            }
        }
        seen.push((o.option, o.path, r));
    }
    let mut locks = Vec::new();
    for o in outputs {
        let parent = folder_of(o.path);
        if o.folder {
            std::fs::create_dir_all(parent).with_context(|| {
                format!(
                    "{} {}: cannot create its folder {}",
                    o.option,
                    o.path.display(),
                    parent.display()
                )
            })?;
        } else if !parent.is_dir() {
            bail!(
                "{} {}: the folder {} does not exist",
                o.option,
                o.path.display(),
                parent.display()
            );
        }
        if !o.folder && o.path.is_dir() {
            bail!("{} {}: is a folder, not a file", o.option, o.path.display());
        }
        locks.push(OutputLock::take(o.path, o.option)?);
    }
    Ok(Claim { _locks: locks })
}
