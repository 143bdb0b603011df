//! The ROS 2 messages vlp reads and writes, with their CDR codecs and
//! their `ros2msg` definitions (the text rosbag2 stores as an MCAP schema:
//! the message's fields, then each type it uses after a line of 80 `=` and
//! `MSG: package/Type`). Field names, types and order are those of ROS 2
//! Jazzy.

use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// A ROS 2 message type: its name, definition and CDR codec.
pub trait Message: Sized {
    /// The type's full name, `package/msg/Type`.
    const TYPE: &'static str;
    /// Its `ros2msg` definition with the definitions of the types it uses.
    const DEFINITION: &'static str;
    /// Writes the fields.
    fn write(&self, w: &mut CdrWriter);
    /// Reads the fields.
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError>;

    /// The CDR payload (with its encapsulation header).
    fn to_cdr(&self) -> Vec<u8> {
        let mut w = CdrWriter::new();
        self.write(&mut w);
        w.finish()
    }

    /// Reads a CDR payload.
    fn from_cdr(payload: &[u8]) -> Result<Self, CdrError> {
        Self::read(&mut CdrReader::new(payload)?)
    }
}

macro_rules! sep {
    ($name:literal) => {
        concat!(
            "================================================================================\nMSG: ",
            $name,
            "\n"
        )
    };
}
macro_rules! time_def {
    () => {
        concat!(sep!("builtin_interfaces/Time"), "int32 sec\nuint32 nanosec\n")
    };
}
macro_rules! header_def {
    () => {
        concat!(
            sep!("std_msgs/Header"),
            "builtin_interfaces/Time stamp\nstring frame_id\n",
            time_def!()
        )
    };
}
macro_rules! point_def {
    () => {
        concat!(sep!("geometry_msgs/Point"), "float64 x\nfloat64 y\nfloat64 z\n")
    };
}
macro_rules! quaternion_def {
    () => {
        concat!(
            sep!("geometry_msgs/Quaternion"),
            "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
        )
    };
}
macro_rules! pose_def {
    () => {
        concat!(
            sep!("geometry_msgs/Pose"),
            "Point position\nQuaternion orientation\n",
            point_def!(),
            quaternion_def!()
        )
    };
}
macro_rules! vector3_def {
    () => {
        concat!(sep!("geometry_msgs/Vector3"), "float64 x\nfloat64 y\nfloat64 z\n")
    };
}
macro_rules! color_def {
    () => {
        concat!(
            sep!("std_msgs/ColorRGBA"),
            "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n"
        )
    };
}

macro_rules! pose_cov_defs {
    () => {
        concat!(
            header_def!(),
            sep!("geometry_msgs/PoseWithCovariance"),
            "Pose pose\nfloat64[36] covariance\n",
            pose_def!()
        )
    };
}

/// `vlp_msgs/srv/GetPose`, the seed's location request (`ros/vlp_msgs`):
/// an empty request; the response is the latest pose, whether it is
/// current, and why not. The two halves' definitions give its type hash.
pub mod get_pose {
    /// The service type.
    pub const TYPE: &str = "vlp_msgs/srv/GetPose";
    /// The request's definition (no fields).
    pub const REQUEST: &str = "";
    /// The response's definition with the types it uses.
    pub const RESPONSE: &str = concat!(
        "bool ok\ngeometry_msgs/PoseWithCovarianceStamped pose\nstring message\n",
        sep!("geometry_msgs/PoseWithCovarianceStamped"),
        "std_msgs/Header header\nPoseWithCovariance pose\n",
        pose_cov_defs!()
    );
}

/// `builtin_interfaces/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds, below 10^9.
    pub nanosec: u32,
}

impl Time {
    /// The time nearest to `t` seconds (saturating outside `i32` seconds;
    /// NaN gives zero).
    pub fn from_secs(t: f64) -> Self {
        if !t.is_finite() {
            return Self::default();
        }
        let mut sec = t.floor();
        let mut nanosec = ((t - sec) * 1e9).round();
        if nanosec >= 1e9 {
            sec += 1.0;
            nanosec -= 1e9;
        }
        Self {
            sec: sec.clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32,
            nanosec: nanosec.clamp(0.0, 999_999_999.0) as u32,
        }
    }

