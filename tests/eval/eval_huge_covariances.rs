//! Covariances of absurd size (an untrained model's, ~1e20 and beyond) must
//! not break the figures: plotters overflows its pixel arithmetic on such
//! ellipses, so they are left out, and every figure is still drawn.

use crate::eval_common;
use eval_common::{diag_cov, noisy_trajectory, SIGMA};
use nalgebra::Matrix6;
use uvo::eval::ate::Alignment;
use uvo::eval::evaluate::evaluate;
use uvo::eval::inputs::SequenceInput;
use uvo::eval::plots::{render_all, MAX_ELLIPSE_EXTENT};

fn input(step_cov: Matrix6<f64>, global_cov: Option<Vec<Matrix6<f64>>>) -> SequenceInput {
    let n = noisy_trajectory(300, &SIGMA, 11);
    SequenceInput {
        name: "09".into(),
        gt_path: "gt.txt".into(),
        est_path: "est.txt".into(),
        gt: n.gt,
        est: n.est,
        step_cov: Some(vec![step_cov; 300]),
        global_cov,
        lag_correlation: Vec::new(),
    }
}

fn assert_figures_drawn(e: &uvo::eval::evaluate::Evaluation) {
    let figs = render_all(&e.figures, &e.details, 20, false).unwrap();
    let stems: Vec<&str> = figs.iter().map(|f| f.stem.as_str()).collect();
    assert_eq!(
        stems,
        [
            "trajectory_09",
            "segment_errors",
            "calibration_curve",
            "coverage_09",
            "weighting_09"
        ]
    );
    for f in &figs {
        let img = image::load_from_memory(&f.png).unwrap().to_rgb8();
        let inked = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
        assert!(inked > 500, "{}: only {inked} pixels drawn", f.stem);
    }
}

#[test]
fn enormous_global_covariances_draw_the_figures_without_their_ellipses() {
    let huge: Vec<Matrix6<f64>> = (0..301)
        .map(|i| Matrix6::identity() * 1e20 * (1.0 + i as f64))
        .collect();
    let e = evaluate(&[input(diag_cov(&SIGMA), Some(huge))], Alignment::Se3, None).unwrap();
    assert_figures_drawn(&e);
}

#[test]
fn enormous_step_covariances_propagate_to_finite_figures() {
    // Propagated over 300 steps the global covariances reach ~1e40 and the
    // windows of the weighting analysis overflow nothing either.
    let e = evaluate(
        &[input(Matrix6::identity() * 1e38, None)],
        Alignment::Se3,
        None,
    )
    .unwrap();
    assert_figures_drawn(&e);
    let w = e.figures.sequences[0].weighting.as_ref().unwrap();
    // Windows whose compounded covariance overflowed are left out, and a
    // window length with none left has no figure (NaN, null in JSON).
    assert_eq!(
        (w[0].translation, w[0].rotation, w[0].windows),
        (1.0, 1.0, 300)
    );
    assert!(
        w.iter().any(|p| p.windows < 300 - p.steps + 1),
        "some windows overflow: {w:?}"
    );
    for p in w {
        let finite = p.translation.is_finite() && p.rotation.is_finite();
        assert_eq!(finite, p.windows > 0, "{p:?}");
    }
}

#[test]
fn only_the_absurd_ellipses_are_left_out() {
    let n = 301;
    let small = diag_cov(&SIGMA) * 1e-2;
    // Every other frame absurd, the rest small.
    let mixed: Vec<Matrix6<f64>> = (0..n)
        .map(|i| {
            if i % 2 == 0 {
                Matrix6::identity() * 1e30
            } else {
                small
            }
        })
        .collect();
    let e = evaluate(
        &[input(diag_cov(&SIGMA), Some(mixed))],
        Alignment::Se3,
        None,
    )
    .unwrap();
    let d = &e.details[0];
    let ellipses = uvo::eval::plots::trajectory_ellipses(d, 1);
    assert_eq!(
        ellipses.drawn.len(),
        (n - 1) / 2,
        "one ellipse per small covariance"
    );
    assert_eq!(
        ellipses.left_out,
        (n - 1) / 2,
        "one left out per absurd covariance"
    );
    // The ones drawn are the small ones: within the plot's scale.
    for e in &ellipses.drawn {
        assert!(e
            .iter()
            .all(|p| p.0.abs() < MAX_ELLIPSE_EXTENT * 1e4 && p.1.abs() < MAX_ELLIPSE_EXTENT * 1e4));
    }
    let figs = render_all(&e.figures, &e.details, 1, false).unwrap();
    assert!(
        figs[0].title.contains("150 ellipses left out"),
        "{}",
        figs[0].title
    );
}
