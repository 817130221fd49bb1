//! The figures of `uvo eval --plots`, each rendered to PNG and SVG in memory
//! (written later, atomically, with everything else):
//! bird's-eye trajectories with covariance ellipses, error against segment
//! length, coverage curves, and the weighting analysis.

use super::calibration::AXIS_NAMES;
use super::evaluate::{EvalFigures, SequenceDetail};
use super::font::FAMILY;
use super::line_chart::{LineChart, Series};
use super::position_covariance::{position_covariance, xz_block};
use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

/// Chi-square quantile with 2 degrees of freedom at 95 %: the ellipses hold
/// 95 % of the position's probability in the x-z plane.
const CHI2_2DOF_95: f64 = 5.991_464_547_107_979;

/// An ellipse with a semi-axis longer than this many times the side of the
/// trajectory plot says nothing a reader can see, and far larger ones
/// overflow plotters' pixel arithmetic (a panic): such ellipses, and those
/// that are not finite, are left out and counted.
pub const MAX_ELLIPSE_EXTENT: f64 = 10.0;

/// One figure file pair.
pub struct RenderedFigure {
    /// File stem inside the plots folder (`trajectory_00`).
    pub stem: String,
    /// One line for the report.
    pub title: String,
    pub png: Vec<u8>,
    pub svg: String,
}

/// A figure that can draw itself on any plotters backend.
pub trait Figure {
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, text: bool) -> Result<()>;
}

pub fn plot_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("plot: {e:?}")
}

/// The PNG bytes and the SVG text of a figure.
pub fn render(fig: &impl Figure, text: bool) -> Result<(Vec<u8>, String)> {
    let (w, h) = fig.size();
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        fig.draw(&root, text)?;
        root.present().map_err(plot_err)?;
    }
    let mut png = Vec::new();
    {
        use image::ImageEncoder;
        image::codecs::png::PngEncoder::new(&mut png)
            .write_image(&rgb, w, h, image::ExtendedColorType::Rgb8)
            .map_err(|e| anyhow!("png encoding: {e}"))?;
    }
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        fig.draw(&root, text)?;
        root.present().map_err(plot_err)?;
    }
    Ok((png, svg))
}

/// A tick label with two significant digits (log axes otherwise print
/// binary round-off such as `0.7000000001`).
pub fn significant(v: f64) -> String {
    if v <= 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let decimals = (1 - v.log10().floor() as i32).max(0) as usize;
    format!("{v:.decimals$}")
}

pub fn palette(i: usize) -> RGBColor {
    const COLORS: [RGBColor; 10] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(23, 190, 207),
        RGBColor(140, 86, 75),
        RGBColor(127, 127, 127),
        RGBColor(227, 119, 194),
        RGBColor(188, 189, 34),
    ];
    COLORS[i % COLORS.len()]
}

/// The legend of a chart: a framed box on a translucent white ground.
pub fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    font_size: u32,
    position: SeriesLabelPosition,
) -> Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FAMILY, font_size))
        .position(position)
        .draw()
        .map_err(plot_err)?;
    Ok(())
}

/// Chart area with or without caption and label areas.
pub fn chart_builder<'a, 'b, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    text: bool,
) -> ChartBuilder<'a, 'b, DB> {
    let mut b = ChartBuilder::on(area);
    b.margin(if text { 12 } else { 20 });
    if text {
        b.caption(caption, (FAMILY, 22))
            .x_label_area_size(42)
            .y_label_area_size(62);
    }
    b
}

// ---------------------------------------------------------------- trajectory

struct TrajectoryFigure {
    name: String,
    gt: Vec<(f64, f64)>,
    est: Vec<(f64, f64)>,
    ellipses: TrajectoryEllipses,
}

/// The 95 % position ellipses of a trajectory figure.
pub struct TrajectoryEllipses {
    /// Closed polygons in the plot's (x, z) coordinates.
    pub drawn: Vec<Vec<(f64, f64)>>,
    /// Ellipses not drawn: not finite, or larger than `MAX_ELLIPSE_EXTENT`.
    pub left_out: usize,
}

