//! The f32 SE(3) helpers shared by the loss kernels, on the GPU, against the
//! f64 `src/lie`: exp/log round trips with angles near 0 and near pi, and the
//! streaming pose + 4th-order covariance update with full covariances whose
//! cross blocks are not symmetric.

use nalgebra::{Matrix4, Matrix6, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use uvo::gpu::Gpu;
use uvo::lie::compound::{compound, Order};
use uvo::lie::{se3, so3, Pose};
use uvo::ops::se3 as gpu_se3;

#[test]
fn se3_shaders_validate_with_naga() {
    for (name, src) in [
        ("se3_accumulate", gpu_se3::ACCUMULATE_SHADER),
        ("se3_exp_log", gpu_se3::EXP_LOG_SHADER),
    ] {
        let module = naga::front::wgsl::parse_str(src)
            .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::all(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
    }
}

fn pose_of(v: &[f32]) -> Pose {
    Pose::from_matrix(&Matrix4::from_row_slice(
        &v.iter().map(|&x| x as f64).collect::<Vec<_>>(),
    ))
}

#[test]
fn gpu_exp_log_match_f64_near_zero_and_pi() {
    let gpu = Gpu::shared().expect("a GPU adapter");
    let mut rng = ChaCha8Rng::seed_from_u64(70);
    let pi = std::f64::consts::PI;
    let angles = [
        0.0,
        1e-7,
        1e-5,
        1e-4,
        1e-3,
        0.1,
        0.999,
        1.001,
        2.0,
        pi - 0.3,
        pi - 0.26,
        pi - 0.24,
        pi - 0.1,
        pi - 1e-2,
        pi - 1e-3,
    ];
    let mut xis = Vec::new();
    for &t in &angles {
        for _ in 0..7 {
            let axis = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)).normalize();
            let rho = Vector3::from_fn(|_, _| rng.random_range(-2.0..2.0));
            xis.push(se3::join(&rho, &(axis * t)));
        }
    }
    let n = xis.len();
    let flat: Vec<f32> = xis
        .iter()
        .flat_map(|x| x.iter().map(|&v| v as f32).collect::<Vec<_>>())
        .collect();
    let tangents = gpu.upload_f32("xi", &flat);
    let poses = gpu.storage_buffer("poses", (n * 16 * 4) as u64);
    let logs = gpu.storage_buffer("logs", (n * 6 * 4) as u64);
    gpu.run(&[gpu_se3::exp_log(&gpu, n, &tangents, &poses, &logs).unwrap()])
        .unwrap();
    let p = gpu.read_f32(&poses, n * 16).unwrap();
    let l = gpu.read_f32(&logs, n * 6).unwrap();
    let (mut worst_exp, mut worst_log) = (0.0f64, 0.0f64);
    for (i, xi32) in flat.chunks(6).enumerate() {
        let xi = Vector6::from_iterator(xi32.iter().map(|&v| v as f64));
        let want = se3::exp(&xi);
        let got = pose_of(&p[i * 16..][..16]);
        let e = (got.r - want.r)
            .abs()
            .max()
            .max((got.t - want.t).abs().max());
        worst_exp = worst_exp.max(e);
        assert!(e < 2e-6 * (1.0 + xi.norm()), "exp of {xi}: error {e:.3e}");
        let back = Vector6::from_iterator(l[i * 6..][..6].iter().map(|&v| v as f64));
        let t = so3::angle(&want.r);
        let e = if t < pi - 0.05 {
            (back - xi).abs().max() / (1.0 + xi.norm())
        } else {
            // Near pi compare rotations (the two axis signs meet at pi) and
            // the translation the log implies.
            let again = se3::exp(&back);
            (again.r - want.r)
                .abs()
                .max()
                .max((again.t - want.t).abs().max() / (1.0 + xi.norm()))
        };
        worst_log = worst_log.max(e);
        assert!(e < 5e-5, "log(exp {xi}) = {back}: error {e:.3e}");
    }
    println!("f32 exp max error {worst_exp:.2e}, log max relative error {worst_log:.2e} over {n} tangents");
}

