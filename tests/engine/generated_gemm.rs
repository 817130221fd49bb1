//! The GEMM generator (`engine/shader_build/gemm.rs`, run by the engine's
//! build script): the embedded kernels are its 8 x 8 blocks, and the blocks it
//! can write at other sizes are valid WGSL too, so a change of the tile is a
//! change of two numbers.

#[path = "../../engine/shader_build/gemm.rs"]
mod gemm;

fn validate(what: &str, source: &str) {
    let module = naga::front::wgsl::parse_str(source)
        .unwrap_or_else(|e| panic!("{what}: {}", e.emit_to_string(source)));
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("{what}: {}", e.emit_to_string(source)));
}

#[test]
fn the_embedded_gemms_are_the_generators_8x8_blocks() {
    assert_eq!(uvo::shaders::GEMM.source, gemm::scalar(gemm::ORIGIN, 8, 8));
    assert_eq!(
        uvo::shaders::GEMM_VEC4.source,
        gemm::vec4(gemm::ORIGIN, 8, 8)
    );
    assert_eq!(uvo::shaders::GEMM.origin, "engine/shader_build/gemm.rs");
    let entries = |s: &str| s.matches("@compute").count();
    assert_eq!(entries(uvo::shaders::GEMM.source), 1);
    assert_eq!(entries(uvo::shaders::GEMM_VEC4.source), 4);
}

#[test]
fn the_generator_writes_valid_wgsl_at_other_block_sizes() {
    for (r, c) in [(1, 4), (3, 8), (4, 4), (8, 12)] {
        let source = gemm::scalar(gemm::ORIGIN, r, c);
        assert_eq!(
            source.matches("store(row0").count(),
            r * c,
            "{r}x{c} stores"
        );
        validate(&format!("scalar {r}x{c}"), &source);
    }
    for (r, c) in [(4, 4), (4, 8), (8, 4), (12, 8)] {
        let source = gemm::vec4(gemm::ORIGIN, r, c);
        assert_eq!(
            source.matches("store(row0").count(),
            4 * r * c,
            "{r}x{c} stores in 4 entries"
        );
        validate(&format!("vec4 {r}x{c}"), &source);
    }
}
