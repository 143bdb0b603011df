//! Live ROS 2 without a ROS installation, over either middleware ROS 2
//! ships: Zenoh in the wire format of `rmw_zenoh` (ROS 2 Jazzy and later,
//! [`Middleware::Zenoh`], the default) or DDS as `rmw_fastrtps` and
//! `rmw_cyclonedds` speak it ([`Middleware::Dds`], feature `dds`).
//!
//! Both carry the same CDR payloads ([`crate::msg`]). The nodes, their
//! graph presence and their parameter services come from `ros2-client`;
//! see each backend for what it adds:
//! - Zenoh: data on `<domain>/<name>/<type>/<type hash>`, a liveliness
//!   token per node and entity under `@ros2_lv` for the ROS graph, payloads
//!   with `rmw_zenoh`'s attachment (sequence number, source time, gid).
//!   vlp's publishers, subscriptions and its service are its own, on the
//!   same Zenoh session and node: `ros2-client` 0.12 puts a placeholder
//!   where a REP-2016 type hash belongs for most types, and a C++ node only
//!   hears keys with the exact hash. Here every key and token carries the
//!   hash computed from the message's definition ([`crate::typehash`]).
//!   Subscriptions listen on any hash (and on both `Image` and
//!   `CompressedImage`), so vlp hears every publisher.
//! - DDS: topics `rt/<name>` of type `pkg::msg::dds_::Type_`, services on
//!   `rq/<name>Request` and `rr/<name>Reply`, the node's endpoints listed on
//!   `ros_discovery_info`. Image topics carry `sensor_msgs/Image`, or
//!   `CompressedImage` when their name ends in `/compressed` (a DDS topic
//!   has one type; image_transport's naming).

use ros2_client::NodeOptions;

pub use crate::param::{Param, Settable};

use crate::msg::{CompressedImage, Image, Message};
use crate::typehash;

#[cfg(feature = "dds")]
mod over_dds;
mod over_zenoh;

/// What went wrong on the ROS 2 side.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The middleware's session or a ROS entity could not be made.
    #[error("{what}: {message}")]
    Setup {
        /// What was being made.
        what: String,
        /// The middleware's message.
        message: String,
    },
    /// A message could not be sent or taken.
    #[error("{topic}: {message}")]
    Transport {
        /// The topic or service.
        topic: String,
        /// The middleware's message.
        message: String,
    },
}

fn setup(what: impl Into<String>) -> impl FnOnce(String) -> LiveError {
    let what = what.into();
    move |message| LiveError::Setup { what, message }
}

/// How to reach the robot's ROS 2 graph.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Connection {
    /// The ROS domain id (`ROS_DOMAIN_ID`).
    pub domain_id: u16,
    /// Zenoh endpoints to connect to (a router, `tcp/192.168.1.10:7447`, or
    /// a peer). Empty with `listen` empty: the session is configured as
    /// `rmw_zenoh` configures its own, from `ZENOH_SESSION_CONFIG_URI` and
    /// `ZENOH_CONFIG_OVERRIDE` (by default a peer that connects to the
    /// router at `tcp/localhost:7447`).
    pub connect: Vec<String>,
    /// Zenoh endpoints to listen on (peers connect here).
    pub listen: Vec<String>,
    /// Zenoh (`rmw_zenoh`) or DDS (`rmw_fastrtps`, `rmw_cyclonedds`).
    pub middleware: Middleware,
}

/// The ROS 2 middleware the nodes speak.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Middleware {
    /// `rmw_zenoh`'s keys over a Zenoh session (the default).
    #[default]
    Zenoh,
    /// DDS (RTPS over UDP), as `rmw_fastrtps_cpp` and `rmw_cyclonedds_cpp`
    /// speak it; needs the `dds` feature.
    Dds(DdsOptions),
}

/// How the DDS participant reaches others.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DdsOptions {
    /// The local interfaces' addresses that discovery and data use (empty:
    /// all). `127.0.0.1` alone keeps everything on this machine, as
    /// `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` does.
    pub interfaces: Vec<std::net::IpAddr>,
    /// How service requests and replies are matched.
    pub services: ServiceStyle,
}