/// Centre and half side of the square (x, z) range around the points.
fn square_range<'a>(pts: impl Iterator<Item = &'a (f64, f64)>) -> (f64, f64, f64) {
    let (mut x0, mut x1, mut z0, mut z1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, z) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        z0 = z0.min(z);
        z1 = z1.max(z);
    }
    let half = 0.5 * ((x1 - x0).max(z1 - z0).max(1.0)) * 1.08;
    (0.5 * (x0 + x1), 0.5 * (z0 + z1), half)
}

/// The 95 % ellipse of a 2x2 covariance around `c`, as a closed polygon, or
/// `None` when a semi-axis is not finite or longer than `max_semi_axis`.
fn ellipse(
    c: (f64, f64),
    cov: &nalgebra::Matrix2<f64>,
    max_semi_axis: f64,
) -> Option<Vec<(f64, f64)>> {
    if !cov.iter().all(|v| v.is_finite()) {
        return None;
    }
    let eig = nalgebra::SymmetricEigen::new(*cov);
    let a = eig.eigenvalues[0].max(0.0).sqrt() * CHI2_2DOF_95.sqrt();
    let b = eig.eigenvalues[1].max(0.0).sqrt() * CHI2_2DOF_95.sqrt();
    let (e1, e2) = (eig.eigenvectors.column(0), eig.eigenvectors.column(1));
    let fits = |v: f64| v.is_finite() && v <= max_semi_axis;
    if !(fits(a) && fits(b) && e1.iter().chain(e2.iter()).all(|v| v.is_finite())) {
        return None;
    }
    Some(
        (0..=48)
            .map(|k| {
                let th = k as f64 / 48.0 * std::f64::consts::TAU;
                let (s, co) = th.sin_cos();
                (
                    c.0 + a * co * e1[0] + b * s * e2[0],
                    c.1 + a * co * e1[1] + b * s * e2[1],
                )
            })
            .collect(),
    )
}

/// The ellipses of every `ellipse_every`-th frame of `d` (none without
/// global covariances), in the aligned frame of the plot.
pub fn trajectory_ellipses(d: &SequenceDetail, ellipse_every: usize) -> TrajectoryEllipses {
    let xz = |p: &crate::lie::Pose| (p.t.x, p.t.z);
    let mut out = TrajectoryEllipses {
        drawn: Vec::new(),
        left_out: 0,
    };
    let Some((covs, _)) = &d.global_cov else {
        return out;
    };
    let points: Vec<_> = d.gt.iter().chain(&d.est_aligned).map(xz).collect();
    let (_, _, half) = square_range(points.iter());
    let max_semi_axis = MAX_ELLIPSE_EXTENT * 2.0 * half;
    let s = &d.alignment;
    let every = ellipse_every.max(1);
    for i in (every..d.est_aligned.len().min(covs.len())).step_by(every) {
        // The covariance belongs to the unaligned estimate: carry its
        // position block through the similarity (s R . R^T s).
        let original_t = s.r.transpose() * (d.est_aligned[i].t - s.t) / s.scale;
        let original = crate::lie::Pose {
            r: s.r.transpose() * d.est_aligned[i].r,
            t: original_t,
        };
        let c = position_covariance(&original, &covs[i]);
        let c_aligned = s.r * c * s.r.transpose() * (s.scale * s.scale);
        match ellipse(xz(&d.est_aligned[i]), &xz_block(&c_aligned), max_semi_axis) {
            Some(e) => out.drawn.push(e),
            None => out.left_out += 1,
        }
    }
    out
}

impl TrajectoryFigure {
    fn new(d: &SequenceDetail, ellipse_every: usize) -> Self {
        let xz = |p: &crate::lie::Pose| (p.t.x, p.t.z);
        Self {
            name: d.name.clone(),
            gt: d.gt.iter().map(xz).collect(),
            est: d.est_aligned.iter().map(xz).collect(),
            ellipses: trajectory_ellipses(d, ellipse_every),
        }
    }
}

