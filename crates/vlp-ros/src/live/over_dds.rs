//! The DDS backend: `ros2-client`'s DDS node (RustDDS), so that the node,
//! its endpoints (on `ros_discovery_info`) and its parameter services are
//! those a ROS 2 DDS middleware shows.
//!
//! `ros2-client` frames payloads through serde. vlp's messages are its own
//! CDR ([`crate::msg`]), so they cross serde here as [`RawCdr`]: the bytes
//! after the encapsulation header, one `u8` each (CDR has no padding for
//! them, and a reader counts alignment from the same origin). Images, the
//! only large messages, go as [`ImageWire`] and [`CompressedWire`], whose
//! pixel data crosses as one `sequence<octet>`.
//!
//! Payloads are read as little-endian CDR, as every ROS 2 middleware on
//! little-endian hosts writes them.

use std::any::Any;
use std::marker::PhantomData;
use std::sync::Mutex;

use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::dds::{self as r2, ServiceMapping};
use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::{MessageTypeName, Name, NodeName, QosProfile, ServiceTypeName};
use serde::de::{SeqAccess, Visitor};
use serde::ser::SerializeTuple;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::{DdsOptions, GetPoseResponse, LiveError, LiveImage, Param, ServiceStyle, Settable, setup_err, transport};
use crate::msg::{CompressedImage, Header, Image, Message, Time, get_pose};

/// A DDS participant holding nodes.
#[derive(Clone)]
pub(super) struct Context {
    context: r2::Context,
    services: ServiceMapping,
}

/// Opens the DDS participant of `domain_id`.
pub(super) fn open(domain_id: u16, options: &DdsOptions) -> Result<Context, LiveError> {
    let mut builder = DomainParticipantBuilder::new(domain_id);
    if !options.interfaces.is_empty() {
        builder = builder.with_only_networks(options.interfaces.to_vec());
    }
    let participant = builder
        .build()
        .map_err(|e| setup_err(&format!("DDS participant in domain {domain_id}"), e))?;
    let context =
        r2::Context::from_domain_participant(participant).map_err(|e| setup_err("ROS 2 context over DDS", e))?;
    Ok(Context {
        context,
        services: match options.services {
            ServiceStyle::FastDds => ServiceMapping::Enhanced,
            ServiceStyle::Cyclone => ServiceMapping::Cyclone,
        },
    })
}

impl Context {
    /// A node with `parameters` (see `RosContext::node_with_parameters`);
    /// its parameter services run on a thread of its own.
    pub(super) fn node(
        &self,
        namespace: &str,
        name: &str,
        parameters: &[(String, Param)],
        settable: &[Settable],
    ) -> Result<Node, LiveError> {
        let what = format!("node {namespace}/{name}");
        let node_name = NodeName::new(namespace, name).map_err(|e| setup_err(&what, e))?;
        let options = super::node_options(parameters, settable);
        let mut node = self
            .context
            .new_node(node_name.clone(), options)
            .map_err(|e| setup_err(&what, e))?;
        let spinner = node.spinner().map_err(|e| setup_err(&what, e))?;
        // The spinner answers parameter requests and keeps the graph
        // current; it ends when the node is dropped.
        std::thread::Builder::new()
            .name(format!("dds {name}"))
            .spawn(move || futures::executor::block_on(spinner.spin()))
            .map_err(|e| setup_err(&what, e))?;
        Ok(Node {
            node: Mutex::new(node),
            namespace: node_name.namespace().to_owned(),
            services: self.services,
        })
    }
}

/// A ROS 2 node over DDS.
pub(super) struct Node {
    // `ros2-client` makes endpoints through `&mut Node`.
    node: Mutex<r2::Node>,
    namespace: String,
    services: ServiceMapping,
}

impl Node {
    fn with<T>(&self, f: impl FnOnce(&mut r2::Node) -> T) -> Result<T, LiveError> {
        let mut node = self
            .node
            .lock()
            .map_err(|_| setup_err("DDS node", "a thread failed while it held the node"))?;
        Ok(f(&mut node))
    }

    pub(super) fn fully_qualified_name(&self) -> String {
        self.with(|n| n.fully_qualified_name()).unwrap_or_default()
    }

    pub(super) fn namespace(&self) -> &str {
        &self.namespace
    }