/// The two ways ROS 2's DDS middlewares match a service reply to its
/// request: a peer only understands its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ServiceStyle {
    /// The related sample identity in the reply's inline QoS
    /// (`rmw_fastrtps_cpp`, ROS 2's default middleware).
    #[default]
    FastDds,
    /// A 16-byte header (client id, sequence number) before the payload
    /// (`rmw_cyclonedds_cpp`).
    Cyclone,
}

impl Param {
    /// The value as vlp's type, `None` for the types vlp does not use.
    pub(crate) fn from_ros(value: &ros2_client::ParameterValue) -> Option<Self> {
        use ros2_client::ParameterValue as V;
        Some(match value {
            V::Boolean(b) => Self::Bool(*b),
            V::Integer(i) => Self::Integer(*i),
            V::Double(d) => Self::Double(*d),
            V::String(s) => Self::Text(s.clone()),
            V::DoubleArray(a) => Self::DoubleArray(a.clone()),
            V::StringArray(a) => Self::TextArray(a.clone()),
            _ => return None,
        })
    }

    pub(crate) fn to_ros(&self) -> ros2_client::ParameterValue {
        use ros2_client::ParameterValue as V;
        match self {
            Self::Bool(b) => V::Boolean(*b),
            Self::Integer(i) => V::Integer(*i),
            Self::Double(d) => V::Double(*d),
            Self::Text(s) => V::String(s.clone()),
            Self::DoubleArray(a) => V::DoubleArray(a.clone()),
            Self::TextArray(a) => V::StringArray(a.clone()),
        }
    }
}

/// `pkg/msg/Type` as DDS names it: `pkg::msg::dds_::Type_`.
fn dds_name(type_name: &str) -> String {
    let mut parts: Vec<&str> = type_name.split('/').collect();
    let last = parts.pop().unwrap_or_default();
    format!("{}::dds_::{last}_", parts.join("::"))
}

fn hash_of<M: Message>() -> Result<String, LiveError> {
    typehash::message_hash(M::TYPE, M::DEFINITION)
        .map_err(|e| setup(format!("type hash of {}", M::TYPE))(e.to_string()))
}

/// An image from the camera topic.
#[derive(Debug, Clone)]
pub enum LiveImage {
    /// `sensor_msgs/Image`.
    Raw(Image),
    /// `sensor_msgs/CompressedImage` (PNG or JPEG).
    Compressed(CompressedImage),
}

impl LiveImage {
    /// The header stamp, seconds.
    pub fn stamp_s(&self) -> f64 {
        match self {
            Self::Raw(m) => m.header.stamp.as_secs(),
            Self::Compressed(m) => m.header.stamp.as_secs(),
        }
    }

    /// The header's frame id (the camera's optical frame).
    pub fn frame_id(&self) -> &String {
        match self {
            Self::Raw(m) => &m.header.frame_id,
            Self::Compressed(m) => &m.header.frame_id,
        }
    }

    /// The frame it carries.
    pub fn to_frame(&self) -> Result<vlp_core::Frame, crate::ImageMsgError> {
        self.to_frame_with(&vlp_io::ReadLimits::default())
    }

    /// The frame it carries, within `limits` (the camera's size: a message
    /// claiming another is refused before its pixels are decoded).
    pub fn to_frame_with(&self, limits: &vlp_io::ReadLimits) -> Result<vlp_core::Frame, crate::ImageMsgError> {
        match self {
            Self::Raw(m) => crate::frame_from_image_with(m, limits),
            Self::Compressed(m) => crate::frame_from_compressed_with(m, limits),
        }
    }
}

/// A transport error on `topic`.
fn transport(topic: &str, message: String) -> LiveError {
    LiveError::Transport {
        topic: topic.to_owned(),
        message,
    }
}

pub use crate::results::GetPoseResponse;

fn setup_err(what: &str, message: impl std::fmt::Display) -> LiveError {
    setup(what)(message.to_string())
}