impl Figure for TrajectoryFigure {
    fn size(&self) -> (u32, u32) {
        (900, 900)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, text: bool) -> Result<()> {
        // Equal scales on both axes: a square range around the trajectories.
        let (cx, cz, half) = square_range(self.gt.iter().chain(&self.est));
        let mut chart = chart_builder(
            root,
            &format!("sequence {}: bird's-eye view (x-z)", self.name),
            text,
        )
        .build_cartesian_2d(cx - half..cx + half, cz - half..cz + half)
        .map_err(plot_err)?;
        let mut mesh = chart.configure_mesh();
        if text {
            mesh.x_desc("x (m)")
                .y_desc("z (m)")
                .label_style((FAMILY, 15))
                .x_label_formatter(&|v| format!("{v:.0}"))
                .y_label_formatter(&|v| format!("{v:.0}"));
        } else {
            mesh.x_labels(0).y_labels(0);
        }
        mesh.draw().map_err(plot_err)?;
        let ell_color = palette(1).mix(0.6);
        for (k, e) in self.ellipses.drawn.iter().enumerate() {
            let s = chart
                .draw_series(LineSeries::new(
                    e.iter().copied(),
                    ell_color.stroke_width(1),
                ))
                .map_err(plot_err)?;
            if k == 0 && text {
                s.label("95 % position ellipse")
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], ell_color));
            }
        }
        let gt = chart
            .draw_series(LineSeries::new(
                self.gt.iter().copied(),
                BLACK.stroke_width(2),
            ))
            .map_err(plot_err)?;
        if text {
            gt.label("ground truth").legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2))
            });
        }
        let est_color = palette(0);
        let est = chart
            .draw_series(LineSeries::new(
                self.est.iter().copied(),
                est_color.stroke_width(2),
            ))
            .map_err(plot_err)?;
        if text {
            est.label("estimate").legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], est_color.stroke_width(2))
            });
        }
        if let (Some(&g), Some(&e)) = (self.gt.first(), self.est.first()) {
            chart
                .draw_series([
                    Circle::new(g, 5, BLACK.filled()),
                    Circle::new(e, 3, est_color.filled()),
                ])
                .map_err(plot_err)?;
        }
        if text {
            draw_legend(&mut chart, 15, SeriesLabelPosition::UpperLeft)?;
        }
        Ok(())
    }
}

// ------------------------------------------------------ error vs seg. length

struct SegmentErrorFigure {
    /// (label, t_rel % per length, r deg/100 m per length), lengths with segments only.
    lines: Vec<(String, Vec<(f64, f64)>, Vec<(f64, f64)>)>,
}

impl SegmentErrorFigure {
    fn new(f: &EvalFigures, details: &[SequenceDetail]) -> Self {
        let mut lines: Vec<_> = f
            .sequences
            .iter()
            .map(|s| {
                let l = s.per_length.iter().filter(|l| l.segments > 0);
                (
                    format!("sequence {}", s.name),
                    l.clone()
                        .map(|l| (l.length_m as f64, l.t_rel_pct))
                        .collect(),
                    l.map(|l| (l.length_m as f64, l.r_deg_per_100m)).collect(),
                )
            })
            .collect();
        if f.sequences.len() > 1 {
            let all: Vec<_> = details
                .iter()
                .flat_map(|d| d.segments.iter().copied())
                .collect();
            let per = super::kitti_metric::per_length_errors(&all);
            let l = per.iter().filter(|l| l.segments > 0);
            lines.push((
                "pooled".into(),
                l.clone()
                    .map(|l| (l.length_m as f64, l.t_rel_pct))
                    .collect(),
                l.map(|l| (l.length_m as f64, l.r_deg_per_100m)).collect(),
            ));
        }
        Self { lines }
    }

