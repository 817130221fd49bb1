//! On a robot: poses and covariances in ROS's conventions and in the files
//! robots' tools read.
//!
//! One idea per file: the REP-103 frames and the covariance conversion
//! (`ros_frame`), TUM and ov_eval files (`tum`), CDR (`cdr`), the ROS 2
//! messages (`messages`) and their schemas (`schemas`), the MCAP bag
//! (`bag`).

pub mod bag;
pub mod cdr;
pub mod messages;
pub mod ros_frame;
pub mod schemas;
pub mod tum;
