//! `src/reference` is the f64 oracle the tests compare the kernels with; the
//! product must not depend on it, or an oracle bug could hide in both sides
//! of a comparison. This fails when a non-test module of `src/` names it.

use crate::source_tree;
use source_tree::rust_files;
use std::path::Path;

/// The lines of `text` that use the reference module, up to the file's
/// `#[cfg(test)]` module (inline tests may use it), comments left out.
fn uses_of_reference(text: &str) -> Vec<(usize, String)> {
    let mut found = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let code = line.trim_start();
        if code.starts_with("#[cfg(test)]") {
            break;
        }
        if code.starts_with("//") {
            continue;
        }
        let code = code.split("//").next().unwrap_or("");
        if code.contains("reference::") || code.contains("use reference") {
            found.push((i + 1, line.trim().to_string()));
        }
    }
    found
}

#[test]
fn the_scan_finds_an_import_and_skips_tests_and_comments() {
    let text = "//! see crate::reference::lstm\nuse crate::reference::losses::Step;\n\
                fn f() {}\n#[cfg(test)]\nmod tests { use crate::reference::gemm; }\n";
    assert_eq!(
        uses_of_reference(text),
        vec![(2, "use crate::reference::losses::Step;".to_string())]
    );
}

#[test]
fn no_product_module_imports_the_reference() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    assert!(
        files.len() > 50,
        "found only {} files under src/",
        files.len()
    );
    let mut offenders = Vec::new();
    for file in files {
        if file.starts_with(src.join("reference")) {
            continue;
        }
        let text = std::fs::read_to_string(&file).unwrap();
        for (line, code) in uses_of_reference(&text) {
            offenders.push(format!("{}:{line}: {code}", file.display()));
        }
    }
    assert!(
        offenders.is_empty(),
        "product code uses the test oracle:\n{}",
        offenders.join("\n")
    );
}
