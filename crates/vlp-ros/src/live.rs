//! Live ROS 2 over Zenoh: `ros2-client`'s Zenoh backend, which speaks the
//! wire format of `rmw_zenoh` (ROS 2 Jazzy and later): key expressions
//! `<domain>/<topic>/<type>/<type hash>`, liveliness tokens for the ROS
//! graph, CDR payloads. No ROS installation is needed.
//!
//! Messages are encoded by this crate's own CDR codec ([`crate::cdr`]) and
//! handed to the middleware as they are. A limitation of `ros2-client`
//! 0.12 (its ADR-0007): it knows the REP-2016 type hash of only a few
//! types and puts a placeholder in the keys of the others, so C++
//! `rmw_zenoh` subscribers, which listen on their exact hash, do not yet
//! receive vlp's topics; subscribers here listen on any hash, so vlp
//! receives from every publisher.

use std::marker::PhantomData;

use ros2_client::zenoh::{Node, Publisher, Server, Subscription};
use ros2_client::{Context, ContextOptions, MessageTypeName, Name, NodeName, NodeOptions, QosProfile, ServiceTypeName};
use serde::{Deserialize, Serialize};

use crate::msg::{Header, Image, Message, PoseWithCovarianceStamped, Time};

/// What went wrong on the ROS 2 side.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The Zenoh session or a ROS entity could not be made.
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
}

impl Connection {
    fn config(&self) -> Result<Option<zenoh::Config>, LiveError> {
        if self.connect.is_empty() && self.listen.is_empty() {
            return Ok(None);
        }
        let mut c = zenoh::Config::default();
        let json = |v: &[String]| format!("[{}]", v.iter().map(|e| format!("{e:?}")).collect::<Vec<_>>().join(","));
        let mut set = |key: &str, value: &str| {
            c.insert_json5(key, value)
                .map_err(|e| setup(format!("zenoh setting {key} = {value}"))(e.to_string()))
        };
        set("mode", "\"peer\"")?;
        // Explicit endpoints: no multicast discovery, no gossip (nothing
        // is sent anywhere the endpoints do not name).
        set("scouting/multicast/enabled", "false")?;
        set("scouting/gossip/enabled", "false")?;
        set("connect/endpoints", &json(&self.connect))?;
        set("listen/endpoints", &json(&self.listen))?;
        Ok(Some(c))
    }

    /// Opens the Zenoh session and a node `name` in `namespace`.
    pub fn node(&self, namespace: &str, name: &str) -> Result<Node, LiveError> {
        let mut options = ContextOptions::new().domain_id(self.domain_id);
        if let Some(c) = self.config()? {
            options = options.zenoh_config(c);
        }
        let context = Context::with_options(options).map_err(|e| setup("zenoh session")(e.to_string()))?;
        let node_name = NodeName::new(namespace, name)
            .map_err(|e| setup(format!("node name {namespace}/{name}"))(e.to_string()))?;
        context
            .new_node(node_name, NodeOptions::new().enable_rosout(false))
            .map_err(|e| setup(format!("node {name}"))(e.to_string()))
    }
}

/// A topic name, validated (`/vlp/pose` or `vlp/pose`).
fn topic_name(topic: &str) -> Result<Name, LiveError> {
    let t = topic.trim_start_matches('/');
    let (ns, base) = match t.rsplit_once('/') {
        Some((ns, base)) => (format!("/{ns}"), base),
        None => ("/".to_owned(), t),
    };
    Name::new(&ns, base).map_err(|e| setup(format!("topic name {topic}"))(e.to_string()))
}

/// `package/msg/Type` as the middleware names it.
fn type_name<M: Message>() -> MessageTypeName {
    let package = M::TYPE.split('/').next().unwrap_or_default();
    let name = M::TYPE.rsplit('/').next().unwrap_or_default();
    MessageTypeName::new(package, name)
}

/// A payload this crate has encoded, passed through the middleware's
/// serde-based CDR writer unchanged: that writer puts the encapsulation
/// header in front and writes `serialize_bytes` as the bare bytes.
struct Encoded(Vec<u8>);

impl Serialize for Encoded {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(self.0.get(4..).unwrap_or_default())
    }
}

/// A publisher of `M` on one topic.
pub struct RosPublisher<M: Message> {
    topic: String,
    inner: Publisher<Encoded>,
    _m: PhantomData<fn(&M)>,
}

impl<M: Message> RosPublisher<M> {
    /// Advertises `topic` on `node`.
    pub fn new(node: &Node, topic: &str) -> Result<Self, LiveError> {
        let t = node.create_topic(&topic_name(topic)?, type_name::<M>(), &QosProfile::publisher_default());
        let inner = node
            .create_publisher::<Encoded>(&t, None)
            .map_err(|e| setup(format!("publisher {topic}"))(e.to_string()))?;
        Ok(Self {
            topic: topic.to_owned(),
            inner,
            _m: PhantomData,
        })
    }

