//! The renderer's WGSL parses and validates with naga (a WGSL mistake
//! fails here with the shader's own line, not at run time); both entry
//! points (colour and depth) are there.

#[test]
fn synth_render_wgsl_validates() {
    let src = include_str!("../../shaders/synth_render.wgsl");
    let module =
        naga::front::wgsl::parse_str(src).unwrap_or_else(|e| panic!("{}", e.emit_to_string(src)));
    let mut v = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    );
    v.validate(&module)
        .unwrap_or_else(|e| panic!("{}", e.emit_to_string(src)));
    assert!(module.entry_points.iter().any(|e| e.name == "render"));
    assert!(module.entry_points.iter().any(|e| e.name == "depth"));
}
