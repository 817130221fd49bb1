//! Records the git revision of the source tree at build time
//! (`UVO_GIT_REVISION`, "-dirty" when tracked files differ from it), so that
//! an installed binary reports the revision it was built from and never runs
//! `git` when it trains.

use std::path::Path;
use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .arg("-C")
        .arg(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    // Sources and the repository's HEAD, index and refs: any of them changing can change the answer.
    for path in ["src", "engine/src", "shaders", "Cargo.toml", "build.rs"] {
        println!("cargo:rerun-if-changed={path}");
    }
    if let Some(git_dir) = git(&["rev-parse", "--absolute-git-dir"]) {
        let common = git(&["rev-parse", "--git-common-dir"]).unwrap_or_else(|| git_dir.clone());
        let common = Path::new(env!("CARGO_MANIFEST_DIR")).join(common);
        for path in [
            Path::new(&git_dir).join("HEAD"),
            Path::new(&git_dir).join("index"),
            common.join("refs"),
            common.join("packed-refs"),
        ] {
            if path.exists() {
                println!("cargo:rerun-if-changed={}", path.display());
            }
        }
    }
    let revision = match git(&["rev-parse", "HEAD"]) {
        Some(rev) => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            if dirty {
                format!("{rev}-dirty")
            } else {
                rev
            }
        }
        None => "unknown".into(),
    };
    println!("cargo:rustc-env=UVO_GIT_REVISION={revision}");
}
