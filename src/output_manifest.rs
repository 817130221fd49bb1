//! The manifest of a folder that a command fills a group of files at a time
//! (`uvo infer`: three files per sequence): `manifest.json` lists the groups
//! whose files are all written. A group is taken off the list before its
//! files are rewritten and put back after the last one, so a kill at any
//! moment leaves every listed file complete and of one run; readers refuse a
//! file of such a folder that the manifest does not list.

use crate::files::write_atomic;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

pub const MANIFEST_NAME: &str = "manifest.json";

#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    /// The command that writes the folder.
    pub writer: String,
    /// Complete groups: name -> the files (names in the folder) and a note.
    pub groups: BTreeMap<String, Group>,
}

#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Group {
    pub files: Vec<String>,
    #[serde(default)]
    pub detail: serde_json::Value,
}

fn read(dir: &Path) -> Result<Option<Manifest>> {
    let path = dir.join(MANIFEST_NAME);
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(None);
    };
    serde_json::from_str(&text)
        .map(Some)
        .with_context(|| format!("{}: not a manifest (damaged?)", path.display()))
}

fn write(dir: &Path, m: &Manifest) -> Result<()> {
    write_atomic(
        &dir.join(MANIFEST_NAME),
        serde_json::to_string_pretty(m)?.as_bytes(),
    )
}

/// The complete group `name` of the folder's manifest, if it lists it.
pub fn group(dir: &Path, name: &str) -> Result<Option<Group>> {
    Ok(read(dir)?.and_then(|mut m| m.groups.remove(name)))
}

/// Takes `group` off the list before its files are (re)written.
pub fn begin_group(dir: &Path, writer: &str, group: &str) -> Result<()> {
    begin_groups(dir, writer, &[group])
}

/// Takes every one of `groups` off the list, in one write of the manifest.
pub fn begin_groups(dir: &Path, writer: &str, groups: &[&str]) -> Result<()> {
    let mut m = read(dir)?.unwrap_or_default();
    m.writer = writer.to_string();
    for g in groups {
        m.groups.remove(*g);
    }
    write(dir, &m)
}

/// Lists `group` as complete once all its files are written.
pub fn finish_group(
    dir: &Path,
    writer: &str,
    group: &str,
    files: &[&Path],
    detail: serde_json::Value,
) -> Result<()> {
    let files = files.iter().map(|f| f.to_path_buf()).collect();
    finish_groups(dir, writer, &[(group.to_string(), files, detail)])
}

/// Lists every group (name, its files, a note) as complete, in one write.
pub fn finish_groups(
    dir: &Path,
    writer: &str,
    groups: &[(String, Vec<std::path::PathBuf>, serde_json::Value)],
) -> Result<()> {
    let mut m = read(dir)?.unwrap_or_default();
    m.writer = writer.to_string();
    for (group, files, detail) in groups {
        let names = files
            .iter()
            .map(|f| {
                f.file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .with_context(|| format!("{}: not a file", f.display()))
            })
            .collect::<Result<_>>()?;
        m.groups.insert(
            group.clone(),
            Group {
                files: names,
                detail: detail.clone(),
            },
        );
    }
    write(dir, &m)
}

/// Refuses `file` when its folder has a manifest that does not list it
/// (a group its writer did not finish); files of folders without one pass.
pub fn check_listed(file: &Path) -> Result<()> {
    let dir = file
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let Some(m) = read(dir)? else { return Ok(()) };
    let Some(name) = file.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return Ok(());
    };
    if !m.groups.values().any(|g| g.files.contains(&name)) {
        bail!(
            "{}: not listed in {} as complete: `{}` stopped before finishing it (killed, or the disk filled); run it again",
            file.display(),
            dir.join(MANIFEST_NAME).display(),
            m.writer
        );
    }
    Ok(())
}

/// The detail recorded with the group that lists `file` (none where the
/// folder has no manifest or no group lists it).
pub fn detail_of(file: &Path) -> Result<Option<serde_json::Value>> {
    let dir = file
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let Some(m) = read(dir)? else { return Ok(None) };
    let Some(name) = file.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return Ok(None);
    };
    Ok(m.groups
        .into_values()
        .find(|g| g.files.contains(&name))
        .map(|g| g.detail))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_begun_group_is_refused_until_finished() {
        let dir = std::env::temp_dir().join(format!("uvo-manifest-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("00.txt");
        std::fs::write(&file, "1 0 0 0 0 1 0 0 0 0 1 0\n").unwrap();
        // No manifest: any file passes (the folder was not written by a manifest writer).
        assert!(check_listed(&file).is_ok());
        begin_group(&dir, "uvo infer", "00").unwrap();
        let e = check_listed(&file).unwrap_err().to_string();
        assert!(
            e.contains("00.txt") && e.contains("uvo infer") && e.contains(MANIFEST_NAME),
            "{e}"
        );
        finish_group(
            &dir,
            "uvo infer",
            "00",
            &[&file],
            serde_json::json!({ "frames": 1 }),
        )
        .unwrap();
        assert!(check_listed(&file).is_ok());
        // Rewriting the group takes it off the list again.
        begin_group(&dir, "uvo infer", "00").unwrap();
        assert!(check_listed(&file).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }
}
