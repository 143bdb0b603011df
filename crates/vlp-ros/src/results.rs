//! vlp's results as ROS 2 messages: the pose with its covariance, the
//! `map -> base_link` transform, the path, and markers for the lamps of
//! the map and those recognised in the current frame. Used by the bag
//! writer here and by the ROS 2 nodes.

use std::path::Path as FsPath;

use vlp_core::LampMap;

use crate::bag::{BagError, BagWriter};
use crate::msg::{
    Header, Marker, MarkerArray, Path, Pose, PoseStamped, PoseWithCovarianceStamped, TfMessage, Time, TransformStamped,
};

/// Variance written for what vlp does not measure (roll and pitch of a
/// ground robot): the usual "unknown" of ROS 2 localisation.
pub const UNMEASURED_VARIANCE: f64 = 1e6;

/// The frames results are given in (REP 105).
#[derive(Debug, Clone, PartialEq)]
pub struct RosFrames {
    /// The fixed world frame of the lamp map.
    pub map: String,
    /// The robot frame whose pose is published (`base_link`, or `odom`
    /// when another node publishes `odom -> base_link`).
    pub robot: String,
}

impl Default for RosFrames {
    fn default() -> Self {
        Self {
            map: "map".into(),
            robot: "base_link".into(),
        }
    }
}

/// One frame's pose as vlp reports it.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseReport {
    /// The frame's time, seconds.
    pub t: f64,
    /// Position, metres, `map`.
    pub position: [f64; 3],
    /// Yaw about +z, radians.
    pub yaw: f64,
    /// Covariance of (x, y, yaw), row-major.
    pub covariance_xy_yaw: [[f64; 3]; 3],
    /// Variance of z, m^2 (estimated, or that of the height given).
    pub z_variance: f64,
    /// The lamps recognised in the frame.
    pub lamps: Vec<u16>,
}

/// Where the camera sits on the robot (the contract's camera-to-base
/// transform): its optical centre in the base frame (`base_link`, REP 103:
/// x forward, y left, z up), metres, and the heading of the camera mount
/// relative to the base's, radians. Identity by default.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CameraMount {
    /// The optical centre in the base frame, metres.
    pub camera_in_base: [f64; 3],
    /// The mount's yaw relative to the base, radians.
    pub yaw_in_base: f64,
}

impl PoseReport {
    /// The robot base's pose from the camera's: `world_from_base =
    /// world_from_camera * camera_from_base`, with the covariance carried
    /// through (the yaw's uncertainty moves a base that is off the optical
    /// centre).
    pub fn base_pose(&self, mount: &CameraMount) -> PoseReport {
        let [tx, ty, tz] = mount.camera_in_base;
        let yaw = self.yaw - mount.yaw_in_base;
        let (sin, cos) = yaw.sin_cos();
        let position = [
            self.position[0] - (cos * tx - sin * ty),
            self.position[1] - (sin * tx + cos * ty),
            self.position[2] - tz,
        ];
        // d(base x, y)/d(yaw); x, y and yaw themselves pass with slope 1.
        let jacobian = [
            [1.0, 0.0, sin * tx + cos * ty],
            [0.0, 1.0, -cos * tx + sin * ty],
            [0.0, 0.0, 1.0],
        ];
        let c = &self.covariance_xy_yaw;
        let mut covariance = [[0.0; 3]; 3];
        for (i, row) in covariance.iter_mut().enumerate() {
            for (j, out) in row.iter_mut().enumerate() {
                *out = (0..3)
                    .flat_map(|k| (0..3).map(move |l| (k, l)))
                    .map(|(k, l)| jacobian[i][k] * c[k][l] * jacobian[j][l])
                    .sum();
            }
        }
        PoseReport {
            t: self.t,
            position,
            yaw,
            covariance_xy_yaw: covariance,
            z_variance: self.z_variance,
            lamps: self.lamps.clone(),
        }
    }

