//! Embeds the kernels: every `shaders/*.wgsl` assembled after the files its
//! first line requires (`shader_build/compose.rs`), and the GEMMs written by
//! their generator (`shader_build/gemm.rs`), each as a `shaders::Source`
//! constant named after its file (`conv2d_fwd.wgsl` is `CONV2D_FWD`) and
//! listed in `shaders::ALL`.

#[path = "shader_build/compose.rs"]
mod compose;
#[path = "shader_build/gemm.rs"]
mod gemm;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One embedded kernel source.
struct Entry {
    stem: String,
    origin: String,
    requires: Vec<String>,
    path: PathBuf,
}

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    let shaders = manifest.join("../shaders");
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets it")).join("shaders");
    println!("cargo:rerun-if-changed={}", shaders.display());
    println!("cargo:rerun-if-changed=shader_build");
    std::fs::create_dir_all(&out).expect("creating OUT_DIR/shaders");
    let mut files: Vec<String> = std::fs::read_dir(&shaders)
        .unwrap_or_else(|e| panic!("reading {}: {e}", shaders.display()))
        .map(|e| {
            e.expect("a directory entry")
                .file_name()
                .to_string_lossy()
                .into_owned()
        })
        .filter(|f| f.ends_with(".wgsl"))
        .collect();
    files.sort();
    let mut entries = Vec::new();
    for file in &files {
        let (source, requires) =
            compose::assemble(&shaders, file).unwrap_or_else(|e| panic!("{e}"));
        entries.push(write(
            &out,
            file,
            &format!("shaders/{file}"),
            requires,
            &source,
        ));
    }
    for (file, source) in [
        ("gemm.wgsl", gemm::scalar(gemm::ORIGIN, 8, 8)),
        ("gemm_vec4.wgsl", gemm::vec4(gemm::ORIGIN, 8, 8)),
    ] {
        assert!(
            !files.iter().any(|f| f == file),
            "shaders/{file} would shadow the generated kernel of the same name"
        );
        entries.push(write(
            &out,
            file,
            "engine/shader_build/gemm.rs",
            Vec::new(),
            &source,
        ));
    }
    let mut rust = String::from("// Written by engine/build.rs.\n");
    for e in &entries {
        let requires: Vec<String> = e.requires.iter().map(|r| format!("{r:?}")).collect();
        let after = if e.requires.is_empty() {
            String::new()
        } else {
            format!(", after {}", e.requires.join(", "))
        };
        writeln!(
            rust,
            "/// `{}`{after}.\npub const {}: Source = Source {{ name: {:?}, origin: {:?}, requires: &[{}], source: include_str!({:?}) }};",
            e.origin,
            e.stem.to_uppercase(),
            e.stem,
            e.origin,
            requires.join(", "),
            e.path.display().to_string(),
        )
        .expect("writing to a String");
    }
    let all: Vec<String> = entries.iter().map(|e| e.stem.to_uppercase()).collect();
    writeln!(
        rust,
        "/// Every kernel source.\npub const ALL: &[Source] = &[{}];",
        all.join(", ")
    )
    .expect("writing to a String");
    std::fs::write(out.join("sources.rs"), rust).expect("writing OUT_DIR/shaders/sources.rs");
}

fn write(out: &Path, file: &str, origin: &str, requires: Vec<String>, source: &str) -> Entry {
    let path = out.join(file);
    // Unchanged files keep their time stamps, so that nothing rebuilds for them.
    if std::fs::read_to_string(&path).ok().as_deref() != Some(source) {
        std::fs::write(&path, source).unwrap_or_else(|e| panic!("writing {}: {e}", path.display()));
    }
    Entry {
        stem: file.trim_end_matches(".wgsl").to_string(),
        origin: origin.to_string(),
        requires,
        path,
    }
}