    fn panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        text: bool,
        rotation: bool,
    ) -> Result<()> {
        let pick = |l: &(String, Vec<(f64, f64)>, Vec<(f64, f64)>)| {
            if rotation {
                l.2.clone()
            } else {
                l.1.clone()
            }
        };
        let y_max = self
            .lines
            .iter()
            .flat_map(&pick)
            .map(|p| p.1)
            .fold(0.0f64, f64::max)
            .max(1e-6)
            * 1.15;
        let (caption, desc) = if rotation {
            ("rotation error vs segment length", "r_rel (deg/100 m)")
        } else {
            ("translation error vs segment length", "t_rel (%)")
        };
        let mut chart = chart_builder(area, caption, text)
            .build_cartesian_2d(50.0..850.0, 0.0..y_max)
            .map_err(plot_err)?;
        let mut mesh = chart.configure_mesh();
        if text {
            mesh.x_desc("segment length (m)")
                .y_desc(desc)
                .label_style((FAMILY, 14))
                .x_labels(9)
                .x_label_formatter(&|v| format!("{v:.0}"));
        } else {
            mesh.x_labels(0).y_labels(0);
        }
        mesh.draw().map_err(plot_err)?;
        for (i, l) in self.lines.iter().enumerate() {
            let color = if l.0 == "pooled" { BLACK } else { palette(i) };
            let pts = pick(l);
            let s = chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
                .map_err(plot_err)?;
            if text {
                s.label(l.0.clone()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
            }
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 4, color.filled())))
                .map_err(plot_err)?;
        }
        if text {
            draw_legend(&mut chart, 14, SeriesLabelPosition::MiddleRight)?;
        }
        Ok(())
    }
}

impl Figure for SegmentErrorFigure {
    fn size(&self) -> (u32, u32) {
        (1300, 520)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, text: bool) -> Result<()> {
        let panels = root.split_evenly((1, 2));
        self.panel(&panels[0], text, false)?;
        self.panel(&panels[1], text, true)
    }
}

// ------------------------------------------------- coverage and weighting

/// Observed against nominal coverage per axis, the fixed interval dashed.
fn coverage_chart(
    name: &str,
    nominal: &[f64],
    predicted: &[Vec<f64>],
    fixed: Option<&Vec<Vec<f64>>>,
) -> LineChart {
    let with_ends = |v: &Vec<f64>| -> Vec<(f64, f64)> {
        std::iter::once((0.0, 0.0))
            .chain(nominal.iter().copied().zip(v.iter().copied()))
            .collect()
    };
    let mut series: Vec<Series> = predicted
        .iter()
        .enumerate()
        .map(|(a, curve)| Series {
            label: format!("{} predicted", AXIS_NAMES[a]),
            points: with_ends(curve),
            color: a,
            dashed: false,
        })
        .collect();
    for (a, curve) in fixed.into_iter().flatten().enumerate() {
        series.push(Series {
            label: if a == 0 {
                "fixed interval (dashed)".into()
            } else {
                String::new()
            },
            points: with_ends(curve),
            color: a,
            dashed: true,
        });
    }
    LineChart {
        title: format!("sequence {name}: coverage of +-k sigma intervals"),
        x_label: "nominal coverage (Gaussian)".into(),
        y_label: "observed coverage".into(),
        log_y: false,
        diagonal: true,
        reference_y: None,
        legend: SeriesLabelPosition::UpperLeft,
        series,
    }
}

/// Observed against expected coverage of the pooled single steps: per axis
/// from the normal CDF, jointly (dashed) from the chi-square-6 CDF of the NEES.
fn consistency_chart(c: &super::consistency::Consistency) -> LineChart {
    let with_ends = |v: &[f64]| -> Vec<(f64, f64)> {
        std::iter::once((0.0, 0.0))
            .chain(c.curve.levels.iter().copied().zip(v.iter().copied()))
            .chain(std::iter::once((1.0, 1.0)))
            .collect()
    };
    let mut series: Vec<Series> = c
        .curve
        .per_axis
        .iter()
        .enumerate()
        .map(|(a, curve)| Series {
            label: format!(
                "{} (area {:.3})",
                AXIS_NAMES[a], c.axes[a].miscalibration_area
            ),
            points: with_ends(curve),
            color: a,
            dashed: false,
        })
        .collect();
    series.push(Series {
        label: format!(
            "joint, NEES chi2(6) (area {:.3})",
            c.curve.joint_miscalibration_area
        ),
        points: with_ends(&c.curve.joint),
        color: 6,
        dashed: true,
    });
    LineChart {
        title: format!("calibration of {} steps, all sequences", c.steps),
        x_label: "expected coverage".into(),
        y_label: "observed coverage".into(),
        log_y: false,
        diagonal: true,
        reference_y: None,
        legend: SeriesLabelPosition::UpperLeft,
        series,
    }
}