    pub(super) fn parameter(&self, name: &str) -> Option<Param> {
        self.with(|n| n.get_parameter(name))
            .ok()
            .flatten()
            .as_ref()
            .and_then(Param::from_ros)
    }

    pub(super) fn subscribers(&self, topic: &str) -> usize {
        self.with(|n| n.subscription_count(topic)).unwrap_or(0)
    }

    /// The DDS topic of `name` (resolved, absolute) carrying `M`.
    fn topic(&self, name: &str, type_name: &str, qos: &QosProfile) -> Result<r2::rustdds::Topic, LiveError> {
        let ros_name = Name::parse(name).map_err(|e| setup_err(&format!("topic {name}"), format!("{e:?}")))?;
        let (package, ty) = split_type(type_name);
        self.with(|n| n.create_topic(&ros_name, MessageTypeName::new(package, ty), qos))?
            .map_err(|e| setup_err(&format!("topic {name}"), e))
    }
}

/// `pkg/msg/Type` (or `pkg/srv/Type`) as its package and type.
fn split_type(type_name: &str) -> (&str, &str) {
    let package = type_name.split('/').next().unwrap_or_default();
    let ty = type_name.rsplit('/').next().unwrap_or_default();
    (package, ty)
}

/// The ROS 2 default: reliable, volatile, the last 10.
const QOS_DEFAULT: QosProfile = QosProfile::publisher_default()
    .reliability(Reliability::Reliable {
        when_full: WhenFull::DEFAULT,
    })
    .durability(Durability::Volatile)
    .history(History::KeepLast { depth: 10 });

/// `/tf`'s (tf2's broadcasters and listeners): reliable, the last 100.
const QOS_TF: QosProfile = QOS_DEFAULT.history(History::KeepLast { depth: 100 });

/// A message body in CDR, crossing serde untouched.
#[derive(Debug, Clone)]
pub(super) struct RawCdr(Vec<u8>);

impl Serialize for RawCdr {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        // A fixed-length run of octets: CDR writes them as they are.
        let mut t = s.serialize_tuple(self.0.len())?;
        for b in &self.0 {
            t.serialize_element(b)?;
        }
        t.end()
    }
}

impl<'de> Deserialize<'de> for RawCdr {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Octets;
        impl<'de> Visitor<'de> for Octets {
            type Value = RawCdr;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a CDR body")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<RawCdr, A::Error> {
                // Every octet to the end of the payload: the one error a
                // run of octets meets is the end; vlp's reader checks the
                // message's own structure.
                let mut bytes = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1 << 16));
                while let Ok(Some(b)) = seq.next_element::<u8>() {
                    bytes.push(b);
                }
                Ok(RawCdr(bytes))
            }
        }
        d.deserialize_tuple(usize::MAX, Octets)
    }
}

impl ros2_client::Message for RawCdr {}

impl RawCdr {
    fn of<M: Message>(msg: &M) -> Self {
        Self(body(msg.to_cdr()))
    }

    /// The message it holds (little-endian CDR).
    fn decode<M: Message>(self) -> Result<M, crate::CdrError> {
        let mut payload = Vec::with_capacity(self.0.len() + 4);
        payload.extend_from_slice(&[0, 1, 0, 0]);
        payload.extend_from_slice(&self.0);
        M::from_cdr(&payload)
    }
}

/// `sequence<octet>` as one run (serde's bytes are CDR's octet sequence).
mod octets {
    use serde::de::{SeqAccess, Visitor};
    use serde::{Deserializer, Serializer};

    pub(super) fn serialize<S: Serializer>(v: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(v)
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        struct Bytes;
        impl<'de> Visitor<'de> for Bytes {
            type Value = Vec<u8>;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a sequence of octets")
            }
            fn visit_bytes<E>(self, v: &[u8]) -> Result<Vec<u8>, E> {
                Ok(v.to_vec())
            }
            fn visit_byte_buf<E>(self, v: Vec<u8>) -> Result<Vec<u8>, E> {
                Ok(v)
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<u8>, A::Error> {
                let mut v = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1 << 24));
                while let Some(b) = seq.next_element()? {
                    v.push(b);
                }
                Ok(v)
            }
        }
        d.deserialize_byte_buf(Bytes)
    }
}