    /// Seconds.
    pub fn as_secs(self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }

    /// Nanoseconds since the epoch (zero before it), as MCAP log times.
    pub fn as_nanos(self) -> u64 {
        u64::try_from(i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)).unwrap_or(0)
    }

    fn write(self, w: &mut CdrWriter) {
        w.i32(self.sec);
        w.u32(self.nanosec);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            sec: r.i32("stamp.sec")?,
            nanosec: r.u32("stamp.nanosec")?,
        })
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Header {
    /// Acquisition time.
    pub stamp: Time,
    /// The coordinate frame of the data.
    pub frame_id: String,
}

impl Header {
    fn write(&self, w: &mut CdrWriter) {
        self.stamp.write(w);
        w.string(&self.frame_id);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            stamp: Time::read(r)?,
            frame_id: r.string("header.frame_id")?,
        })
    }
}

/// `sensor_msgs/Image`: an uncompressed image.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Image {
    /// Acquisition time and the camera's optical frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding (`mono8`, `mono16`, `rgb8`, ...).
    pub encoding: String,
    /// 1 if multi-byte samples are big-endian.
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// `step * height` bytes.
    pub data: Vec<u8>,
}

impl Message for Image {
    const TYPE: &'static str = "sensor_msgs/msg/Image";
    const DEFINITION: &'static str = concat!(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n",
        header_def!()
    );

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.encoding);
        w.u8(self.is_bigendian);
        w.u32(self.step);
        w.bytes(&self.data);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            height: r.u32("height")?,
            width: r.u32("width")?,
            encoding: r.string("encoding")?,
            is_bigendian: r.u8("is_bigendian")?,
            step: r.u32("step")?,
            data: r.bytes("data")?.to_vec(),
        })
    }
}

/// `sensor_msgs/CompressedImage`: a PNG or JPEG image.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CompressedImage {
    /// Acquisition time and the camera's optical frame.
    pub header: Header,
    /// `png`, `jpeg`, or image_transport's `mono8; png compressed` style.
    pub format: String,
    /// The file's bytes.
    pub data: Vec<u8>,
}

impl Message for CompressedImage {
    const TYPE: &'static str = "sensor_msgs/msg/CompressedImage";
    const DEFINITION: &'static str = concat!("std_msgs/Header header\nstring format\nuint8[] data\n", header_def!());

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.format);
        w.bytes(&self.data);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            format: r.string("format")?,
            data: r.bytes("data")?.to_vec(),
        })
    }
}

/// `geometry_msgs/Pose`: a position and an orientation (unit quaternion
/// x, y, z, w).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Metres.
    pub position: [f64; 3],
    /// Unit quaternion (x, y, z, w).
    pub orientation: [f64; 4],
}

impl Default for Pose {
    fn default() -> Self {
        Self {
            position: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
        }
    }
}

impl Pose {
    /// A pose on the floor plane's axes: `position`, turned `yaw` about +z.
    pub fn from_position_yaw(position: [f64; 3], yaw: f64) -> Self {
        let (s, c) = (0.5 * yaw).sin_cos();
        Self {
            position,
            orientation: [0.0, 0.0, s, c],
        }
    }

    fn write(&self, w: &mut CdrWriter) {
        for v in self.position.iter().chain(&self.orientation) {
            w.f64(*v);
        }
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            position: r.f64s("pose.position")?,
            orientation: r.f64s("pose.orientation")?,
        })
    }
}

/// `geometry_msgs/PoseWithCovarianceStamped`.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseWithCovarianceStamped {
    /// Time and frame (`map`).
    pub header: Header,
    /// The pose.
    pub pose: Pose,
    /// Row-major 6 x 6 covariance of (x, y, z, rotation about x, y, z).
    pub covariance: [f64; 36],
}

impl Message for PoseWithCovarianceStamped {
    const TYPE: &'static str = "geometry_msgs/msg/PoseWithCovarianceStamped";
    const DEFINITION: &'static str = concat!("std_msgs/Header header\nPoseWithCovariance pose\n", pose_cov_defs!());

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.pose.write(w);
        for v in &self.covariance {
            w.f64(*v);
        }
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let header = Header::read(r)?;
        Ok(Self {
            header,
            pose: Pose::read(r)?,
            covariance: r.f64s("pose.covariance")?,
        })
    }
}

