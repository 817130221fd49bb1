//! The `ros2msg` schemas of the published messages: the top-level .msg
//! definition first, then every type it uses, each after a line of 80 `=`
//! and a line `MSG: package/msg/Type` (rosbag2's
//! `docs/message_definition_encoding.md`; mcap-ros2-support and Foxglove
//! read the same). Comments of the ROS 2 interface files are left out; the
//! fields, their order and the defaults are theirs.

const TIME: (&str, &str) = ("builtin_interfaces/msg/Time", "int32 sec\nuint32 nanosec\n");
const HEADER: (&str, &str) = (
    "std_msgs/msg/Header",
    "builtin_interfaces/Time stamp\nstring frame_id\n",
);
const POINT: (&str, &str) = (
    "geometry_msgs/msg/Point",
    "float64 x\nfloat64 y\nfloat64 z\n",
);
const VECTOR3: (&str, &str) = (
    "geometry_msgs/msg/Vector3",
    "float64 x\nfloat64 y\nfloat64 z\n",
);
const QUATERNION: (&str, &str) = (
    "geometry_msgs/msg/Quaternion",
    "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
);
const POSE: (&str, &str) = (
    "geometry_msgs/msg/Pose",
    "Point position\nQuaternion orientation\n",
);
const POSE_WITH_COVARIANCE: (&str, &str) = (
    "geometry_msgs/msg/PoseWithCovariance",
    "Pose pose\nfloat64[36] covariance\n",
);
const TWIST: (&str, &str) = (
    "geometry_msgs/msg/Twist",
    "Vector3 linear\nVector3 angular\n",
);
const TWIST_WITH_COVARIANCE: (&str, &str) = (
    "geometry_msgs/msg/TwistWithCovariance",
    "Twist twist\nfloat64[36] covariance\n",
);
const TRANSFORM: (&str, &str) = (
    "geometry_msgs/msg/Transform",
    "Vector3 translation\nQuaternion rotation\n",
);
const TRANSFORM_STAMPED: (&str, &str) = (
    "geometry_msgs/msg/TransformStamped",
    "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
);

/// The line before every dependency's name.
pub const SEPARATOR: &str =
    "================================================================================";

/// A schema: its name (`package/msg/Type`) and the concatenated text.
pub struct Schema {
    pub name: &'static str,
    pub text: String,
}

fn concatenated(top: (&'static str, &str), dependencies: &[(&str, &str)]) -> Schema {
    let mut text = top.1.to_string();
    for (name, body) in dependencies {
        text.push_str(&format!("{SEPARATOR}\nMSG: {name}\n{body}"));
    }
    Schema { name: top.0, text }
}

pub fn odometry() -> Schema {
    concatenated(
        (
            "nav_msgs/msg/Odometry",
            "std_msgs/Header header\nstring child_frame_id\n\
             geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
        ),
        &[
            HEADER,
            TIME,
            POSE_WITH_COVARIANCE,
            POSE,
            POINT,
            QUATERNION,
            TWIST_WITH_COVARIANCE,
            TWIST,
            VECTOR3,
        ],
    )
}

pub fn pose_with_covariance_stamped() -> Schema {
    concatenated(
        (
            "geometry_msgs/msg/PoseWithCovarianceStamped",
            "std_msgs/Header header\nPoseWithCovariance pose\n",
        ),
        &[HEADER, TIME, POSE_WITH_COVARIANCE, POSE, POINT, QUATERNION],
    )
}

pub fn tf_message() -> Schema {
    concatenated(
        (
            "tf2_msgs/msg/TFMessage",
            "geometry_msgs/TransformStamped[] transforms\n",
        ),
        &[
            TRANSFORM_STAMPED,
            HEADER,
            TIME,
            TRANSFORM,
            VECTOR3,
            QUATERNION,
        ],
    )
}