#[derive(Serialize, Deserialize)]
struct TimeWire {
    sec: i32,
    nanosec: u32,
}

#[derive(Serialize, Deserialize)]
struct HeaderWire {
    stamp: TimeWire,
    frame_id: String,
}

impl From<&Header> for HeaderWire {
    fn from(h: &Header) -> Self {
        Self {
            stamp: TimeWire {
                sec: h.stamp.sec,
                nanosec: h.stamp.nanosec,
            },
            frame_id: h.frame_id.clone(),
        }
    }
}

impl From<HeaderWire> for Header {
    fn from(h: HeaderWire) -> Self {
        Self {
            stamp: Time {
                sec: h.stamp.sec,
                nanosec: h.stamp.nanosec,
            },
            frame_id: h.frame_id,
        }
    }
}

/// `sensor_msgs/Image` on the wire.
#[derive(Serialize, Deserialize)]
pub(super) struct ImageWire {
    header: HeaderWire,
    height: u32,
    width: u32,
    encoding: String,
    is_bigendian: u8,
    step: u32,
    #[serde(with = "octets")]
    data: Vec<u8>,
}

impl ros2_client::Message for ImageWire {}

/// `sensor_msgs/CompressedImage` on the wire.
#[derive(Serialize, Deserialize)]
pub(super) struct CompressedWire {
    header: HeaderWire,
    format: String,
    #[serde(with = "octets")]
    data: Vec<u8>,
}

impl ros2_client::Message for CompressedWire {}

impl From<&Image> for ImageWire {
    fn from(m: &Image) -> Self {
        Self {
            header: (&m.header).into(),
            height: m.height,
            width: m.width,
            encoding: m.encoding.clone(),
            is_bigendian: m.is_bigendian,
            step: m.step,
            data: m.data.clone(),
        }
    }
}

impl From<ImageWire> for Image {
    fn from(m: ImageWire) -> Self {
        Self {
            header: m.header.into(),
            height: m.height,
            width: m.width,
            encoding: m.encoding,
            is_bigendian: m.is_bigendian,
            step: m.step,
            data: m.data,
        }
    }
}

impl From<&CompressedImage> for CompressedWire {
    fn from(m: &CompressedImage) -> Self {
        Self {
            header: (&m.header).into(),
            format: m.format.clone(),
            data: m.data.clone(),
        }
    }
}

impl From<CompressedWire> for CompressedImage {
    fn from(m: CompressedWire) -> Self {
        Self {
            header: m.header.into(),
            format: m.format,
            data: m.data,
        }
    }
}

enum Writer {
    Raw(r2::Publisher<RawCdr>),
    Image(r2::Publisher<ImageWire>),
    Compressed(r2::Publisher<CompressedWire>),
}

/// A publisher of `M` on one topic.
pub(super) struct Publisher<M> {
    topic: String,
    key: String,
    writer: Writer,
    _m: PhantomData<fn(&M)>,
}

impl<M: Message + 'static> Publisher<M> {
    pub(super) fn new(node: &Node, name: &str) -> Result<Self, LiveError> {
        let qos = if name == "/tf" { QOS_TF } else { QOS_DEFAULT };
        let topic = node.topic(name, M::TYPE, &qos)?;
        let what = format!("publisher {name}");
        let err = |e: ros2_client::CreateError| setup_err(&what, e);
        let writer = if M::TYPE == Image::TYPE {
            Writer::Image(node.with(|n| n.create_publisher(&topic, None))?.map_err(err)?)
        } else if M::TYPE == CompressedImage::TYPE {
            Writer::Compressed(node.with(|n| n.create_publisher(&topic, None))?.map_err(err)?)
        } else {
            Writer::Raw(node.with(|n| n.create_publisher(&topic, None))?.map_err(err)?)
        };
        Ok(Self {
            topic: name.to_owned(),
            key: format!("rt{name}"),
            writer,
            _m: PhantomData,
        })
    }

    pub(super) fn key(&self) -> &str {
        &self.key
    }

    pub(super) fn publish(&self, msg: &M) -> Result<(), LiveError> {
        let any: &dyn Any = msg;
        let sent = match (
            &self.writer,
            any.downcast_ref::<Image>(),
            any.downcast_ref::<CompressedImage>(),
        ) {
            (Writer::Image(w), Some(m), _) => w.publish(m.into()).map_err(|e| e.to_string()),
            (Writer::Compressed(w), _, Some(m)) => w.publish(m.into()).map_err(|e| e.to_string()),
            (Writer::Raw(w), _, _) => w.publish(RawCdr::of(msg)).map_err(|e| e.to_string()),
            // `new` chose the writer from the same type.
            _ => Err(format!("{} is not this topic's type", M::TYPE)),
        };
        sent.map_err(|e| transport(&self.topic, e))
    }
}

