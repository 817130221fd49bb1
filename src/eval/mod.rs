//! Evaluation of odometry against ground truth: the KITTI benchmark metric
//! (devkit-exact), ATE with Umeyama alignment, one-frame RPE, uncertainty
//! calibration, plots and a Markdown report. CPU only, f64.

pub mod ate;
pub mod calibration;
pub mod chi_square;
pub mod consistency;
pub mod constant_covariance;
pub mod correlation;
pub mod covariance_file;
pub mod evaluate;
pub mod figures_json;
pub mod font;
pub mod gaussian;
pub mod inputs;
pub mod kitti_metric;
pub mod line_chart;
pub mod markdown_report;
pub mod plots;
pub mod position_covariance;
pub mod rpe;
pub mod run;
pub mod step_agreement;
pub mod text_table;
pub mod umeyama;
pub mod weighting;