/// The options of a node that shows `parameters` (see
/// [`RosContext::node_with_parameters`]).
fn node_options(parameters: &[(String, Param)], settable: &[Settable]) -> NodeOptions {
    let mut options = NodeOptions::new().enable_rosout(false);
    for (key, value) in parameters {
        options = options.declare_parameter(key, value.to_ros());
    }
    // The validator also sees the declared values as the node is made:
    // those pass, any other value for a read-only one is refused. The
    // store itself refuses a change of type.
    let fixed: Vec<(String, ros2_client::ParameterValue)> = parameters
        .iter()
        .filter(|(k, _)| !settable.iter().any(|s| s.name == k))
        .map(|(k, v)| (k.clone(), v.to_ros()))
        .collect();
    let checks: Vec<Settable> = settable.to_vec();
    options = options.parameter_validator(Box::new(move |name, value| {
        if let Some(s) = checks.iter().find(|s| s.name == name) {
            return match Param::from_ros(value) {
                Some(p) => (s.check)(&p).map_err(|why| format!("{name}: {why}")),
                None => Err(format!("{name}: a value of a type vlp does not use")),
            };
        }
        match fixed.iter().find(|(k, _)| k == name) {
            Some((_, v)) if v != value => Err(format!("{name} is read-only: restart the node with the new value")),
            _ => Ok(()),
        }
    }));
    options
}

/// `name` resolved against `namespace` (absolute names are kept), checked
/// to be a ROS name.
fn resolve_name(namespace: &str, name: &str) -> Result<String, LiveError> {
    let full = if name.starts_with('/') {
        name.to_owned()
    } else {
        format!("{}/{name}", namespace.trim_end_matches('/'))
    };
    let ok = full.len() > 1
        && !full.ends_with('/')
        && !full.contains("//")
        && full[1..].split('/').all(|part| {
            part.chars().next().is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
                && part.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        });
    if ok {
        Ok(full)
    } else {
        Err(setup(format!("name {name}"))(
            "a ROS name is /-separated parts of letters, digits and _, each not starting with a digit".into(),
        ))
    }
}

impl Connection {
    /// Opens the middleware's session, for one or more nodes.
    pub fn open(&self) -> Result<RosContext, LiveError> {
        match &self.middleware {
            Middleware::Zenoh => over_zenoh::open(self).map(|c| RosContext(Ctx::Zenoh(c))),
            Middleware::Dds(options) => {
                if !self.connect.is_empty() || !self.listen.is_empty() {
                    return Err(setup_err(
                        "DDS participant",
                        "connect and listen endpoints are Zenoh's; DDS finds its peers by discovery \
                         (restrict it to interfaces instead)",
                    ));
                }
                #[cfg(feature = "dds")]
                {
                    over_dds::open(self.domain_id, options).map(|c| RosContext(Ctx::Dds(c)))
                }
                #[cfg(not(feature = "dds"))]
                {
                    let _ = options;
                    Err(setup_err(
                        "DDS participant",
                        "this build has no DDS (build with the ros2-dds feature)",
                    ))
                }
            }
        }
    }

    /// Opens the session and a node `name` in `namespace`.
    pub fn node(&self, namespace: &str, name: &str) -> Result<RosNode, LiveError> {
        self.open()?.node(namespace, name)
    }
}

#[derive(Clone)]
// One per node or endpoint, made once: the size of the larger backend's
// state costs nothing worth a box.
#[allow(clippy::large_enum_variant)]
enum Ctx {
    Zenoh(over_zenoh::RosContext),
    #[cfg(feature = "dds")]
    Dds(over_dds::Context),
}

/// A middleware session holding nodes. Nodes of one process share it, and
/// what one publishes reaches the others' subscriptions inside the process.
#[derive(Clone)]
pub struct RosContext(Ctx);

impl RosContext {
    /// A node `name` in `namespace`.
    pub fn node(&self, namespace: &str, name: &str) -> Result<RosNode, LiveError> {
        self.node_with_parameters(namespace, name, &[], &[])
    }

