//! The robot's sensor messages as a third party writes them: CDR payloads
//! of `nav_msgs/Odometry` and `sensor_msgs/Imu` serialised by rosbags
//! 0.11.9 (`fixtures/*.cdr`), read field by field and written back byte
//! for byte.
#![allow(clippy::unwrap_used, clippy::float_cmp)]

use vlp_ros::Message;
use vlp_ros::msg::{Imu, Odometry};

#[test]
fn rosbags_odometry_reads_and_writes_back_the_same_bytes() {
    let bytes = include_bytes!("fixtures/odometry.cdr");
    let o = Odometry::from_cdr(bytes).unwrap();
    assert_eq!((o.header.stamp.sec, o.header.stamp.nanosec), (12, 340_000_000));
    assert_eq!(
        (o.header.frame_id.as_str(), o.child_frame_id.as_str()),
        ("odom", "base_link")
    );
    assert_eq!(o.pose.position, [1.021, -0.31, 0.0]);
    assert_eq!(o.pose.orientation, [0.0, 0.0, 0.06, 0.9982]);
    assert_eq!(
        (o.pose_covariance[0], o.pose_covariance[7], o.pose_covariance[35]),
        (1e-4, 2e-4, 3e-4)
    );
    assert_eq!(o.twist, [[0.8, 0.0, 0.0], [0.0, 0.0, 0.05]]);
    assert_eq!(o.twist_covariance[0], 0.01);
    assert_eq!(o.to_cdr(), bytes.to_vec());
}

#[test]
fn rosbags_imu_reads_and_writes_back_the_same_bytes() {
    let bytes = include_bytes!("fixtures/imu.cdr");
    let m = Imu::from_cdr(bytes).unwrap();
    assert_eq!(m.header.frame_id, "imu_link");
    assert_eq!(m.orientation, [0.0087, -0.0175, 0.06, 0.998]);
    assert_eq!(m.orientation_covariance[8], 1e-3);
    assert_eq!(m.angular_velocity, [0.001, -0.002, 0.05]);
    assert_eq!(m.linear_acceleration, [0.1, 0.0, 9.81]);
    assert_eq!(m.linear_acceleration_covariance[0], -1.0);
    assert_eq!(m.to_cdr(), bytes.to_vec());
}

#[test]
fn a_truncated_odometry_is_an_error_naming_its_field() {
    let bytes = include_bytes!("fixtures/odometry.cdr");
    let err = Odometry::from_cdr(&bytes[..200]).unwrap_err().to_string();
    assert!(err.contains("covariance"), "{err}");
}