/// The QoS of a subscription to images: best effort, the newest only
/// (it hears reliable and best-effort cameras alike).
const QOS_IMAGES: QosProfile = QOS_DEFAULT
    .reliability(Reliability::BestEffort)
    .history(History::KeepLast { depth: 1 });

enum ImageReader {
    Raw(r2::Subscription<ImageWire>),
    Compressed(r2::Subscription<CompressedWire>),
}

/// A subscription to an image topic (`CompressedImage` when its name ends
/// in `/compressed`).
pub(super) struct ImageSubscription {
    topic: String,
    reader: ImageReader,
}

impl ImageSubscription {
    pub(super) fn new(node: &Node, name: &str) -> Result<Self, LiveError> {
        let what = format!("subscription {name}");
        let err = |e: ros2_client::CreateError| setup_err(&what, e);
        let reader = if name.ends_with("/compressed") {
            let topic = node.topic(name, CompressedImage::TYPE, &QOS_IMAGES)?;
            ImageReader::Compressed(node.with(|n| n.create_subscription(&topic, None))?.map_err(err)?)
        } else {
            let topic = node.topic(name, Image::TYPE, &QOS_IMAGES)?;
            ImageReader::Raw(node.with(|n| n.create_subscription(&topic, None))?.map_err(err)?)
        };
        Ok(Self {
            topic: name.to_owned(),
            reader,
        })
    }

    pub(super) fn try_take(&self) -> Result<Option<LiveImage>, LiveError> {
        let error = |e: ros2_client::ReadError| transport(&self.topic, e.to_string());
        // The newest of those waiting.
        let mut newest = None;
        loop {
            let next = match &self.reader {
                ImageReader::Raw(r) => r.take().map_err(error)?.map(|(m, _)| LiveImage::Raw(m.into())),
                ImageReader::Compressed(r) => r.take().map_err(error)?.map(|(m, _)| LiveImage::Compressed(m.into())),
            };
            match next {
                Some(image) => newest = Some(image),
                None => return Ok(newest),
            }
        }
    }
}

/// A subscription to a topic of one message type.
pub(super) struct Subscription<M> {
    topic: String,
    reader: r2::Subscription<RawCdr>,
    _m: PhantomData<fn() -> M>,
}

impl<M: Message + 'static> Subscription<M> {
    pub(super) fn new(node: &Node, name: &str, depth: usize) -> Result<Self, LiveError> {
        let depth = depth.max(1);
        let topic = node.topic(name, M::TYPE, &QOS_DEFAULT.history(History::KeepLast { depth }))?;
        let reader = node
            .with(|n| n.create_subscription(&topic, None))?
            .map_err(|e| setup_err(&format!("subscription {name}"), e))?;
        Ok(Self {
            topic: name.to_owned(),
            reader,
            _m: PhantomData,
        })
    }

    pub(super) fn try_take(&self) -> Result<Option<M>, LiveError> {
        let Some((raw, _)) = self.reader.take().map_err(|e| transport(&self.topic, e.to_string()))? else {
            return Ok(None);
        };
        raw.decode()
            .map(Some)
            .map_err(|e| transport(&self.topic, e.to_string()))
    }
}

/// `vlp_msgs/srv/GetPose_Request`: no fields, so the one octet IDL needs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(super) struct GetPoseRequest {
    structure_needs_at_least_one_member: u8,
}

impl ros2_client::Message for GetPoseRequest {}

/// A server of `vlp_msgs/srv/GetPose`.
pub(super) struct PoseServer {
    name: String,
    server: r2::Server<GetPoseRequest, RawCdr>,
}