/// `geometry_msgs/PoseStamped`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseStamped {
    /// Time and frame.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}

impl Message for PoseStamped {
    const TYPE: &'static str = "geometry_msgs/msg/PoseStamped";
    const DEFINITION: &'static str = concat!("std_msgs/Header header\nPose pose\n", header_def!(), pose_def!());

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.pose.write(w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            pose: Pose::read(r)?,
        })
    }
}

/// `nav_msgs/Path`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Path {
    /// Time and frame.
    pub header: Header,
    /// The poses, oldest first.
    pub poses: Vec<PoseStamped>,
}

impl Message for Path {
    const TYPE: &'static str = "nav_msgs/msg/Path";
    const DEFINITION: &'static str = concat!(
        "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
        header_def!(),
        sep!("geometry_msgs/PoseStamped"),
        "std_msgs/Header header\nPose pose\n",
        pose_def!()
    );

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.count(self.poses.len());
        for p in &self.poses {
            p.write(w);
        }
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let header = Header::read(r)?;
        let n = r.count("poses", 64)?;
        let poses = (0..n).map(|_| PoseStamped::read(r)).collect::<Result<_, _>>()?;
        Ok(Self { header, poses })
    }
}

/// `geometry_msgs/TransformStamped`: `child_frame_id`'s pose in
/// `header.frame_id`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TransformStamped {
    /// Time and parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// Translation (metres) and rotation, as a pose.
    pub transform: Pose,
}

/// `tf2_msgs/TFMessage`: what `/tf` and `/tf_static` carry.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

impl Message for TfMessage {
    const TYPE: &'static str = "tf2_msgs/msg/TFMessage";
    const DEFINITION: &'static str = concat!(
        "geometry_msgs/TransformStamped[] transforms\n",
        sep!("geometry_msgs/TransformStamped"),
        "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
        header_def!(),
        sep!("geometry_msgs/Transform"),
        "Vector3 translation\nQuaternion rotation\n",
        vector3_def!(),
        quaternion_def!()
    );

    fn write(&self, w: &mut CdrWriter) {
        w.count(self.transforms.len());
        for t in &self.transforms {
            t.header.write(w);
            w.string(&t.child_frame_id);
            t.transform.write(w);
        }
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let n = r.count("transforms", 64)?;
        let mut transforms = Vec::with_capacity(n);
        for _ in 0..n {
            transforms.push(TransformStamped {
                header: Header::read(r)?,
                child_frame_id: r.string("child_frame_id")?,
                transform: Pose::read(r)?,
            });
        }
        Ok(Self { transforms })
    }
}

/// `nav_msgs/Odometry`: the base's pose in the odometry's own frame
/// (`header.frame_id`, usually `odom`) and its twist in the base's frame
/// (`child_frame_id`), each with its covariance.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Odometry {
    /// Time and the odometry's frame.
    pub header: Header,
    /// The base frame the twist is in.
    pub child_frame_id: String,
    /// The base's pose.
    pub pose: Pose,
    /// Row-major 6 x 6 covariance of the pose.
    pub pose_covariance: Vec<f64>,
    /// Linear (m/s) and angular (rad/s) velocity, base frame.
    pub twist: [[f64; 3]; 2],
    /// Row-major 6 x 6 covariance of the twist.
    pub twist_covariance: Vec<f64>,
}

impl Message for Odometry {
    const TYPE: &'static str = "nav_msgs/msg/Odometry";
    const DEFINITION: &'static str = concat!(
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
        header_def!(),
        sep!("geometry_msgs/PoseWithCovariance"),
        "Pose pose\nfloat64[36] covariance\n",
        pose_def!(),
        sep!("geometry_msgs/TwistWithCovariance"),
        "Twist twist\nfloat64[36] covariance\n",
        sep!("geometry_msgs/Twist"),
        "Vector3 linear\nVector3 angular\n",
        vector3_def!()
    );

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.child_frame_id);
        self.pose.write(w);
        for k in 0..36 {
            w.f64(self.pose_covariance.get(k).copied().unwrap_or(0.0));
        }
        for v in self.twist.iter().flatten() {
            w.f64(*v);
        }
        for k in 0..36 {
            w.f64(self.twist_covariance.get(k).copied().unwrap_or(0.0));
        }
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let header = Header::read(r)?;
        let child_frame_id = r.string("child_frame_id")?;
        let pose = Pose::read(r)?;
        let pose_covariance = r.f64s::<36>("pose.covariance")?.to_vec();
        let linear = r.f64s("twist.twist.linear")?;
        let angular = r.f64s("twist.twist.angular")?;
        Ok(Self {
            header,
            child_frame_id,
            pose,
            pose_covariance,
            twist: [linear, angular],
            twist_covariance: r.f64s::<36>("twist.covariance")?.to_vec(),
        })
    }
}

