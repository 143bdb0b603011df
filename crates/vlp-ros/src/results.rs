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

impl PoseReport {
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

/// Topics of the results.
pub mod topics {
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
