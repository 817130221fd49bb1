//! On a robot: a camera's frames in, ROS-ready poses and covariances out,
//! in the files robots' tools read (`uvo odometry`).
//!
//! One idea per file: the REP-103 frames and the covariance conversion
//! (`ros_frame`), TUM and ov_eval files (`tum`), CDR (`cdr`), the ROS 2
//! messages (`messages`) and their schemas (`schemas`), the MCAP bag
//! (`bag`), the network's field of view and the crop (`field_of_view`),
//! intrinsics (`intrinsics_source`, `camera_info`), frames
//! (`frame_folder`), times (`timestamps`), the extrinsic (`extrinsic`),
//! latency figures (`latency`), the output folder (`outputs`) and the run
//! (`run`). The derivations: docs/ROBOT.md.

pub mod bag;
pub mod camera_info;
pub mod cdr;
pub mod extrinsic;
pub mod field_of_view;
pub mod frame_folder;
pub mod intrinsics_source;
pub mod latency;
pub mod messages;
pub mod outputs;
pub mod ros_frame;
pub mod run;
pub mod schemas;
pub mod timestamps;
pub mod tum;