/// `sensor_msgs/Imu`: orientation (`world_from_base` up to a drifting yaw),
/// angular velocity and linear acceleration, each with a 3 x 3 covariance
/// (its first element -1 where the quantity is not given).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Imu {
    /// Time and the IMU's frame.
    pub header: Header,
    /// Unit quaternion (x, y, z, w).
    pub orientation: [f64; 4],
    /// Row-major 3 x 3.
    pub orientation_covariance: [f64; 9],
    /// rad/s.
    pub angular_velocity: [f64; 3],
    /// Row-major 3 x 3.
    pub angular_velocity_covariance: [f64; 9],
    /// m/s^2.
    pub linear_acceleration: [f64; 3],
    /// Row-major 3 x 3.
    pub linear_acceleration_covariance: [f64; 9],
}

impl Message for Imu {
    const TYPE: &'static str = "sensor_msgs/msg/Imu";
    const DEFINITION: &'static str = concat!(
        "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\ngeometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance\n",
        header_def!(),
        quaternion_def!(),
        vector3_def!()
    );

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        for v in self
            .orientation
            .iter()
            .chain(&self.orientation_covariance)
            .chain(&self.angular_velocity)
            .chain(&self.angular_velocity_covariance)
            .chain(&self.linear_acceleration)
            .chain(&self.linear_acceleration_covariance)
        {
            w.f64(*v);
        }
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            orientation: r.f64s("orientation")?,
            orientation_covariance: r.f64s("orientation_covariance")?,
            angular_velocity: r.f64s("angular_velocity")?,
            angular_velocity_covariance: r.f64s("angular_velocity_covariance")?,
            linear_acceleration: r.f64s("linear_acceleration")?,
            linear_acceleration_covariance: r.f64s("linear_acceleration_covariance")?,
        })
    }
}

/// `visualization_msgs/Marker` (the fields vlp sets; the rest are written
/// empty).
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    /// Time and frame.
    pub header: Header,
    /// Namespace.
    pub ns: String,
    /// Id within the namespace.
    pub id: i32,
    /// Shape ([`Marker::SPHERE`], [`Marker::TEXT_VIEW_FACING`], ...).
    pub kind: i32,
    /// [`Marker::ADD`] or [`Marker::DELETEALL`].
    pub action: i32,
    /// Where.
    pub pose: Pose,
    /// Size, metres (text: `z` is the letters' height).
    pub scale: [f64; 3],
    /// Colour (r, g, b, a in 0..1).
    pub color: [f32; 4],
    /// How long it stays shown (zero: until replaced).
    pub lifetime: Time,
    /// Text of a text marker.
    pub text: String,
}

impl Marker {
    /// A sphere.
    pub const SPHERE: i32 = 2;
    /// A cylinder.
    pub const CYLINDER: i32 = 3;
    /// Text facing the viewer.
    pub const TEXT_VIEW_FACING: i32 = 9;
    /// Add or modify.
    pub const ADD: i32 = 0;
    /// Remove every marker of this namespace.
    pub const DELETEALL: i32 = 3;
}

impl Default for Marker {
    fn default() -> Self {
        Self {
            header: Header::default(),
            ns: String::new(),
            id: 0,
            kind: Self::SPHERE,
            action: Self::ADD,
            pose: Pose::default(),
            scale: [1.0; 3],
            color: [1.0; 4],
            lifetime: Time::default(),
            text: String::new(),
        }
    }
}

/// `visualization_msgs/MarkerArray`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MarkerArray {
    /// The markers.
    pub markers: Vec<Marker>,
}