    /// The message on `/vlp/pose`.
    pub fn pose_message(&self, frames: &RosFrames) -> PoseWithCovarianceStamped {
        let mut covariance = [0.0; 36];
        // (x, y, yaw) sit at rows and columns 0, 1 and 5 of the 6 x 6.
        let at = [0, 1, 5];
        for (i, &ri) in at.iter().enumerate() {
            for (j, &cj) in at.iter().enumerate() {
                covariance[6 * ri + cj] = self.covariance_xy_yaw[i][j];
            }
        }
        covariance[6 * 2 + 2] = self.z_variance;
        covariance[6 * 3 + 3] = UNMEASURED_VARIANCE;
        covariance[6 * 4 + 4] = UNMEASURED_VARIANCE;
        PoseWithCovarianceStamped {
            header: self.header(&frames.map),
            pose: Pose::from_position_yaw(self.position, self.yaw),
            covariance,
        }
    }

    /// `map -> robot` on `/tf`.
    pub fn tf_message(&self, frames: &RosFrames) -> TfMessage {
        TfMessage {
            transforms: vec![TransformStamped {
                header: self.header(&frames.map),
                child_frame_id: frames.robot.clone(),
                transform: Pose::from_position_yaw(self.position, self.yaw),
            }],
        }
    }

    fn header(&self, frame: &str) -> Header {
        Header {
            stamp: Time::from_secs(self.t),
            frame_id: frame.to_owned(),
        }
    }
}

/// The map's lamps: a disk and its LED-ID (and hazard note) above it, for
/// rviz or Foxglove (namespace `lamps`).
pub fn lamp_markers(map: &LampMap, frames: &RosFrames, t: f64) -> MarkerArray {
    let header = Header {
        stamp: Time::from_secs(t),
        frame_id: frames.map.clone(),
    };
    let mut markers = Vec::with_capacity(2 * map.lamps().len());
    for lamp in map.lamps() {
        let id = i32::from(lamp.id);
        let hazard = lamp.hazard.is_some();
        markers.push(Marker {
            header: header.clone(),
            ns: "lamps".into(),
            id,
            kind: Marker::CYLINDER,
            pose: Pose::from_position_yaw(lamp.position, 0.0),
            scale: [lamp.diameter, lamp.diameter, 0.01],
            color: if hazard {
                [1.0, 0.5, 0.0, 1.0]
            } else {
                [1.0, 1.0, 0.6, 1.0]
            },
            ..Marker::default()
        });
        let [x, y, z] = lamp.position;
        let mut text = format!("LED {}", lamp.id);
        if let Some(h) = &lamp.hazard {
            text.push_str(&format!(": {h}"));
        }
        markers.push(Marker {
            header: header.clone(),
            ns: "lamp_ids".into(),
            id,
            kind: Marker::TEXT_VIEW_FACING,
            pose: Pose::from_position_yaw([x, y, z - 0.1], 0.0),
            scale: [0.0, 0.0, 0.08],
            color: [1.0, 1.0, 1.0, 1.0],
            text,
            ..Marker::default()
        });
    }
    MarkerArray { markers }
}

/// The lamps recognised in this frame (namespace `recognised`), replacing
/// the last frame's.
pub fn recognised_markers(map: &LampMap, report: &PoseReport, frames: &RosFrames) -> MarkerArray {
    let header = report.header(&frames.map);
    let mut markers = vec![Marker {
        header: header.clone(),
        ns: "recognised".into(),
        action: Marker::DELETEALL,
        ..Marker::default()
    }];
    for lamp in map.lamps().iter().filter(|l| report.lamps.contains(&l.id)) {
        markers.push(Marker {
            header: header.clone(),
            ns: "recognised".into(),
            id: i32::from(lamp.id),
            kind: Marker::SPHERE,
            pose: Pose::from_position_yaw(lamp.position, 0.0),
            scale: [1.5 * lamp.diameter; 3],
            color: [0.1, 0.9, 0.2, 0.8],
            ..Marker::default()
        });
    }
    MarkerArray { markers }
}