    /// A node `name` in `namespace` that shows `parameters` through the
    /// ROS 2 parameter services (`ros2 param list`, `get`, `describe`,
    /// `set`). Those named in `settable` may be set while the node runs
    /// (the same type, a value their check passes; read the current one
    /// with [`RosNode::parameter`]); the others are read-only: a request to
    /// set one is refused with the reason, as they are fixed at start.
    /// Call [`RosNode::spin_parameters`] from the node's loop.
    pub fn node_with_parameters(
        &self,
        namespace: &str,
        name: &str,
        parameters: &[(String, Param)],
        settable: &[Settable],
    ) -> Result<RosNode, LiveError> {
        Ok(RosNode(match &self.0 {
            Ctx::Zenoh(c) => NodeImpl::Zenoh(c.node_with_parameters(namespace, name, parameters, settable)?),
            #[cfg(feature = "dds")]
            Ctx::Dds(c) => NodeImpl::Dds(c.node(namespace, name, parameters, settable)?),
        }))
    }
}

// One per node or endpoint, made once: the size of the larger backend's
// state costs nothing worth a box.
#[allow(clippy::large_enum_variant)]
enum NodeImpl {
    Zenoh(over_zenoh::RosNode),
    #[cfg(feature = "dds")]
    Dds(over_dds::Node),
}

/// A ROS 2 node.
pub struct RosNode(NodeImpl);

impl RosNode {
    /// The node's fully qualified name.
    pub fn fully_qualified_name(&self) -> String {
        match &self.0 {
            NodeImpl::Zenoh(n) => n.fully_qualified_name(),
            #[cfg(feature = "dds")]
            NodeImpl::Dds(n) => n.fully_qualified_name(),
        }
    }

    /// A name resolved against the node's namespace (absolute names are
    /// kept), checked to be a ROS name.
    pub fn resolve(&self, name: &str) -> Result<String, LiveError> {
        match &self.0 {
            NodeImpl::Zenoh(n) => resolve_name(n.namespace(), name),
            #[cfg(feature = "dds")]
            NodeImpl::Dds(n) => resolve_name(n.namespace(), name),
        }
    }

    /// A parameter's current value (after any `ros2 param set`).
    pub fn parameter(&self, name: &str) -> Option<Param> {
        match &self.0 {
            NodeImpl::Zenoh(n) => n.parameter(name),
            #[cfg(feature = "dds")]
            NodeImpl::Dds(n) => n.parameter(name),
        }
    }

    /// Answers the parameter requests waiting (never blocks; over DDS a
    /// thread of the node's own answers them, and this does nothing).
    pub fn spin_parameters(&self) {
        match &self.0 {
            NodeImpl::Zenoh(n) => n.spin_parameters(),
            #[cfg(feature = "dds")]
            NodeImpl::Dds(_) => {}
        }
    }

    /// Subscriptions the graph shows on `topic` (resolved).
    pub fn subscribers(&self, topic: &str) -> usize {
        let Ok(topic) = self.resolve(topic) else { return 0 };
        match &self.0 {
            NodeImpl::Zenoh(n) => n.subscribers(&topic),
            #[cfg(feature = "dds")]
            NodeImpl::Dds(n) => n.subscribers(&topic),
        }
    }
}

/// A publisher of `M` on one topic.
pub struct RosPublisher<M: Message + 'static>(PubImpl<M>);

// One per node or endpoint, made once: the size of the larger backend's
// state costs nothing worth a box.
#[allow(clippy::large_enum_variant)]
enum PubImpl<M: Message + 'static> {
    Zenoh(over_zenoh::RosPublisher<M>),
    #[cfg(feature = "dds")]
    Dds(over_dds::Publisher<M>),
}

impl<M: Message + 'static> RosPublisher<M> {
    /// Advertises `topic` on `node`.
    pub fn new(node: &RosNode, topic: &str) -> Result<Self, LiveError> {
        let name = node.resolve(topic)?;
        Ok(Self(match &node.0 {
            NodeImpl::Zenoh(n) => PubImpl::Zenoh(over_zenoh::RosPublisher::new(n, &name)?),
            #[cfg(feature = "dds")]
            NodeImpl::Dds(n) => PubImpl::Dds(over_dds::Publisher::new(n, &name)?),
        }))
    }

    /// Where the data goes: the Zenoh key (`<domain>/<topic>/<type>/<hash>`)
    /// or the DDS topic (`rt/<topic>`).
    pub fn key(&self) -> &str {
        match &self.0 {
            PubImpl::Zenoh(p) => p.key(),
            #[cfg(feature = "dds")]
            PubImpl::Dds(p) => p.key(),
        }
    }

    /// Sends one message.
    pub fn publish(&self, msg: &M) -> Result<(), LiveError> {
        match &self.0 {
            PubImpl::Zenoh(p) => p.publish(msg),
            #[cfg(feature = "dds")]
            PubImpl::Dds(p) => p.publish(msg),
        }
    }
}