impl Message for MarkerArray {
    const TYPE: &'static str = "visualization_msgs/msg/MarkerArray";
    const DEFINITION: &'static str = concat!(
        "Marker[] markers\n",
        sep!("visualization_msgs/Marker"),
        "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\ngeometry_msgs/Pose pose\n",
        "geometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\nbuiltin_interfaces/Duration lifetime\n",
        "bool frame_locked\ngeometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\nstring texture_resource\n",
        "sensor_msgs/CompressedImage texture\nUVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\n",
        "MeshFile mesh_file\nbool mesh_use_embedded_materials\n",
        header_def!(),
        pose_def!(),
        vector3_def!(),
        color_def!(),
        sep!("builtin_interfaces/Duration"),
        "int32 sec\nuint32 nanosec\n",
        sep!("sensor_msgs/CompressedImage"),
        "std_msgs/Header header\nstring format\nuint8[] data\n",
        sep!("visualization_msgs/UVCoordinate"),
        "float32 u\nfloat32 v\n",
        sep!("visualization_msgs/MeshFile"),
        "string filename\nuint8[] data\n"
    );

    fn write(&self, w: &mut CdrWriter) {
        w.count(self.markers.len());
        for m in &self.markers {
            m.header.write(w);
            w.string(&m.ns);
            w.i32(m.id);
            w.i32(m.kind);
            w.i32(m.action);
            m.pose.write(w);
            for v in m.scale {
                w.f64(v);
            }
            for v in m.color {
                w.f32(v);
            }
            m.lifetime.write(w);
            w.bool(false); // frame_locked
            w.count(0); // points
            w.count(0); // colors
            w.string(""); // texture_resource
            CompressedImage::default().write(w); // texture
            w.count(0); // uv_coordinates
            w.string(&m.text);
            w.string(""); // mesh_resource
            w.string(""); // mesh_file.filename
            w.bytes(&[]); // mesh_file.data
            w.bool(false); // mesh_use_embedded_materials
        }
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let n = r.count("markers", 100)?;
        let mut markers = Vec::with_capacity(n);
        for _ in 0..n {
            let header = Header::read(r)?;
            let ns = r.string("ns")?;
            let id = r.i32("id")?;
            let kind = r.i32("type")?;
            let action = r.i32("action")?;
            let pose = Pose::read(r)?;
            let scale = [r.f64("scale")?, r.f64("scale")?, r.f64("scale")?];
            let color = [r.f32("color")?, r.f32("color")?, r.f32("color")?, r.f32("color")?];
            let lifetime = Time::read(r)?;
            r.bool("frame_locked")?;
            let points = r.count("points", 24)?;
            for _ in 0..3 * points {
                r.f64("points")?;
            }
            let colors = r.count("colors", 16)?;
            for _ in 0..4 * colors {
                r.f32("colors")?;
            }
            r.string("texture_resource")?;
            CompressedImage::read(r)?;
            let uvs = r.count("uv_coordinates", 8)?;
            for _ in 0..2 * uvs {
                r.f32("uv_coordinates")?;
            }
            let text = r.string("text")?;
            r.string("mesh_resource")?;
            r.string("mesh_file.filename")?;
            r.bytes("mesh_file.data")?;
            r.bool("mesh_use_embedded_materials")?;
            markers.push(Marker {
                header,
                ns,
                id,
                kind,
                action,
                pose,
                scale,
                color,
                lifetime,
                text,
            });
        }
        Ok(Self { markers })
    }
}

/// `std_msgs/String`: the hazard warnings' topic.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StringMsg {
    /// The text.
    pub data: String,
}

impl Message for StringMsg {
    const TYPE: &'static str = "std_msgs/msg/String";
    const DEFINITION: &'static str = "string data\n";

    fn write(&self, w: &mut CdrWriter) {
        w.string(&self.data);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            data: r.string("data")?,
        })
    }
}

