//! Each layer uses only the ones below it (DESIGN.md): every `crate::NAME`
//! a module names must be of a lower layer than its own, in `uvo` (`src/`)
//! and in the engine crate (`engine/src/`), each with its own order. A
//! strict order of layers also rules out import cycles. The engine sits
//! below all of `uvo` by construction: it cannot name `uvo` at all. The
//! binary (`src/cli/`, `src/main.rs`) is above everything and names the
//! library as `uvo::`.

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

/// The layers of the engine, bottom up: the `Op` interface below the op
/// families that implement it, and both below the graph that records them.
/// `HostTensor` and `kernel_params!` are named at the crate root.
const ENGINE_LAYERS: [&[&str]; 6] = [
    &["files", "host_memory"],
    &["gpu", "kernel_params"],
    &["tensor", "shaders", "host_tensor", "HostTensor"],
    &["op"],
    &["ops"],
    &["graph"],
];

fn layer_in(layers: &[&[&str]], module: &str) -> Option<usize> {
    layers.iter().position(|l| l.contains(&module))
}

fn layer_of(module: &str) -> Option<usize> {
    layer_in(&LAYERS, module)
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

/// Where the modules of the crate whose sources are `src` name modules of
/// their own or a higher layer (or of none), and how many files were checked.
fn offences(src: &Path, layers: &[&[&str]], above_all: &[&str]) -> (Vec<String>, usize) {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let mut offences = Vec::new();
    let mut checked = 0;
    for file in files {
        let relative = file.strip_prefix(src).unwrap();
        let first = relative.components().next().unwrap().as_os_str();
        let module = Path::new(first)
            .file_stem()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        if above_all.contains(&module.as_str()) {
            continue;
        }
        let Some(own) = layer_in(layers, &module) else {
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
            match layer_in(layers, &name) {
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
    (offences, checked)
}

#[test]
fn every_module_names_only_lower_layers() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let (offences, checked) = offences(&src, &LAYERS, &["cli", "main", "lib"]);
    assert!(checked > 100, "only {checked} files checked under src/");
    assert!(
        offences.is_empty(),
        "upward or unknown imports:\n{}",
        offences.join("\n")
    );
}

#[test]
fn every_engine_module_names_only_lower_layers() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("engine/src");
    let (offences, checked) = offences(&src, &ENGINE_LAYERS, &["lib"]);
    assert!(
        checked > 50,
        "only {checked} files checked under engine/src/"
    );
    assert!(
        offences.is_empty(),
        "upward or unknown imports in the engine:\n{}",
        offences.join("\n")
    );
}

#[test]
fn an_upward_import_is_an_offence() {
    let dir = std::env::temp_dir().join(format!("uvo-layers-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("ops")).unwrap();
    std::fs::write(
        dir.join("ops/conv.rs"),
        "use crate::graph::Graph;\nuse crate::gpu::Gpu;\n",
    )
    .unwrap();
    std::fs::write(dir.join("graph.rs"), "use crate::ops::conv;\n").unwrap();
    let (found, checked) = offences(&dir, &ENGINE_LAYERS, &[]);
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(checked, 2);
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].contains("ops/conv.rs:1: ops (layer 4) names graph (layer 5)"),
        "{found:?}"
    );
}
