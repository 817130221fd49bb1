//! WGSL has no includes, so a kernel file under `shaders/` whose first line
//! is `// requires: a.wgsl parts/b.wgsl` is compiled after those files
//! (paths relative to `shaders/`), in that order and not recursively: the
//! line names every file the kernel needs. Files under `shaders/parts/` are
//! only such parts. Run by `engine/build.rs`, which embeds every assembled
//! kernel as a `shaders::Source`; the list is declared once, in the file.

use std::path::Path;

/// The files a kernel's first line requires, in assembly order.
pub fn requires(text: &str) -> Vec<String> {
    text.lines()
        .next()
        .and_then(|l| l.strip_prefix("// requires:"))
        .map(|list| list.split_whitespace().map(str::to_string).collect())
        .unwrap_or_default()
}

/// The kernel `file` of `dir` after the files it requires, and their names.
pub fn assemble(dir: &Path, file: &str) -> Result<(String, Vec<String>), String> {
    let read = |name: &str| {
        std::fs::read_to_string(dir.join(name))
            .map_err(|e| format!("{}: {e}", dir.join(name).display()))
    };
    let own = read(file)?;
    let parts = requires(&own);
    let mut source = String::new();
    for part in &parts {
        source += &read(part).map_err(|e| format!("{file} requires {part}: {e}"))?;
    }
    Ok((source + &own, parts))
}