/// `sensor_msgs/CameraInfo`: the camera model that goes with each image
/// (`plumb_bob`: k1, k2, p1, p2, k3).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CameraInfo {
    /// The image's stamp and optical frame.
    pub header: Header,
    /// Image height, px.
    pub height: u32,
    /// Image width, px.
    pub width: u32,
    /// `plumb_bob` for vlp's Brown-Conrady model.
    pub distortion_model: String,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// Intrinsic matrix, row-major.
    pub k: [f64; 9],
    /// Rectification rotation (identity for a monocular camera).
    pub r: [f64; 9],
    /// Projection matrix, row-major 3 x 4.
    pub p: [f64; 12],
}

impl Message for CameraInfo {
    const TYPE: &'static str = "sensor_msgs/msg/CameraInfo";
    const DEFINITION: &'static str = concat!(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\n",
        "float64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nRegionOfInterest roi\n",
        header_def!(),
        sep!("sensor_msgs/RegionOfInterest"),
        "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n"
    );

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.distortion_model);
        w.count(self.d.len());
        for v in self.d.iter().chain(&self.k).chain(&self.r).chain(&self.p) {
            w.f64(*v);
        }
        w.u32(0); // binning_x
        w.u32(0); // binning_y
        for _ in 0..4 {
            w.u32(0); // roi: the full image
        }
        w.bool(false);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let header = Header::read(r)?;
        let height = r.u32("height")?;
        let width = r.u32("width")?;
        let distortion_model = r.string("distortion_model")?;
        let n = r.count("d", 8)?;
        let d = (0..n).map(|_| r.f64("d")).collect::<Result<Vec<_>, _>>()?;
        let (k, rot, p) = (r.f64s("k")?, r.f64s("r")?, r.f64s("p")?);
        r.u32("binning_x")?;
        r.u32("binning_y")?;
        for _ in 0..4 {
            r.u32("roi")?;
        }
        r.bool("roi.do_rectify")?;
        Ok(Self {
            header,
            height,
            width,
            distortion_model,
            d,
            k,
            r: rot,
            p,
        })
    }
}

/// One `diagnostic_msgs/DiagnosticStatus`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DiagnosticStatus {
    /// [`DiagnosticStatus::OK`], `WARN`, `ERROR` or `STALE`.
    pub level: u8,
    /// What is reported on (`vlp: locator`).
    pub name: String,
    /// A one-line summary.
    pub message: String,
    /// The hardware (the camera's frame id).
    pub hardware_id: String,
    /// Figures, as text.
    pub values: Vec<(String, String)>,
}

impl DiagnosticStatus {
    /// All is well.
    pub const OK: u8 = 0;
    /// Working, with a warning.
    pub const WARN: u8 = 1;
    /// Not working.
    pub const ERROR: u8 = 2;
    /// No recent data.
    pub const STALE: u8 = 3;
}

/// `diagnostic_msgs/DiagnosticArray`, as `/diagnostics` carries it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DiagnosticArray {
    /// Time of the report.
    pub header: Header,
    /// One status per part.
    pub status: Vec<DiagnosticStatus>,
}

