use anyhow::{bail, Result};
use std::path::PathBuf;
use std::time::Instant;
use uvo::files::Staged;
use uvo::lie::pose_file;
use uvo::posegraph::{
    alignment, g2o, optimize, InfoConvention, PoseGraph, RobustKernel, RobustKind, SolverOptions,
};

#[derive(clap::Args)]
pub struct PosegraphArgs {
    /// The pose graph (g2o VERTEX_SE3:QUAT / EDGE_SE3:QUAT / FIX).
    #[arg(long = "in")]
    pub input: PathBuf,
    /// Write the solved graph as g2o (edges and FIX as read).
    #[arg(long)]
    pub out_g2o: Option<PathBuf>,
    /// Write the solved poses, KITTI format, in vertex order of the file.
    #[arg(long)]
    pub out_poses: Option<PathBuf>,
    /// Most Levenberg-Marquardt iterations (linearisations).
    #[arg(long, default_value_t = 100)]
    pub iters: usize,
    /// Robust kernel on each edge's Mahalanobis norm.
    #[arg(long, value_enum, default_value_t = RobustKind::None)]
    pub robust: RobustKind,
    /// Width of the robust kernel, in Mahalanobis units.
    #[arg(long, default_value_t = uvo::posegraph::robust::DEFAULT_WIDTH)]
    pub robust_width: f64,
    /// How the information of a g2o edge maps onto [rho; phi] (see README).
    #[arg(long, value_enum, default_value_t = InfoConvention::G2o)]
    pub info_convention: InfoConvention,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    #[arg(long, default_value_t = SolverOptions::default().relative_tolerance)]
    pub rel_tol: f64,
    /// Ground-truth poses (KITTI format, vertex order): print the rigid-aligned ATE.
    #[arg(long)]
    pub gt: Option<PathBuf>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(serde::Serialize)]
struct Summary {
    input: String,
    vertices: usize,
    fixed: usize,
    edges: usize,
    read_seconds: f64,
    #[serde(flatten)]
    solve: uvo::posegraph::SolveReport,
    initial_ate: Option<f64>,
    final_ate: Option<f64>,
}

pub fn run(args: PosegraphArgs) -> Result<()> {
    if !(args.robust_width > 0.0 && args.robust_width.is_finite()) {
        bail!(
            "--robust-width must be a positive number, got {}",
            args.robust_width
        );
    }
    if !(args.rel_tol >= 0.0 && args.rel_tol.is_finite()) {
        bail!(
            "--rel-tol must be a non-negative number, got {}",
            args.rel_tol
        );
    }
    let mut outputs = Vec::new();
    if let Some(p) = &args.out_g2o {
        outputs.push(super::outputs::file("--out-g2o", p));
    }
    if let Some(p) = &args.out_poses {
        outputs.push(super::outputs::file("--out-poses", p));
    }
    let mut inputs = vec![("--in", args.input.as_path())];
    inputs.extend(args.gt.iter().map(|p| ("--gt", p.as_path())));
    let _claim = super::outputs::claim(&outputs, &inputs)?;
    let read_start = Instant::now();
    let file = g2o::read_g2o(&args.input)?;
    let mut graph = PoseGraph::from_g2o(&file, &args.input, args.info_convention)?;
    let read_seconds = read_start.elapsed().as_secs_f64();
    let truth = match &args.gt {
        Some(p) => {
            let t = pose_file::read_poses(p)?;
            if t.len() != graph.poses.len() {
                bail!(
                    "{}: {} poses, but the graph has {} vertices",
                    p.display(),
                    t.len(),
                    graph.poses.len()
                );
            }
            Some(t)
        }
        None => None,
    };
    let initial_ate = truth
        .as_ref()
        .map(|t| alignment::aligned_ate(&graph.poses, t))
        .transpose()?;
    let options = SolverOptions {
        max_iterations: args.iters,
        relative_tolerance: args.rel_tol,
        robust: RobustKernel::new(args.robust, args.robust_width),
        ..SolverOptions::default()
    };
    let report = optimize(&mut graph, &options)?;
    let final_ate = truth
        .as_ref()
        .map(|t| alignment::aligned_ate(&graph.poses, t))
        .transpose()?;
    // A diverged solve writes nothing: its poses are no answer, and an earlier output stays as it was.
    if !report.diverged {
        // Both written in full before either replaces its file: a full
        // disk leaves both as they were.
        let mut staged = Vec::new();
        if let Some(p) = &args.out_g2o {
            staged.push(Staged::write(
                p,
                g2o::format_g2o(&graph.to_g2o(&file)).as_bytes(),
            )?);
        }
        if let Some(p) = &args.out_poses {
            staged.push(Staged::write(
                p,
                pose_file::format_poses(&graph.poses).as_bytes(),
            )?);
        }
        for s in staged {
            s.commit()?;
        }
    }
    let diverged = report.diverged.then(|| {
        format!(
            "{}: the solve diverged (final cost {:e}; {}); no poses written",
            args.input.display(),
            report.final_cost,
            report.stop_reason
        )
    });
    let summary = Summary {
        input: args.input.display().to_string(),
        vertices: graph.poses.len(),
        fixed: graph.fixed.iter().filter(|f| **f).count(),
        edges: graph.edges.len(),
        read_seconds,
        solve: report,
        initial_ate,
        final_ate,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_summary(&summary);
    }
    match diverged {
        Some(message) => Err(super::exit::ExitError::diverged(message)),
        None => Ok(()),
    }
}

fn print_summary(summary: &Summary) {
    let s = summary;
    println!(
        "graph:         {} ({} vertices, {} fixed, {} edges)",
        s.input, s.vertices, s.fixed, s.edges
    );
    println!("initial cost:  {:.10e}", s.solve.initial_cost);
    println!("final cost:    {:.10e}", s.solve.final_cost);
    println!(
        "iterations:    {} ({} rejected steps); {}",
        s.solve.iterations, s.solve.rejected_steps, s.solve.stop_reason
    );
    println!(
        "time:          {:.3} s solve, {:.3} s read",
        s.solve.time.as_secs_f64(),
        s.read_seconds
    );
    if let (Some(a), Some(b)) = (s.initial_ate, s.final_ate) {
        println!("ATE (aligned): {:.6} initial, {:.6} final", a, b);
    }
}
