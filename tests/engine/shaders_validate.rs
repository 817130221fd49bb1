//! Every WGSL file under `shaders/` parses and validates with naga, so a
//! shader mistake fails `cargo test` with the file and line, not at run time.
//! The folder is globbed: new shaders are covered without editing this test.
//! WGSL has no includes: a shader whose first line is `// requires: a.wgsl
//! b.wgsl` is validated with those files of `shaders/` prepended in that
//! order (as the engine's build script assembles it, `uvo::shaders`); files
//! under `shaders/parts/` are only such parts, validated inside the files
//! that require them. The generated GEMMs are validated as embedded.

use std::path::{Path, PathBuf};

fn wgsl_files() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "wgsl"))
        .collect();
    files.sort();
    files
}

/// The file's text after the files its `// requires:` line names.
fn assembled(path: &Path) -> Result<String, String> {
    let own = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut source = String::new();
    if let Some(list) = own
        .lines()
        .next()
        .and_then(|l| l.strip_prefix("// requires:"))
    {
        for dep in list.split_whitespace() {
            let dep_path = path.with_file_name(dep);
            source += &std::fs::read_to_string(&dep_path)
                .map_err(|e| format!("{}: required {}: {e}", path.display(), dep_path.display()))?;
        }
    }
    Ok(source + &own)
}

/// The error of one shader, with its file name and line, or None when valid.
/// (Line numbers of a shader with requirements count from the start of the
/// assembled text.)
fn check(path: &Path) -> Option<String> {
    let name = path.display().to_string();
    let source = match assembled(path) {
        Ok(s) => s,
        Err(e) => return Some(e),
    };
    check_source(&name, &source)
}

/// naga's verdict on one source: None when it parses and validates.
fn check_source(name: &str, source: &str) -> Option<String> {
    let module = match naga::front::wgsl::parse_str(source) {
        Ok(m) => m,
        Err(e) => return Some(e.emit_to_string_with_path(source, name)),
    };
    let mut validator = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    );
    match validator.validate(&module) {
        Ok(_) => None,
        Err(e) => Some(e.emit_to_string_with_path(source, name)),
    }
}

#[test]
fn every_shader_parses_and_validates() {
    let files = wgsl_files();
    assert!(!files.is_empty(), "no .wgsl files found under shaders/");
    let mut errors: Vec<String> = files.iter().filter_map(|p| check(p)).collect();
    let generated: Vec<_> = uvo::shaders::ALL
        .iter()
        .filter(|s| !s.origin.starts_with("shaders/"))
        .collect();
    assert!(generated.len() >= 2, "the generated GEMMs are embedded");
    errors.extend(
        generated
            .iter()
            .filter_map(|s| check_source(s.name, s.source)),
    );
    assert!(
        errors.is_empty(),
        "{} of {} shaders are invalid:\n{}",
        errors.len(),
        files.len() + generated.len(),
        errors.join("\n")
    );
}

#[test]
fn a_broken_shader_is_reported_with_its_line() {
    let dir = std::env::temp_dir().join(format!("uvo-shader-check-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("broken.wgsl");
    std::fs::write(
        &bad,
        "@compute @workgroup_size(1)\nfn main() {\n    let a: f32 = 1u;\n}\n",
    )
    .unwrap();
    let msg = check(&bad).expect("a type mismatch must be rejected");
    std::fs::remove_dir_all(&dir).ok();
    assert!(
        msg.contains("broken.wgsl:3"),
        "error should point at line 3: {msg}"
    );
}

#[test]
fn every_file_is_embedded_as_its_first_line_says() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut files: Vec<String> = wgsl_files()
        .iter()
        .map(|p| format!("shaders/{}", p.file_name().unwrap().to_string_lossy()))
        .collect();
    files.sort();
    let mut embedded: Vec<String> = uvo::shaders::ALL
        .iter()
        .filter(|s| s.origin.starts_with("shaders/"))
        .map(|s| s.origin.to_string())
        .collect();
    embedded.sort();
    assert_eq!(
        embedded, files,
        "files of shaders/ against uvo::shaders::ALL"
    );
    for s in uvo::shaders::ALL
        .iter()
        .filter(|s| s.origin.starts_with("shaders/"))
    {
        let path = dir.join(s.origin.trim_start_matches("shaders/"));
        assert!(
            assembled(&path).unwrap() == s.source,
            "{}: embedded with other parts than its `// requires:` line names",
            s.origin
        );
        let first = std::fs::read_to_string(&path).unwrap();
        let named: Vec<&str> = first
            .lines()
            .next()
            .and_then(|l| l.strip_prefix("// requires:"))
            .map(|l| l.split_whitespace().collect())
            .unwrap_or_default();
        assert_eq!(s.requires, named.as_slice(), "{}", s.origin);
        assert_eq!(
            uvo::shaders::Source::named(s.name).unwrap().origin,
            s.origin
        );
    }
    assert!(uvo::shaders::Source::named("no_such_kernel").is_none());
}