impl Message for DiagnosticArray {
    const TYPE: &'static str = "diagnostic_msgs/msg/DiagnosticArray";
    const DEFINITION: &'static str = concat!(
        "std_msgs/Header header\nDiagnosticStatus[] status\n",
        header_def!(),
        sep!("diagnostic_msgs/DiagnosticStatus"),
        "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\nbyte level\nstring name\nstring message\n",
        "string hardware_id\nKeyValue[] values\n",
        sep!("diagnostic_msgs/KeyValue"),
        "string key\nstring value\n"
    );

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.count(self.status.len());
        for s in &self.status {
            w.u8(s.level);
            w.string(&s.name);
            w.string(&s.message);
            w.string(&s.hardware_id);
            w.count(s.values.len());
            for (k, v) in &s.values {
                w.string(k);
                w.string(v);
            }
        }
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let header = Header::read(r)?;
        let n = r.count("status", 17)?;
        let mut status = Vec::with_capacity(n);
        for _ in 0..n {
            let level = r.u8("status.level")?;
            let name = r.string("status.name")?;
            let message = r.string("status.message")?;
            let hardware_id = r.string("status.hardware_id")?;
            let m = r.count("status.values", 8)?;
            let values = (0..m)
                .map(|_| Ok((r.string("values.key")?, r.string("values.value")?)))
                .collect::<Result<Vec<_>, CdrError>>()?;
            status.push(DiagnosticStatus {
                level,
                name,
                message,
                hardware_id,
                values,
            });
        }
        Ok(Self { header, status })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    fn header() -> Header {
        Header {
            stamp: Time::from_secs(12.25),
            frame_id: "map".into(),
        }
    }

    #[test]
    fn every_message_reads_back_what_was_written() {
        let image = Image {
            header: header(),
            height: 2,
            width: 3,
            encoding: "mono8".into(),
            is_bigendian: 0,
            step: 3,
            data: vec![1, 2, 3, 4, 5, 6],
        };
        assert_eq!(Image::from_cdr(&image.to_cdr()).unwrap(), image);
        let png = CompressedImage {
            header: header(),
            format: "png".into(),
            data: vec![9; 5],
        };
        assert_eq!(CompressedImage::from_cdr(&png.to_cdr()).unwrap(), png);
        let pose = Pose::from_position_yaw([0.5, -1.25, 0.3], 0.7);
        let mut covariance = [0.0; 36];
        covariance[0] = 1e-6;
        covariance[35] = 4e-4;
        let pwc = PoseWithCovarianceStamped {
            header: header(),
            pose,
            covariance,
        };
        assert_eq!(PoseWithCovarianceStamped::from_cdr(&pwc.to_cdr()).unwrap(), pwc);
        let path = Path {
            header: header(),
            poses: vec![PoseStamped { header: header(), pose }; 3],
        };
        assert_eq!(Path::from_cdr(&path.to_cdr()).unwrap(), path);
        let tf = TfMessage {
            transforms: vec![TransformStamped {
                header: header(),
                child_frame_id: "base_link".into(),
                transform: pose,
            }],
        };
        assert_eq!(TfMessage::from_cdr(&tf.to_cdr()).unwrap(), tf);
        let markers = MarkerArray {
            markers: vec![
                Marker {
                    header: header(),
                    ns: "lamps".into(),
                    id: 4,
                    kind: Marker::TEXT_VIEW_FACING,
                    text: "LED 4".into(),
                    ..Marker::default()
                },
                Marker::default(),
            ],
        };
        assert_eq!(MarkerArray::from_cdr(&markers.to_cdr()).unwrap(), markers);
        let s = StringMsg { data: "stairs".into() };
        assert_eq!(StringMsg::from_cdr(&s.to_cdr()).unwrap(), s);
        let info = CameraInfo {
            header: header(),
            height: 1536,
            width: 2048,
            distortion_model: "plumb_bob".into(),
            d: vec![0.1, -0.2, 0.0, 0.0, 0.05],
            k: [1.0, 0.0, 2.0, 0.0, 3.0, 4.0, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [5.0; 12],
        };
        assert_eq!(CameraInfo::from_cdr(&info.to_cdr()).unwrap(), info);
        let diag = DiagnosticArray {
            header: header(),
            status: vec![DiagnosticStatus {
                level: DiagnosticStatus::WARN,
                name: "vlp: locator".into(),
                message: "1 lamp in view".into(),
                hardware_id: "camera".into(),
                values: vec![("lamps".into(), "1".into())],
            }],
        };
        assert_eq!(DiagnosticArray::from_cdr(&diag.to_cdr()).unwrap(), diag);
    }

    #[test]
    fn times_convert_both_ways() {
        let t = Time::from_secs(1.999_999_999_9);
        assert_eq!((t.sec, t.nanosec), (2, 0));
        let t = Time::from_secs(-0.25);
        assert_eq!((t.sec, t.nanosec), (-1, 750_000_000));
        assert!((Time::from_secs(1234.5678).as_secs() - 1234.5678).abs() < 1e-9);
        assert_eq!(Time::from_secs(f64::NAN), Time::default());
    }

    #[test]
    fn a_cut_message_names_its_field() {
        let image = Image {
            header: header(),
            height: 1,
            width: 4,
            encoding: "mono8".into(),
            step: 4,
            data: vec![0; 4],
            ..Image::default()
        };
        let b = image.to_cdr();
        let Err(CdrError::Truncated { field, .. }) = Image::from_cdr(&b[..b.len() - 2]) else {
            panic!("a cut image read")
        };
        assert_eq!(field, "data");
    }
}