impl PoseServer {
    pub(super) fn new(node: &Node, name: &str) -> Result<Self, LiveError> {
        let what = format!("service {name}");
        let ros_name = Name::parse(name).map_err(|e| setup_err(&what, format!("{e:?}")))?;
        let (package, ty) = split_type(get_pose::TYPE);
        let ty = ServiceTypeName::new(package, ty);
        let server = node
            .with(|n| n.create_server(node.services, &ros_name, &ty, QOS_DEFAULT, QOS_DEFAULT))?
            .map_err(|e| setup_err(&what, e))?;
        Ok(Self {
            name: name.to_owned(),
            server,
        })
    }

    pub(super) fn serve(&self, answer: impl Fn() -> GetPoseResponse) -> (usize, Vec<LiveError>) {
        super::serve_each(
            || match self.server.receive_request() {
                Ok(None) => None,
                Ok(Some((id, _))) => Some(Ok(id)),
                Err(e) => Some(Err(format!("a request that could not be read: {e}"))),
            },
            |id| {
                self.server
                    .send_response(id, RawCdr(body(answer().encode())))
                    .map_err(|e| e.to_string())
            },
            |message| transport(&self.name, message),
        )
    }
}

/// The CDR body of a payload: the part after the four-byte encapsulation
/// header (what a DDS writer frames itself).
fn body(mut payload: Vec<u8>) -> Vec<u8> {
    payload.drain(..payload.len().min(4));
    payload
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use crate::msg::PoseWithCovarianceStamped;

    #[test]
    fn type_names_split_into_package_and_type() {
        assert_eq!(split_type("sensor_msgs/msg/Image"), ("sensor_msgs", "Image"));
        assert_eq!(split_type("vlp_msgs/srv/GetPose"), ("vlp_msgs", "GetPose"));
    }

    #[test]
    fn raw_cdr_crosses_rustdds_serde_byte_for_byte() {
        use ros2_client::dds::rustdds::RepresentationIdentifier as Rep;
        use ros2_client::dds::rustdds::no_key::{DeserializerAdapter, SerializerAdapter};
        use ros2_client::dds::rustdds::{CDRDeserializerAdapter, CDRSerializerAdapter};
        let mut covariance = [0.0; 36];
        covariance[0] = 0.01;
        let pose = PoseWithCovarianceStamped {
            header: Header {
                stamp: Time::from_secs(12.5),
                frame_id: "map".into(),
            },
            pose: crate::msg::Pose::from_position_yaw([1.25, -0.5, 0.0], 0.3),
            covariance,
        };
        let raw = RawCdr::of(&pose);
        let wire = <CDRSerializerAdapter<RawCdr> as SerializerAdapter<RawCdr>>::to_bytes(&raw).unwrap();
        assert_eq!(&wire[..], &pose.to_cdr()[4..], "serde must not add or pad");
        let back = <CDRDeserializerAdapter<RawCdr> as DeserializerAdapter<RawCdr>>::from_bytes(&wire, Rep::CDR_LE)
            .unwrap()
            .decode::<PoseWithCovarianceStamped>()
            .unwrap();
        assert_eq!(back, pose);
    }

    #[test]
    fn images_cross_as_their_own_cdr() {
        use ros2_client::dds::rustdds::RepresentationIdentifier as Rep;
        use ros2_client::dds::rustdds::no_key::{DeserializerAdapter, SerializerAdapter};
        use ros2_client::dds::rustdds::{CDRDeserializerAdapter, CDRSerializerAdapter};
        let image = Image {
            header: Header {
                stamp: Time { sec: 3, nanosec: 7 },
                frame_id: "camera_optical".into(),
            },
            height: 2,
            width: 3,
            encoding: "mono8".into(),
            is_bigendian: 0,
            step: 3,
            data: vec![1, 2, 3, 4, 5, 6],
        };
        let wire =
            <CDRSerializerAdapter<ImageWire> as SerializerAdapter<ImageWire>>::to_bytes(&(&image).into()).unwrap();
        assert_eq!(&wire[..], &image.to_cdr()[4..]);
        let back: Image =
            <CDRDeserializerAdapter<ImageWire> as DeserializerAdapter<ImageWire>>::from_bytes(&wire, Rep::CDR_LE)
                .unwrap()
                .into();
        assert_eq!(back, image);
    }
}
