//! A line chart of a few labelled series (solid or dashed, linear or log y),
//! drawn with the evaluation's plotting helpers: the coverage and weighting
//! figures of `uvo eval` and `uvo reproduce` and the learning curves.

use crate::eval::font::{ensure_font, FAMILY};
use crate::eval::plots::{
    chart_builder, draw_legend, palette, plot_err, render, significant, Figure,
};
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// Index into the palette.
    pub color: usize,
    pub dashed: bool,
}

pub struct LineChart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub log_y: bool,
    /// Draw the diagonal y = x (a calibrated coverage curve).
    pub diagonal: bool,
    /// A horizontal reference line (a target) and its legend label.
    pub reference_y: Option<(f64, String)>,
    /// Where the legend goes: the corner the data leave free.
    pub legend: SeriesLabelPosition,
    pub series: Vec<Series>,
}

impl LineChart {
    fn finite_points(&self) -> impl Iterator<Item = &(f64, f64)> {
        self.series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(move |p| p.0.is_finite() && p.1.is_finite() && (!self.log_y || p.1 > 0.0))
    }

    fn ranges(&self) -> ((f64, f64), (f64, f64)) {
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for p in self.finite_points() {
            (x0, x1, y0, y1) = (x0.min(p.0), x1.max(p.0), y0.min(p.1), y1.max(p.1));
        }
        if !x0.is_finite() {
            (x0, x1, y0, y1) = (0.0, 1.0, 1.0, 2.0);
        }
        if let Some(&(y, _)) = self
            .reference_y
            .as_ref()
            .filter(|(y, _)| y.is_finite() && (!self.log_y || *y > 0.0))
        {
            (y0, y1) = (y0.min(y), y1.max(y));
        }
        if x1 <= x0 {
            x1 = x0 + 1.0;
        }
        if self.log_y {
            (
                (x0, x1),
                (y0 / 1.25, if y1 > y0 { y1 * 1.25 } else { y0 * 2.0 }),
            )
        } else {
            let pad = if y1 > y0 { 0.05 * (y1 - y0) } else { 1.0 };
            ((x0, x1), (y0 - pad, y1 + pad))
        }
    }

    fn draw_series<'a, DB: DrawingBackend + 'a, Y: Ranged<ValueType = f64>>(
        &self,
        chart: &mut ChartContext<'a, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, Y>>,
        text: bool,
    ) -> Result<()> {
        if self.diagonal {
            let (x, _) = self.ranges();
            let d = chart
                .draw_series(LineSeries::new(
                    [(x.0, x.0), (x.1, x.1)],
                    BLACK.stroke_width(1),
                ))
                .map_err(plot_err)?;
            if text {
                d.label("ideal")
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
            }
        }
        if let Some((y, label)) = &self.reference_y {
            let (x, _) = self.ranges();
            let gray = RGBColor(120, 120, 120);
            let d = chart
                .draw_series(DashedLineSeries::new(
                    [(x.0, *y), (x.1, *y)],
                    10,
                    5,
                    gray.stroke_width(2),
                ))
                .map_err(plot_err)?;
            if text {
                d.label(label.clone()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], gray.stroke_width(2))
                });
            }
        }
        for s in &self.series {
            let color = palette(s.color);
            let style = color.stroke_width(if s.dashed { 1 } else { 2 });
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|p| p.1.is_finite() && (!self.log_y || p.1 > 0.0))
                .collect();
            let drawn = if s.dashed {
                chart
                    .draw_series(DashedLineSeries::new(pts.clone(), 6, 4, style))
                    .map_err(plot_err)?
            } else {
                chart
                    .draw_series(LineSeries::new(pts.clone(), style))
                    .map_err(plot_err)?
            };
            if text && !s.label.is_empty() {
                drawn
                    .label(s.label.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            }
            if pts.len() <= 30 {
                chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))
                    .map_err(plot_err)?;
            }
        }
        if text {
            draw_legend(chart, 13, self.legend.clone())?;
        }
        Ok(())
    }
}

impl Figure for LineChart {
    fn size(&self) -> (u32, u32) {
        (860, 600)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, text: bool) -> Result<()> {
        let ((x0, x1), (y0, y1)) = self.ranges();
        let builder = &mut chart_builder(root, &self.title, text);
        if self.log_y {
            let mut chart = builder
                .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
                .map_err(plot_err)?;
            let mut mesh = chart.configure_mesh();
            if text {
                // Enough labels that a log axis shows values below 1 too.
                mesh.x_desc(&self.x_label)
                    .y_desc(&self.y_label)
                    .label_style((FAMILY, 14))
                    .y_labels(16)
                    .y_label_formatter(&|v| significant(*v));
            } else {
                mesh.x_labels(0).y_labels(0);
            }
            mesh.draw().map_err(plot_err)?;
            self.draw_series(&mut chart, text)
        } else {
            let mut chart = builder
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(plot_err)?;
            let mut mesh = chart.configure_mesh();
            if text {
                mesh.x_desc(&self.x_label)
                    .y_desc(&self.y_label)
                    .label_style((FAMILY, 14));
            } else {
                mesh.x_labels(0).y_labels(0);
            }
            mesh.draw().map_err(plot_err)?;
            self.draw_series(&mut chart, text)
        }
    }
}

/// Writes `dir/stem.png` and `dir/stem.svg`; returns their paths.
pub fn write_chart(chart: &LineChart, dir: &Path, stem: &str) -> Result<(PathBuf, PathBuf)> {
    let text = ensure_font().is_some();
    let (png, svg) = render(chart, text)?;
    std::fs::create_dir_all(dir)?;
    let (p, s) = (
        dir.join(format!("{stem}.png")),
        dir.join(format!("{stem}.svg")),
    );
    crate::files::write_atomic(&p, &png)?;
    crate::files::write_atomic(&s, svg.as_bytes())?;
    Ok((p, s))
}