    /// Sends one message.
    pub fn publish(&self, msg: &M) -> Result<(), LiveError> {
        self.inner
            .publish(Encoded(msg.to_cdr()))
            .map_err(|e| LiveError::Transport {
                topic: self.topic.clone(),
                message: e.to_string(),
            })
    }

    /// Subscribers seen on the topic.
    pub fn subscribers(&self, node: &Node) -> usize {
        self.inner.get_subscription_count(node)
    }
}

#[derive(Deserialize)]
struct WireTime {
    sec: i32,
    nanosec: u32,
}

#[derive(Deserialize)]
struct WireHeader {
    stamp: WireTime,
    frame_id: String,
}

#[derive(Deserialize)]
struct WireImage {
    header: WireHeader,
    height: u32,
    width: u32,
    encoding: String,
    is_bigendian: u8,
    step: u32,
    data: Vec<u8>,
}

/// A subscription to a `sensor_msgs/msg/Image` topic.
pub struct ImageSubscription {
    topic: String,
    inner: Subscription<WireImage>,
}

impl ImageSubscription {
    /// Subscribes to `topic` on `node` (from publishers of any type hash).
    pub fn new(node: &Node, topic: &str) -> Result<Self, LiveError> {
        let t = node.create_topic(&topic_name(topic)?, type_name::<Image>(), &QosProfile::default());
        let inner = node
            .create_subscription::<WireImage>(&t, None)
            .map_err(|e| setup(format!("subscription {topic}"))(e.to_string()))?;
        Ok(Self {
            topic: topic.to_owned(),
            inner,
        })
    }

    /// The next image if one has arrived; `Err` for one that does not
    /// decode (the subscription goes on).
    pub fn try_take(&self) -> Result<Option<Image>, LiveError> {
        match self.inner.try_take() {
            Ok(Some((m, _))) => Ok(Some(Image {
                header: Header {
                    stamp: Time {
                        sec: m.header.stamp.sec,
                        nanosec: m.header.stamp.nanosec,
                    },
                    frame_id: m.header.frame_id,
                },
                height: m.height,
                width: m.width,
                encoding: m.encoding,
                is_bigendian: m.is_bigendian,
                step: m.step,
                data: m.data,
            })),
            Ok(None) => Ok(None),
            Err(e) => Err(LiveError::Transport {
                topic: self.topic.clone(),
                message: e.to_string(),
            }),
        }
    }
}

/// The seed's location request: `vlp_msgs/srv/GetPose` (an empty request;
/// the response is the latest pose, whether it is current, and why not).
/// The service definition ships in `ros/vlp_msgs` for ROS 2 clients.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, Default)]
pub struct GetPoseRequest {
    // An empty request is one byte on the wire (the IDL's placeholder).
    structure_needs_at_least_one_member: u8,
}

/// The service's response, encoded by this crate.
pub struct GetPoseResponse {
    /// A pose is known and current.
    pub ok: bool,
    /// The latest pose (zeros with `ok` false).
    pub pose: PoseWithCovarianceStamped,
    /// Why there is no current pose, or empty.
    pub message: String,
}

impl GetPoseResponse {
    fn encode(&self) -> Vec<u8> {
        let mut w = crate::cdr::CdrWriter::new();
        w.bool(self.ok);
        // The pose's fields follow as its own encoding does, aligned from
        // the start of the payload like everything else.
        self.pose.write(&mut w);
        w.string(&self.message);
        w.finish()
    }
}

/// A server of `vlp_msgs/srv/GetPose`.
pub struct PoseServer {
    name: String,
    inner: Server<GetPoseRequest, Encoded>,
}

impl PoseServer {
    /// Offers the service `name` on `node`.
    pub fn new(node: &Node, name: &str) -> Result<Self, LiveError> {
        let inner = node
            .create_server::<GetPoseRequest, Encoded>(&topic_name(name)?, &ServiceTypeName::new("vlp_msgs", "GetPose"))
            .map_err(|e| setup(format!("service {name}"))(e.to_string()))?;
        Ok(Self {
            name: name.to_owned(),
            inner,
        })
    }

    /// Answers every waiting request with `answer()`: how many were
    /// answered, and the requests that could not be (a malformed request
    /// from some peer is reported, never the end of the server).
    pub fn serve(&self, answer: impl Fn() -> GetPoseResponse) -> (usize, Vec<LiveError>) {
        let (mut served, mut errors) = (0, Vec::new());
        let error = |message: String| LiveError::Transport {
            topic: self.name.clone(),
            message,
        };
        loop {
            match self.inner.try_receive_request() {
                Ok(Some((id, _))) => match self.inner.send_response(id, Encoded(answer().encode())) {
                    Ok(()) => served += 1,
                    Err(e) => errors.push(error(e.to_string())),
                },
                Ok(None) => return (served, errors),
                Err(e) => errors.push(error(format!("a request that cannot be read: {e}"))),
            }
            if errors.len() > 64 {
                return (served, errors);
            }
        }
    }
}
