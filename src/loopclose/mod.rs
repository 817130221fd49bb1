//! Loop closure with the network's own uncertainty (the paper's last
//! experiment, `uvo loopclose`): odometry from inference, loop candidates from
//! SeqSLAM on the images, each candidate verified by the network run on the
//! image pair and gated by its covariance against the odometry, then an SE(3)
//! pose graph solved twice (fixed and network covariances) and scored in the
//! form of the paper's Table III. An application layer above `infer`, `eval`
//! and `posegraph`.

pub mod chi_square;
pub mod edges;
pub mod gate;
pub mod loop_file;
pub mod options;
pub mod report;
pub mod revisits;
pub mod run;
pub mod table;

pub use options::{CovarianceMode, LoopCloseOptions};
pub use revisits::DetectorScore;
pub use run::{run, LoopCloseOutcome};
pub use table::TableRow;
