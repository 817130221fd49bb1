//! Each layer of `uvo` uses only the ones below it (DESIGN.md): every
//! `crate::NAME` a module of `src/` names must be of a lower layer than its
//! own. A strict order of layers also rules out import cycles. The engine
//! crate (`engine/`) sits below all of them by construction: it cannot name
//! `uvo` at all. The binary (`src/cli/`, `src/main.rs`) is above everything
//! and names the library as `uvo::`.

use crate::source_tree;
use source_tree::rust_files;
use std::path::Path;

/// The layers of the `uvo` library, bottom up; a module may name modules of
/// lower layers only.
const LAYERS: [&[&str]; 7] = [
    // The engine's modules, re-exported.
    &["files", "gpu", "graph", "kernel_params", "ops", "tensor"],
    &["lie", "output_manifest"],
    &["model", "eval", "posegraph", "loss_file"],
    &["data", "reference"],
    &["infer"],
    &["robot", "train", "loopclose", "bench"],
    &["reproduce"],
];

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&module))
}

/// The modules a file's code names as `crate::NAME` (comments left out), with their line numbers.
fn named_modules(text: &str) -> Vec<(usize, String)> {
    let mut found = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let code = line.split("//").next().unwrap_or("");
        let mut rest = code;
        while let Some(at) = rest.find("crate::") {
            let tail = &rest[at + "crate::".len()..];
            let name: String = tail
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            // `$crate::` inside a macro names the engine, not a module here.
            let macro_crate = rest[..at].ends_with('$');
            if !name.is_empty() && !macro_crate {
                found.push((i + 1, name));
            }
            rest = tail;
        }
    }
    found
}

#[test]
fn the_scan_reads_paths_and_skips_comments() {
    let text = "use crate::lie::Pose; // crate::train in a comment\n\
                let x = crate::model::NetworkConfig::micro(); $crate::gpu::Gpu\n";
    assert_eq!(
        named_modules(text),
        vec![(1, "lie".to_string()), (2, "model".to_string())]
    );
    assert!(layer_of("lie") < layer_of("model"));
    assert_eq!(layer_of("nowhere"), None);
}

#[test]
fn every_module_names_only_lower_layers() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut offences = Vec::new();
    let mut checked = 0;
    for file in files {
        let relative = file.strip_prefix(&src).unwrap();
        let first = relative.components().next().unwrap().as_os_str();
        let module = Path::new(first)
            .file_stem()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        if module == "cli" || module == "main" || module == "lib" {
            continue;
        }
        let Some(own) = layer_of(&module) else {
            offences.push(format!(
                "{}: module {module} is in no layer of tests/house/layers.rs",
                relative.display()
            ));
            continue;
        };
        checked += 1;
        let text = std::fs::read_to_string(&file).unwrap();
        for (line, name) in named_modules(&text) {
            if name == module {
                continue;
            }
            match layer_of(&name) {
                Some(l) if l < own => {}
                Some(l) => offences.push(format!(
                    "{}:{line}: {module} (layer {own}) names {name} (layer {l})",
                    relative.display()
                )),
                None => offences.push(format!(
                    "{}:{line}: names crate::{name}, which is in no layer",
                    relative.display()
                )),
            }
        }
    }
    assert!(checked > 100, "only {checked} files checked under src/");
    assert!(
        offences.is_empty(),
        "upward or unknown imports:\n{}",
        offences.join("\n")
    );
}
