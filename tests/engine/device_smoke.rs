//! The device layer end to end: a dispatch with parameters and two storage
//! buffers, read back through staging.

use uvo::gpu::{Gpu, KernelSpec};

uvo::kernel_params! {
    /// The SAXPY shader's `Params`.
    struct SaxpyParams { n: u32, a: f32, _pad: [u32; 2] }
}

uvo::kernel_params! {
    /// Half of it: what a host struct that no longer mirrors its shader looks like.
    struct TooShort { n: u32, a: f32 }
}

const SAXPY: &str = r#"
struct Params { n: u32, a: f32, _p0: u32, _p1: u32 }
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> y: array<f32>;
override WG: u32 = 64u;
@compute @workgroup_size(WG)
fn saxpy(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i < params.n) { y[i] = params.a * x[i] + y[i]; }
}
"#;

#[test]
fn saxpy_dispatch_reads_back_expected_values() {
    // Its own device: the shared one's pipeline cache holds the other tests' pipelines too.
    let gpu = Gpu::new().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let n = 1000usize;
    let x: Vec<f32> = (0..n).map(|i| i as f32).collect();
    let y: Vec<f32> = (0..n).map(|i| 1.0 - i as f32 * 0.5).collect();
    let bx = gpu.upload_f32("x", &x);
    let by = gpu.upload_f32("y", &y);
    let spec = KernelSpec::new("saxpy_test", SAXPY, "saxpy").with("WG", 64.0);
    let d = gpu
        .dispatch(
            &spec,
            &SaxpyParams {
                n: n as u32,
                a: 2.0,
                _pad: [0; 2],
            },
            &[&bx, &by],
            [(n as u32).div_ceil(64), 1, 1],
        )
        .unwrap();
    gpu.run(&[d.clone(), d]).unwrap();
    let out = gpu.read_f32(&by, n).unwrap();
    for i in 0..n {
        assert_eq!(out[i], y[i] + 4.0 * x[i], "element {i}");
    }
    assert_eq!(gpu.pipelines.len(), 1, "pipeline compiled once and cached");
}

#[test]
fn parameters_that_do_not_mirror_the_shader_are_refused_by_size() {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let b = gpu.upload_f32("x", &[0.0; 4]);
    let spec = KernelSpec::new("saxpy_test", SAXPY, "saxpy").with("WG", 64.0);
    let err = gpu
        .dispatch(&spec, &TooShort { n: 4, a: 1.0 }, &[&b, &b], [1, 1, 1])
        .err()
        .expect("a host struct of 8 bytes for a 16-byte uniform block");
    let msg = format!("{err:#}");
    assert!(
        msg.contains("saxpy_test::saxpy") && msg.contains("8 bytes") && msg.contains("16"),
        "{msg}"
    );
}

uvo::kernel_params! {
    /// SAXPY's block with its two words swapped: the same size and types.
    struct Swapped { a: f32, n: u32, _pad: [u32; 2] }
}

uvo::kernel_params! {
    /// SAXPY's block with `a` declared as an integer.
    struct WrongType { n: u32, a: u32, _pad: [u32; 2] }
}

uvo::kernel_params! {
    /// The head of SAXPY's block, shared as a nested struct.
    struct Head { n: u32, a: f32 }
}

uvo::kernel_params! {
    /// SAXPY's block through a nested struct (its fields matched by their own names).
    struct Nested { head: Head, _pad: [u32; 2] }
}

/// SAXPY with two more fields, both of one type, where the host has padding.
const SAXPY_STRIDED: &str = r#"
struct Params { n: u32, a: f32, stride: u32, offset: u32 }
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> y: array<f32>;
override WG: u32 = 64u;
@compute @workgroup_size(WG)
fn saxpy(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i < params.n) { y[i * params.stride + params.offset] += params.a * x[i]; }
}
"#;

uvo::kernel_params! {
    /// SAXPY_STRIDED's block with `stride` and `offset` swapped.
    struct StridedSwapped { n: u32, a: f32, offset: u32, stride: u32 }
}

fn refusal(
    shader: &'static str,
    source: &'static str,
    params: &impl uvo::gpu::KernelParams,
) -> String {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let b = gpu.upload_f32("x", &[0.0; 4]);
    let spec = KernelSpec::new(shader, source, "saxpy").with("WG", 64.0);
    match gpu.dispatch(&spec, params, &[&b, &b], [1, 1, 1]) {
        Ok(_) => String::new(),
        Err(e) => format!("{e:#}"),
    }
}

#[test]
fn parameters_are_checked_by_name_type_and_offset_not_size_alone() {
    let msg = refusal(
        "saxpy_test",
        SAXPY,
        &Swapped {
            a: 2.0,
            n: 4,
            _pad: [0; 2],
        },
    );
    assert!(
        msg.contains("saxpy_test::saxpy")
            && msg.contains("Swapped")
            && msg.contains("byte 0: the host's `a` is the shader's `n`"),
        "{msg}"
    );
    let msg = refusal(
        "saxpy_test",
        SAXPY,
        &WrongType {
            n: 4,
            a: 2,
            _pad: [0; 2],
        },
    );
    assert!(
        msg.contains("`a` at byte 4: u32 on the host, f32 in the shader"),
        "{msg}"
    );
    let msg = refusal(
        "saxpy_strided",
        SAXPY_STRIDED,
        &StridedSwapped {
            n: 4,
            a: 2.0,
            offset: 0,
            stride: 1,
        },
    );
    assert!(
        msg.contains("byte 8: the host's `offset` is the shader's `stride`")
            && msg.contains("byte 12: the host's `stride` is the shader's `offset`"),
        "{msg}"
    );
    let msg = refusal(
        "saxpy_strided",
        SAXPY_STRIDED,
        &SaxpyParams {
            n: 4,
            a: 2.0,
            _pad: [0; 2],
        },
    );
    assert!(
        msg.contains("the shader's `stride` (byte 8) is the host's padding `_pad`")
            && msg.contains("the shader's `offset` (byte 12) is the host's padding `_pad`"),
        "{msg}"
    );
}

#[test]
fn a_nested_parameter_struct_mirrors_a_flat_shader_block() {
    let gpu = Gpu::shared().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let x = gpu.upload_f32("x", &[1.0, 2.0, 3.0]);
    let y = gpu.upload_f32("y", &[0.5, 0.5, 0.5]);
    let spec = KernelSpec::new("saxpy_test", SAXPY, "saxpy").with("WG", 64.0);
    let params = Nested {
        head: Head { n: 3, a: -2.0 },
        _pad: [0; 2],
    };
    let d = gpu.dispatch(&spec, &params, &[&x, &y], [1, 1, 1]).unwrap();
    gpu.run(&[d]).unwrap();
    assert_eq!(gpu.read_f32(&y, 3).unwrap(), vec![-1.5, -3.5, -5.5]);
}