/// A subscription to an image topic: `sensor_msgs/Image` or
/// `sensor_msgs/CompressedImage`. Only the newest image is kept: a locator
/// that falls behind takes the latest frame, not a queue of old ones.
pub struct ImageSubscription(ImagesImpl);

// One per node or endpoint, made once: the size of the larger backend's
// state costs nothing worth a box.
#[allow(clippy::large_enum_variant)]
enum ImagesImpl {
    Zenoh(over_zenoh::ImageSubscription),
    #[cfg(feature = "dds")]
    Dds(over_dds::ImageSubscription),
}

impl ImageSubscription {
    /// Subscribes to `topic` on `node`.
    pub fn new(node: &RosNode, topic: &str) -> Result<Self, LiveError> {
        let name = node.resolve(topic)?;
        Ok(Self(match &node.0 {
            NodeImpl::Zenoh(n) => ImagesImpl::Zenoh(over_zenoh::ImageSubscription::new(n, &name)?),
            #[cfg(feature = "dds")]
            NodeImpl::Dds(n) => ImagesImpl::Dds(over_dds::ImageSubscription::new(n, &name)?),
        }))
    }

    /// The newest image if one has arrived since the last call; `Err` for
    /// one that does not decode or is of another type (the subscription
    /// goes on).
    pub fn try_take(&self) -> Result<Option<LiveImage>, LiveError> {
        match &self.0 {
            ImagesImpl::Zenoh(s) => s.try_take(),
            #[cfg(feature = "dds")]
            ImagesImpl::Dds(s) => s.try_take(),
        }
    }
}

/// A subscription to a topic of one message type, keeping the last
/// `depth` messages (the oldest are dropped when the reader falls behind,
/// never the session blocked).
pub struct RosSubscription<M: Message + 'static>(SubImpl<M>);

// One per node or endpoint, made once: the size of the larger backend's
// state costs nothing worth a box.
#[allow(clippy::large_enum_variant)]
enum SubImpl<M: Message + 'static> {
    Zenoh(over_zenoh::RosSubscription<M>),
    #[cfg(feature = "dds")]
    Dds(over_dds::Subscription<M>),
}

impl<M: Message + 'static> RosSubscription<M> {
    /// Subscribes to `topic` on `node`.
    pub fn new(node: &RosNode, topic: &str, depth: usize) -> Result<Self, LiveError> {
        let name = node.resolve(topic)?;
        Ok(Self(match &node.0 {
            NodeImpl::Zenoh(n) => SubImpl::Zenoh(over_zenoh::RosSubscription::new(n, &name, depth)?),
            #[cfg(feature = "dds")]
            NodeImpl::Dds(n) => SubImpl::Dds(over_dds::Subscription::new(n, &name, depth)?),
        }))
    }

    /// The oldest message waiting, if any; `Err` for one that does not
    /// decode (the subscription goes on).
    pub fn try_take(&self) -> Result<Option<M>, LiveError> {
        match &self.0 {
            SubImpl::Zenoh(s) => s.try_take(),
            #[cfg(feature = "dds")]
            SubImpl::Dds(s) => s.try_take(),
        }
    }
}

/// A flood of bad requests is cut off at this many errors a call to
/// `serve`; the rest wait for the next call.
const MAX_SERVE_ERRORS: usize = 64;

/// The loop of both backends' `serve`: takes requests from `next` (`None`
/// when none waits, `Some(Err(why))` for one that cannot be answered)
/// and answers each with `reply`, until none waits or
/// [`MAX_SERVE_ERRORS`] requests have failed. How many were answered,
/// and each failure as `error` words it.
fn serve_each<R>(
    mut next: impl FnMut() -> Option<Result<R, String>>,
    mut reply: impl FnMut(R) -> Result<(), String>,
    error: impl Fn(String) -> LiveError,
) -> (usize, Vec<LiveError>) {
    let (mut served, mut errors) = (0, Vec::new());
    while errors.len() < MAX_SERVE_ERRORS {
        let Some(request) = next() else { break };
        match request.and_then(&mut reply) {
            Ok(()) => served += 1,
            Err(why) => errors.push(error(why)),
        }
    }
    (served, errors)
}

