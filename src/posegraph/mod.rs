//! SE(3) pose graphs: g2o files, the graph with its checks, and a
//! Levenberg-Marquardt solver on a sparse Cholesky factorisation (faer).
//! Conventions: `[rho; phi]` tangents, left perturbations (`shared/spec/uvo-math.md`);
//! how g2o's numbers map onto them: [`information`].

pub mod alignment;
pub mod connectivity;
pub mod g2o;
pub mod graph;
pub mod information;
pub mod loop_detect;
pub mod loop_detect_descriptor;
pub mod loop_detect_score;
pub mod normal_equations;
pub mod residual;
pub mod robust;
pub mod solver;
pub mod synthetic;

pub use graph::{Edge, PoseGraph};
pub use information::InfoConvention;
pub use robust::{RobustKernel, RobustKind};
pub use solver::{optimize, SolveReport, SolverOptions};
