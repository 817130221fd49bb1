//! Every WGSL file under `shaders/` parses and validates with naga, so a
//! shader mistake fails `cargo test` with the file and line, not at run time.
//! The folder is globbed: new shaders are covered without editing this test.
//! WGSL has no includes: a shader whose first line is `// requires: a.wgsl
//! b.wgsl` is validated with those files of `shaders/` prepended in that
//! order (as its Rust side assembles it with `concat!`); files under
//! `shaders/parts/` are only such parts, validated inside the files that
//! require them.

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
    let module = match naga::front::wgsl::parse_str(&source) {
        Ok(m) => m,
        Err(e) => return Some(e.emit_to_string_with_path(&source, &name)),
    };
    let mut validator = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    );
    match validator.validate(&module) {
        Ok(_) => None,
        Err(e) => Some(e.emit_to_string_with_path(&source, &name)),
    }
}

#[test]
fn every_shader_parses_and_validates() {
    let files = wgsl_files();
    assert!(!files.is_empty(), "no .wgsl files found under shaders/");
    let errors: Vec<String> = files.iter().filter_map(|p| check(p)).collect();
    assert!(
        errors.is_empty(),
        "{} of {} shaders are invalid:\n{}",
        errors.len(),
        files.len(),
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
fn variants_are_assembled_as_their_files_say() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let variants = uvo::ops::shader_variant::all();
    // Every file made of parts (`shaders/parts/`) is one of the variants.
    let mut named: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|f| f.ends_with(".wgsl"))
        .filter(|f| {
            std::fs::read_to_string(dir.join(f))
                .unwrap()
                .starts_with("// requires: parts/")
        })
        .collect();
    named.sort();
    let mut files: Vec<String> = variants.iter().map(|v| v.file.to_string()).collect();
    files.sort();
    assert_eq!(
        files, named,
        "variant files against ops::shader_variant::all()"
    );
    for v in variants {
        let from_file = assembled(&dir.join(v.file)).unwrap();
        assert!(
            from_file == v.source,
            "{}: its Rust side assembles other parts than its `// requires:` line names",
            v.file
        );
    }
}