/// The normalised precision of the translation and rotation blocks of
/// compounded windows against their length.
fn weighting_chart(
    name: &str,
    translation: Vec<(f64, f64)>,
    rotation: Vec<(f64, f64)>,
) -> LineChart {
    let series = [
        ("translation block", translation),
        ("rotation block", rotation),
    ]
    .into_iter()
    .enumerate()
    .map(|(i, (label, points))| Series {
        label: label.into(),
        points,
        color: i,
        dashed: false,
    })
    .collect();
    LineChart {
        title: format!("sequence {name}: weight of compounded windows"),
        x_label: "compounded steps".into(),
        y_label: "normalised |Sigma^-1|^(1/3)".into(),
        log_y: true,
        diagonal: false,
        reference_y: None,
        legend: SeriesLabelPosition::MiddleRight,
        series,
    }
}

/// The weighting figure shows normalised precisions within
/// `[1 / WEIGHTING_RANGE, WEIGHTING_RANGE]`: beyond it a window has no weight
/// worth seeing (absurd covariances), and plotters' log axis spends minutes
/// on ranges of hundreds of decades.
pub const WEIGHTING_RANGE: f64 = 1e12;

/// The points the weighting figure shows: finite and within
/// `WEIGHTING_RANGE` (windows whose covariance overflowed give NaN).
fn drawable(pts: impl Iterator<Item = (f64, f64)>) -> Vec<(f64, f64)> {
    pts.filter(|p| p.1.is_finite() && p.1 >= 1.0 / WEIGHTING_RANGE && p.1 <= WEIGHTING_RANGE)
        .collect()
}

// ------------------------------------------------------------------- public

/// Every figure of an evaluation. `text == false` draws them without any
/// text (no font available).
pub fn render_all(
    f: &EvalFigures,
    details: &[SequenceDetail],
    ellipse_every: usize,
    text: bool,
) -> Result<Vec<RenderedFigure>> {
    let mut out = Vec::new();
    let mut push = |stem: String,
                    title: String,
                    fig: &dyn Fn(bool) -> Result<(Vec<u8>, String)>|
     -> Result<()> {
        let (png, svg) = fig(text)?;
        out.push(RenderedFigure {
            stem,
            title,
            png,
            svg,
        });
        Ok(())
    };
    for d in details {
        let fig = TrajectoryFigure::new(d, ellipse_every);
        let mut what = if fig.ellipses.drawn.is_empty() {
            String::new()
        } else {
            " with 95 % position ellipses".into()
        };
        if fig.ellipses.left_out > 0 {
            what += &format!(
                " ({} ellipses left out: not finite or a semi-axis over {MAX_ELLIPSE_EXTENT} times the plot's side)",
                fig.ellipses.left_out
            );
        }
        push(
            format!("trajectory_{}", d.name),
            format!("Sequence {}: trajectory (x-z){what}", d.name),
            &|t| render(&fig, t),
        )?;
    }
    let seg = SegmentErrorFigure::new(f, details);
    push(
        "segment_errors".into(),
        "Translation and rotation error vs segment length".into(),
        &|t| render(&seg, t),
    )?;
    if let Some(c) = f.consistency.as_ref().and_then(|w| w.first()) {
        let fig = consistency_chart(c);
        push(
            "calibration_curve".into(),
            "Calibration curve of the step covariances, all sequences".into(),
            &|t| render(&fig, t),
        )?;
    }
    for s in &f.sequences {
        if let Some(c) = &s.calibration {
            let fig = coverage_chart(
                &s.name,
                &c.coverage.nominal,
                &c.coverage.predicted,
                c.coverage.fixed.as_ref(),
            );
            push(
                format!("coverage_{}", s.name),
                format!("Sequence {}: coverage curve per axis", s.name),
                &|t| render(&fig, t),
            )?;
        }
        if let Some(w) = &s.weighting {
            let fig = weighting_chart(
                &s.name,
                drawable(w.iter().map(|p| (p.steps as f64, p.translation))),
                drawable(w.iter().map(|p| (p.steps as f64, p.rotation))),
            );
            push(
                format!("weighting_{}", s.name),
                format!(
                    "Sequence {}: normalised precision of compounded windows",
                    s.name
                ),
                &|t| render(&fig, t),
            )?;
        }
    }
    Ok(out)
}
