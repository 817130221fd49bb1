//! Without a font the figures are still drawn, with no text at all. This test
//! binary never registers a font (plotters keeps fonts per process).

mod eval_common;

use eval_common::{diag_cov, noisy_trajectory, SIGMA};
use uvo::eval::ate::Alignment;
use uvo::eval::evaluate::evaluate;
use uvo::eval::inputs::SequenceInput;
use uvo::eval::plots::render_all;

#[test]
fn figures_render_without_any_text_when_no_font_exists() {
    let n = noisy_trajectory(600, &SIGMA, 3);
    let input = SequenceInput {
        name: "07".into(),
        gt_path: "gt.txt".into(),
        est_path: "est.txt".into(),
        gt: n.gt,
        est: n.est,
        step_cov: Some(vec![diag_cov(&SIGMA); 600]),
        global_cov: None,
        lag_correlation: Vec::new(),
    };
    let e = evaluate(&[input], Alignment::Se3, None).unwrap();
    let figs = render_all(&e.figures, &e.details, 50, false).unwrap();
    let stems: Vec<&str> = figs.iter().map(|f| f.stem.as_str()).collect();
    assert_eq!(
        stems,
        [
            "trajectory_07",
            "segment_errors",
            "calibration_curve",
            "coverage_07",
            "weighting_07"
        ]
    );
    for f in &figs {
        assert!(
            !f.svg.contains("<text"),
            "{}: text drawn without a font",
            f.stem
        );
        assert!(f.svg.contains("polyline"), "{}: no lines", f.stem);
        let img = image::load_from_memory(&f.png).unwrap().to_rgb8();
        let inked = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
        assert!(inked > 2000, "{}: only {inked} pixels drawn", f.stem);
    }
}