/// Topics of the results, fully qualified as a bag records them. A node
/// publishes the `vlp/...` ones relative to its namespace ([`topics::relative`]),
/// so that the robots of a fleet, each in its own, do not mix; `/tf` and
/// `/diagnostics` are the graph's own, as ROS 2 tools expect them.
pub mod topics {
    /// `topic` as a name relative to the node's namespace.
    pub fn relative(topic: &str) -> &str {
        topic.strip_prefix('/').unwrap_or(topic)
    }

    /// `geometry_msgs/PoseWithCovarianceStamped`.
    pub const POSE: &str = "/vlp/pose";
    /// `nav_msgs/Path`.
    pub const PATH: &str = "/vlp/path";
    /// `visualization_msgs/MarkerArray`: the map's lamps, then each frame's.
    pub const MARKERS: &str = "/vlp/markers";
    /// `tf2_msgs/TFMessage`.
    pub const TF: &str = "/tf";
    /// `diagnostic_msgs/DiagnosticArray`.
    pub const DIAGNOSTICS: &str = "/diagnostics";
    /// `std_msgs/String`: a lamp's hazard note while the robot is near it.
    pub const HAZARDS: &str = "/vlp/hazards";
}

/// The `sensor_msgs/CameraInfo` of a vlp camera file, for the images
/// stamped by `header` (`plumb_bob` distortion, as the file has it).
pub fn camera_info_message(camera: &vlp_core::CameraInfo, header: Header) -> crate::msg::CameraInfo {
    crate::msg::CameraInfo {
        header,
        height: camera.height,
        width: camera.width,
        distortion_model: "plumb_bob".into(),
        d: camera.distortion.to_vec(),
        k: camera.camera_matrix,
        r: camera.rectification,
        p: camera.projection,
    }
}

/// `camera_info` beside an image topic, as image_transport pairs them:
/// `/camera/image_raw` with `/camera/camera_info`.
pub fn camera_info_topic(image_topic: &str) -> String {
    match image_topic.rsplit_once('/') {
        Some((parent, _)) => format!("{parent}/camera_info"),
        None => "camera_info".into(),
    }
}

/// Writes a run's results to an MCAP bag: each pose on [`topics::POSE`]
/// and [`topics::TF`], the recognised lamps on [`topics::MARKERS`] (after
/// the map's lamps, once), and the path so far on [`topics::PATH`] once a
/// second and at the end.
pub struct ResultsBag {
    bag: BagWriter,
    map: LampMap,
    frames: RosFrames,
    path: Path,
    last_path_t: Option<f64>,
    lamps_written: bool,
}

impl ResultsBag {
    /// Creates `file`.
    pub fn create(file: &FsPath, map: LampMap, frames: RosFrames) -> Result<Self, BagError> {
        Ok(Self {
            bag: BagWriter::create(file)?,
            path: Path {
                header: Header {
                    stamp: Time::default(),
                    frame_id: frames.map.clone(),
                },
                poses: Vec::new(),
            },
            map,
            frames,
            last_path_t: None,
            lamps_written: false,
        })
    }

    /// Records one frame's pose.
    pub fn record(&mut self, report: &PoseReport) -> Result<(), BagError> {
        let ns = Time::from_secs(report.t).as_nanos();
        if !self.lamps_written {
            let lamps = lamp_markers(&self.map, &self.frames, report.t);
            self.bag.write(topics::MARKERS, ns, &lamps)?;
            self.lamps_written = true;
        }
        let pose = report.pose_message(&self.frames);
        self.bag.write(topics::POSE, ns, &pose)?;
        self.bag.write(topics::TF, ns, &report.tf_message(&self.frames))?;
        let seen = recognised_markers(&self.map, report, &self.frames);
        self.bag.write(topics::MARKERS, ns, &seen)?;
        self.path.poses.push(PoseStamped {
            header: pose.header.clone(),
            pose: pose.pose,
        });
        self.path.header.stamp = pose.header.stamp;
        if self.last_path_t.is_none_or(|last| report.t - last >= 1.0) {
            self.bag.write(topics::PATH, ns, &self.path)?;
            self.last_path_t = Some(report.t);
        }
        Ok(())
    }