fn random_spd(rng: &mut ChaCha8Rng, scale: f64) -> Matrix6<f64> {
    let m = Matrix6::from_fn(|_, _| rng.random_range(-1.0..1.0));
    (m * m.transpose() + Matrix6::identity() * 0.1) * scale
}

#[test]
fn gpu_accumulate_matches_f64_compounding() {
    let gpu = Gpu::shared().expect("a GPU adapter");
    let mut rng = ChaCha8Rng::seed_from_u64(71);
    let n = 37;
    let (mut poses, mut covs, mut outs) = (Vec::new(), Vec::new(), Vec::new());
    let mut want = Vec::new();
    for _ in 0..n {
        let p = se3::exp(&Vector6::from_fn(|_, _| rng.random_range(-1.0..1.0)));
        // A compounded covariance: its cross block is not symmetric.
        let s = compound(
            &random_spd(&mut rng, 0.01),
            &random_spd(&mut rng, 0.01),
            &se3::exp(&Vector6::from_fn(|_, _| rng.random_range(-1.0..1.0))),
            Order::Fourth,
        );
        let xi =
            Vector6::from_fn(|i, _| rng.random_range(-0.5..0.5) * if i < 3 { 2.0 } else { 1.0 });
        let sv = Vector6::from_fn(|_, _| rng.random_range(-6.0..-2.0));
        let p32: Vec<f32> = p
            .to_matrix()
            .transpose()
            .iter()
            .map(|&v| v as f32)
            .collect();
        let s32: Vec<f32> = s.transpose().iter().map(|&v| v as f32).collect();
        let o32: Vec<f32> = xi.iter().chain(sv.iter()).map(|&v| v as f32).collect();
        // The reference sees the f32-rounded inputs.
        let p64 = pose_of(&p32);
        let s64 = Matrix6::from_row_slice(&s32.iter().map(|&v| v as f64).collect::<Vec<_>>());
        let xi64 = Vector6::from_iterator(o32[..6].iter().map(|&v| v as f64));
        let sv64 = Vector6::from_iterator(o32[6..].iter().map(|&v| v as f64));
        want.push((
            p64 * se3::exp(&xi64),
            compound(
                &s64,
                &Matrix6::from_diagonal(&sv64.map(f64::exp)),
                &p64,
                Order::Fourth,
            ),
        ));
        poses.extend(p32);
        covs.extend(s32);
        outs.extend(o32);
    }
    let (bp, bs, bo) = (
        gpu.upload_f32("p", &poses),
        gpu.upload_f32("s", &covs),
        gpu.upload_f32("o", &outs),
    );
    let (po, so) = (
        gpu.storage_buffer("po", (n * 64) as u64),
        gpu.storage_buffer("so", (n * 144) as u64),
    );
    gpu.run(&[gpu_se3::accumulate(&gpu, n, &bp, &bs, &bo, &po, &so).unwrap()])
        .unwrap();
    let gp = gpu.read_f32(&po, n * 16).unwrap();
    let gs = gpu.read_f32(&so, n * 36).unwrap();
    let mut worst = 0.0f64;
    for (i, (wp, ws)) in want.iter().enumerate() {
        let p = pose_of(&gp[i * 16..][..16]);
        assert!(
            (p.r - wp.r).abs().max() < 1e-5 && (p.t - wp.t).abs().max() < 1e-5,
            "pose {i}"
        );
        let s = Matrix6::from_row_slice(
            &gs[i * 36..][..36]
                .iter()
                .map(|&v| v as f64)
                .collect::<Vec<_>>(),
        );
        let e = (s - ws).norm() / ws.norm();
        worst = worst.max(e);
        assert!(e < 1e-5, "covariance {i}: relative error {e:.3e}");
    }
    println!("f32 accumulate: max relative covariance error {worst:.2e} over {n} problems");
}