/// A server of `vlp_msgs/srv/GetPose`.
pub struct PoseServer(ServerImpl);

// One per node or endpoint, made once: the size of the larger backend's
// state costs nothing worth a box.
#[allow(clippy::large_enum_variant)]
enum ServerImpl {
    Zenoh(over_zenoh::PoseServer),
    #[cfg(feature = "dds")]
    Dds(over_dds::PoseServer),
}

impl PoseServer {
    /// Offers the service `name` on `node`.
    pub fn new(node: &RosNode, name: &str) -> Result<Self, LiveError> {
        let name = node.resolve(name)?;
        Ok(Self(match &node.0 {
            NodeImpl::Zenoh(n) => ServerImpl::Zenoh(over_zenoh::PoseServer::new(n, &name)?),
            #[cfg(feature = "dds")]
            NodeImpl::Dds(n) => ServerImpl::Dds(over_dds::PoseServer::new(n, &name)?),
        }))
    }

    /// Answers every waiting request with `answer()`: how many were
    /// answered, and the requests that could not be (a malformed request
    /// from some peer is reported, never the end of the server).
    pub fn serve(&self, answer: impl Fn() -> GetPoseResponse) -> (usize, Vec<LiveError>) {
        match &self.0 {
            ServerImpl::Zenoh(s) => s.serve(answer),
            #[cfg(feature = "dds")]
            ServerImpl::Dds(s) => s.serve(answer),
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    #[test]
    fn a_flood_of_bad_requests_is_cut_off_and_the_rest_wait() {
        // 100 requests waiting, every third one good.
        let mut waiting: std::collections::VecDeque<usize> = (0..100).collect();
        let (mut replies, error) = (0, |why: String| transport("/vlp/get_pose", why));
        let mut next = || {
            waiting.pop_front().map(|i| {
                if i % 3 == 0 {
                    Ok(i)
                } else {
                    Err(format!("request {i} is bad"))
                }
            })
        };
        let reply = |_| {
            replies += 1;
            Ok(())
        };
        let (served, errors) = serve_each(&mut next, reply, error);
        assert_eq!(errors.len(), MAX_SERVE_ERRORS);
        // The 64th bad request is number 95 (two in each three from 0).
        assert!(errors[63].to_string().contains("request 95 is bad"), "{}", errors[63]);
        assert_eq!((served, replies), (32, 32));
        assert_eq!(waiting.len(), 4, "the requests after the cut wait for the next call");
        // A reply that fails counts as an error too; an empty queue ends it.
        let mut two = vec![Ok(1), Ok(2)].into_iter();
        let (served, errors) = serve_each(
            || two.next(),
            |i| if i == 2 { Err("gone".into()) } else { Ok(()) },
            error,
        );
        assert_eq!((served, errors.len()), (1, 1));
        assert!(errors[0].to_string().contains("gone"));
    }

    #[test]
    fn names_resolve_against_the_namespace() {
        assert_eq!(resolve_name("/", "vlp/pose").unwrap(), "/vlp/pose");
        assert_eq!(resolve_name("/robot1", "vlp/pose").unwrap(), "/robot1/vlp/pose");
        assert_eq!(resolve_name("/robot1", "/tf").unwrap(), "/tf");
        for bad in ["/", "/vlp/", "//tf", "/1abc", "/a-b"] {
            assert!(resolve_name("/", bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn dds_without_the_feature_or_with_endpoints_is_refused() {
        let c = Connection {
            connect: vec!["tcp/127.0.0.1:7447".into()],
            middleware: Middleware::Dds(DdsOptions::default()),
            ..Connection::default()
        };
        let err = c.open().err().expect("refused").to_string();
        assert!(err.contains("Zenoh's"), "{err}");
    }
}