    /// The whole path, then the index.
    pub fn finish(mut self) -> Result<(), BagError> {
        if self.last_path_t.is_some() {
            let ns = self.path.header.stamp.as_nanos();
            self.bag.write(topics::PATH, ns, &self.path)?;
        }
        self.bag.finish()
    }
}

/// The response of the seed's location request, `vlp_msgs/srv/GetPose`
/// (see [`crate::msg::get_pose`]). Plain data: the node logic makes it
/// without a middleware.
pub struct GetPoseResponse {
    /// A pose is known and current.
    pub ok: bool,
    /// The latest pose (zeros with `ok` false).
    pub pose: PoseWithCovarianceStamped,
    /// Why there is no current pose, or empty.
    pub message: String,
}

impl GetPoseResponse {
    /// The response's CDR payload.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = crate::cdr::CdrWriter::new();
        w.bool(self.ok);
        // The pose's fields follow as its own encoding does, aligned from
        // the start of the payload like everything else.
        crate::msg::Message::write(&self.pose, &mut w);
        w.string(&self.message);
        w.finish()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use proptest::prelude::*;

    fn report(position: [f64; 3], yaw: f64, var_yaw: f64) -> PoseReport {
        PoseReport {
            t: 1.0,
            position,
            yaw,
            covariance_xy_yaw: [[1e-6, 0.0, 0.0], [0.0, 1e-6, 0.0], [0.0, 0.0, var_yaw]],
            z_variance: 4e-6,
            lamps: vec![1, 2],
        }
    }

    #[test]
    fn a_camera_ahead_of_the_base() {
        // Heading +y, the camera 0.3 m ahead of the base and 0.5 m up.
        let mount = CameraMount {
            camera_in_base: [0.3, 0.0, 0.5],
            yaw_in_base: 0.0,
        };
        let base = report([1.0, 1.0, 0.8], std::f64::consts::FRAC_PI_2, 1e-4).base_pose(&mount);
        assert!((base.position[0] - 1.0).abs() < 1e-12 && (base.position[1] - 0.7).abs() < 1e-12);
        assert!((base.position[2] - 0.3).abs() < 1e-12);
        // Turning about the camera swings the base sideways: 0.3 m per rad.
        assert!((base.covariance_xy_yaw[0][0] - (1e-6 + 0.09 * 1e-4)).abs() < 1e-12);
        assert!((base.covariance_xy_yaw[1][1] - 1e-6).abs() < 1e-12);
        assert!((base.covariance_xy_yaw[0][2] - 0.3 * 1e-4).abs() < 1e-12);
        // The identity mount changes nothing.
        let r = report([1.0, 2.0, 3.0], 0.4, 1e-4);
        assert_eq!(r.base_pose(&CameraMount::default()), r);
    }

    proptest! {
        #[test]
        fn the_camera_is_back_where_it_was(
            x in -50.0f64..50.0, y in -50.0f64..50.0, yaw in -3.2f64..3.2,
            tx in -1.0f64..1.0, ty in -1.0f64..1.0, off in -3.2f64..3.2,
        ) {
            let camera = report([x, y, 0.5], yaw, 1e-3);
            let mount = CameraMount { camera_in_base: [tx, ty, 0.2], yaw_in_base: off };
            let base = camera.base_pose(&mount);
            let (s, c) = base.yaw.sin_cos();
            prop_assert!((base.position[0] + c * tx - s * ty - x).abs() < 1e-9);
            prop_assert!((base.position[1] + s * tx + c * ty - y).abs() < 1e-9);
            prop_assert!((base.yaw + off - yaw).abs() < 1e-12);
            let v = &base.covariance_xy_yaw;
            for (i, row) in v.iter().enumerate() {
                prop_assert!(row[i] > 0.0);
                for (j, value) in row.iter().enumerate() {
                    prop_assert!((value - v[j][i]).abs() < 1e-15);
                }
            }
        }
    }
}
