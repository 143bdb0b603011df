//! The Zenoh backend: `rmw_zenoh`'s keys, liveliness tokens and
//! attachments (see the module above for the layout).

use std::marker::PhantomData;
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use ros2_client::NodeName;
use ros2_client::zenoh::{Context, ContextOptions};
use sha2::{Digest, Sha256};
use zenoh::Wait;
use zenoh::handlers::{FifoChannelHandler, RingChannel, RingChannelHandler};
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::query::{Query, Queryable};
use zenoh::sample::Sample;

use super::{Connection, GetPoseResponse, LiveError, LiveImage, Param, Settable, dds_name, hash_of, setup, transport};
use crate::msg::{CompressedImage, Image, Message, get_pose};
use crate::typehash;

fn config(c: &Connection) -> Result<Option<zenoh::Config>, LiveError> {
    if c.connect.is_empty() && c.listen.is_empty() {
        return Ok(None);
    }
    let mut cfg = zenoh::Config::default();
    let json = |v: &[String]| format!("[{}]", v.iter().map(|e| format!("{e:?}")).collect::<Vec<_>>().join(","));
    let mut set = |key: &str, value: &str| {
        cfg.insert_json5(key, value)
            .map_err(|e| setup(format!("zenoh setting {key} = {value}"))(e.to_string()))
    };
    set("mode", "\"peer\"")?;
    // Explicit endpoints: no multicast discovery, no gossip (nothing
    // is sent anywhere the endpoints do not name).
    set("scouting/multicast/enabled", "false")?;
    set("scouting/gossip/enabled", "false")?;
    set("connect/endpoints", &json(&c.connect))?;
    set("listen/endpoints", &json(&c.listen))?;
    Ok(Some(cfg))
}

/// Opens the Zenoh session, for one or more nodes.
pub(super) fn open(c: &Connection) -> Result<RosContext, LiveError> {
    let mut options = ContextOptions::new().domain_id(c.domain_id);
    if let Some(cfg) = config(c)? {
        options = options.zenoh_config(cfg);
    }
    let context = Context::with_options(options).map_err(|e| setup("zenoh session")(e.to_string()))?;
    Ok(RosContext {
        context,
        domain_id: c.domain_id,
        next_node: Arc::new(Mutex::new(0)),
    })
}

/// A Zenoh session holding nodes. Nodes of one process share it, and what
/// one publishes reaches the others' subscriptions inside the process.
#[derive(Clone)]
pub struct RosContext {
    context: Context,
    domain_id: u16,
    // ros2-client numbers a context's nodes 0, 1, ... as they are made;
    // all of them are made here, under this lock, so each number is known.
    next_node: Arc<Mutex<u64>>,
}

impl RosContext {
    /// See [`super::RosContext::node_with_parameters`].
    pub fn node_with_parameters(
        &self,
        namespace: &str,
        name: &str,
        parameters: &[(String, Param)],
        settable: &[Settable],
    ) -> Result<RosNode, LiveError> {
        let node_name = NodeName::new(namespace, name)
            .map_err(|e| setup(format!("node name {namespace}/{name}"))(e.to_string()))?;
        let options = super::node_options(parameters, settable);
        let mut next = self
            .next_node
            .lock()
            .map_err(|_| setup(format!("node {name}"))("a node was being made when another failed".into()))?;
        let node_id = *next;
        // ros2-client counts the node whether or not it is made.
        *next += 1;
        let node = self
            .context
            .new_node(node_name.clone(), options)
            .map_err(|e| setup(format!("node {name}"))(e.to_string()))?;
        drop(next);
        let session = self.context.session();
        Ok(RosNode {
            session: session.clone(),
            zid: session.zid().to_string(),
            domain_id: self.domain_id,
            node_id,
            namespace: node_name.namespace().to_owned(),
            name: node_name.base_name().to_owned(),
            next_entity: AtomicU64::new(FIRST_ENTITY_ID),
            node,
            _context: self.context.clone(),
        })
    }
}

/// vlp's entity ids, clear of those `ros2-client` numbers from 0 for the
/// node's own entities (its parameter services).
const FIRST_ENTITY_ID: u64 = 1 << 20;

/// The compact QoS of `rmw_zenoh`'s tokens: reliable, volatile, keep the
/// last 10 (the ROS 2 default, the rest at their defaults).
const QOS_DEFAULT: &str = "::,10:,:,:,,";

/// A ROS 2 node on a Zenoh session.
pub struct RosNode {
    node: ros2_client::zenoh::Node,
    session: zenoh::Session,
    zid: String,
    domain_id: u16,
    node_id: u64,
    namespace: String,
    name: String,
    next_entity: AtomicU64,
    _context: Context,
}

/// One entity's keys: where its data goes, its liveliness token, its gid.
struct Entity {
    key: String,
    _token: LivelinessToken,
    gid: [u8; 16],
}

impl RosNode {
    /// The node's fully qualified name.
    pub fn fully_qualified_name(&self) -> String {
        self.node.fully_qualified_name()
    }

    /// The node's namespace.
    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    /// A parameter's current value (after any `ros2 param set`).
    pub fn parameter(&self, name: &str) -> Option<Param> {
        let server = self.node.parameter_server()?;
        Param::from_ros(&server.get_parameter(name)?)
    }

    /// Answers the parameter requests waiting (never blocks).
    pub fn spin_parameters(&self) {
        if let Some(server) = self.node.parameter_server() {
            server.spin_once();
        }
    }

    /// Subscriptions the graph shows on `topic` (resolved).
    pub fn subscribers(&self, topic: &str) -> usize {
        self.node.subscription_count(topic)
    }

    /// Declares an entity of `kind` (`MP`, `MS`, `SS`) on `name` (resolved)
    /// with the DDS type name and hash.
    fn entity(&self, kind: &str, name: &str, dds_type: &str, hash: &str) -> Result<Entity, LiveError> {
        let mangle = |s: &str| {
            if s.is_empty() {
                "%".to_owned()
            } else {
                s.replace('/', "%")
            }
        };
        let id = self.next_entity.fetch_add(1, Ordering::Relaxed);
        let token_key = format!(
            "@ros2_lv/{domain}/{zid}/{nid}/{id}/{kind}/%/{ns}/{node}/{name}/{dds_type}/{hash}/{QOS_DEFAULT}",
            domain = self.domain_id,
            zid = self.zid,
            nid = self.node_id,
            ns = mangle(&self.namespace),
            node = mangle(&self.name),
            name = mangle(name),
        );
        let token = self
            .session
            .liveliness()
            .declare_token(token_key.clone())
            .wait()
            .map_err(|e| setup(format!("liveliness token {token_key}"))(e.to_string()))?;
        let digest = Sha256::digest(token_key.as_bytes());
        let mut gid = [0u8; 16];
        gid.copy_from_slice(&digest[..16]);
        Ok(Entity {
            key: format!("{}/{}/{dds_type}/{hash}", self.domain_id, name.trim_matches('/')),
            _token: token,
            gid,
        })
    }
}

/// `rmw_zenoh`'s attachment: sequence number and source time (i64 LE),
/// then the gid as a length-prefixed array (zenoh-ext's layout).
fn attachment(sequence: i64, gid: &[u8; 16]) -> Vec<u8> {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX));
    let mut a = Vec::with_capacity(33);
    a.extend_from_slice(&sequence.to_le_bytes());
    a.extend_from_slice(&now.to_le_bytes());
    a.push(16);
    a.extend_from_slice(gid);
    a
}

/// The sequence number and gid of an attachment.
fn parse_attachment(a: &[u8]) -> Option<(i64, [u8; 16])> {
    let sequence = i64::from_le_bytes(a.get(..8)?.try_into().ok()?);
    if a.get(16) != Some(&16) {
        return None;
    }
    let gid = a.get(17..33)?.try_into().ok()?;
    Some((sequence, gid))
}

/// A publisher of `M` on one topic.
pub struct RosPublisher<M: Message> {
    topic: String,
    publisher: Publisher<'static>,
    entity: Entity,
    sequence: AtomicI64,
    _m: PhantomData<fn(&M)>,
}

impl<M: Message> RosPublisher<M> {
    /// Advertises `topic` on `node`.
    pub fn new(node: &RosNode, name: &str) -> Result<Self, LiveError> {
        let entity = node.entity("MP", name, &dds_name(M::TYPE), &hash_of::<M>()?)?;
        let publisher = node
            .session
            .declare_publisher(entity.key.clone())
            .wait()
            .map_err(|e| setup(format!("publisher {name}"))(e.to_string()))?;
        Ok(Self {
            topic: name.to_owned(),
            publisher,
            entity,
            sequence: AtomicI64::new(0),
            _m: PhantomData,
        })
    }

    /// The data key (`<domain>/<topic>/<type>/<hash>`).
    pub fn key(&self) -> &str {
        &self.entity.key
    }

    /// Sends one message.
    pub fn publish(&self, msg: &M) -> Result<(), LiveError> {
        let sequence = self.sequence.fetch_add(1, Ordering::Relaxed) + 1;
        self.publisher
            .put(msg.to_cdr())
            .attachment(attachment(sequence, &self.entity.gid))
            .wait()
            .map_err(|e| transport(&self.topic, e.to_string()))
    }
}

/// A subscription to an image topic: `sensor_msgs/Image` or
/// `sensor_msgs/CompressedImage` from publishers of any type hash. Only
/// the newest image is kept: a locator that falls behind takes the latest
/// frame, not a queue of old ones.
pub struct ImageSubscription {
    topic: String,
    subscriber: Subscriber<RingChannelHandler<Sample>>,
    _tokens: [Entity; 2],
}

impl ImageSubscription {
    /// Subscribes to `topic` on `node`.
    pub fn new(node: &RosNode, name: &str) -> Result<Self, LiveError> {
        let raw = node.entity("MS", name, &dds_name(Image::TYPE), &hash_of::<Image>()?)?;
        let compressed = node.entity(
            "MS",
            name,
            &dds_name(CompressedImage::TYPE),
            &hash_of::<CompressedImage>()?,
        )?;
        let key = format!("{}/{}/*/*", node.domain_id, name.trim_matches('/'));
        let subscriber = node
            .session
            .declare_subscriber(key)
            .with(RingChannel::new(1))
            .wait()
            .map_err(|e| setup(format!("subscription {name}"))(e.to_string()))?;
        Ok(Self {
            topic: name.to_owned(),
            subscriber,
            _tokens: [raw, compressed],
        })
    }

    /// The newest image if one has arrived since the last call; `Err` for
    /// one that does not decode or is of another type (the subscription
    /// goes on).
    pub fn try_take(&self) -> Result<Option<LiveImage>, LiveError> {
        let error = |message: String| transport(&self.topic, message);
        let Some(sample) = next_sample(&self.subscriber, &self.topic)? else {
            return Ok(None);
        };
        let payload = sample.payload().to_bytes();
        let key = sample.key_expr().as_str();
        // `<domain>/<topic>/<type>/<hash>`: the type is the last but one part.
        let ty = key.rsplit('/').nth(1).unwrap_or_default();
        if ty == dds_name(Image::TYPE) {
            Image::from_cdr(&payload).map(|m| Some(LiveImage::Raw(m)))
        } else if ty == dds_name(CompressedImage::TYPE) {
            CompressedImage::from_cdr(&payload).map(|m| Some(LiveImage::Compressed(m)))
        } else {
            return Err(error(format!("{key}: not an Image or CompressedImage")));
        }
        .map_err(|e| error(e.to_string()))
    }
}

/// The next sample a subscription holds, if any.
fn next_sample(subscriber: &Subscriber<RingChannelHandler<Sample>>, topic: &str) -> Result<Option<Sample>, LiveError> {
    subscriber.try_recv().map_err(|e| transport(topic, e.to_string()))
}

/// A subscription to a topic of one message type, from publishers of any
/// type hash, keeping the last `depth` messages (the oldest are dropped
/// when the reader falls behind, never the session blocked).
pub struct RosSubscription<M: Message> {
    topic: String,
    subscriber: Subscriber<RingChannelHandler<Sample>>,
    _token: Entity,
    _m: PhantomData<fn() -> M>,
}

impl<M: Message> RosSubscription<M> {
    /// Subscribes to `topic` on `node`.
    pub fn new(node: &RosNode, name: &str, depth: usize) -> Result<Self, LiveError> {
        let dds_type = dds_name(M::TYPE);
        let token = node.entity("MS", name, &dds_type, &hash_of::<M>()?)?;
        let key = format!("{}/{}/{dds_type}/*", node.domain_id, name.trim_matches('/'));
        let subscriber = node
            .session
            .declare_subscriber(key)
            .with(RingChannel::new(depth.max(1)))
            .wait()
            .map_err(|e| setup(format!("subscription {name}"))(e.to_string()))?;
        Ok(Self {
            topic: name.to_owned(),
            subscriber,
            _token: token,
            _m: PhantomData,
        })
    }

    /// The oldest message waiting, if any; `Err` for one that does not
    /// decode (the subscription goes on).
    pub fn try_take(&self) -> Result<Option<M>, LiveError> {
        let Some(sample) = next_sample(&self.subscriber, &self.topic)? else {
            return Ok(None);
        };
        M::from_cdr(&sample.payload().to_bytes())
            .map(Some)
            .map_err(|e| transport(&self.topic, format!("{}: {e}", sample.key_expr())))
    }
}

/// A server of `vlp_msgs/srv/GetPose`.
pub struct PoseServer {
    name: String,
    queryable: Queryable<FifoChannelHandler<Query>>,
    _entity: Entity,
}

impl PoseServer {
    /// Offers the service `name` on `node`.
    pub fn new(node: &RosNode, name: &str) -> Result<Self, LiveError> {
        let hash = typehash::service_hash(get_pose::TYPE, get_pose::REQUEST, get_pose::RESPONSE)
            .map_err(|e| setup(format!("type hash of {}", get_pose::TYPE))(e.to_string()))?;
        let dds = dds_name(get_pose::TYPE);
        let entity = node.entity("SS", name, &dds, &hash)?;
        let queryable = node
            .session
            .declare_queryable(entity.key.clone())
            .complete(true)
            .wait()
            .map_err(|e| setup(format!("service {name}"))(e.to_string()))?;
        Ok(Self {
            name: name.to_owned(),
            queryable,
            _entity: entity,
        })
    }

    /// Answers every waiting request with `answer()`: how many were
    /// answered, and the requests that could not be (a malformed request
    /// from some peer is reported, never the end of the server).
    pub fn serve(&self, answer: impl Fn() -> GetPoseResponse) -> (usize, Vec<LiveError>) {
        super::serve_each(
            || {
                let query = self.queryable.try_recv().ok().flatten()?;
                // The reply echoes the request's sequence number and the
                // client's gid, as rmw_zenoh's clients match replies by them.
                let request = query
                    .attachment()
                    .map(|a| a.to_bytes())
                    .and_then(|a| parse_attachment(&a));
                let Some((sequence, gid)) = request else {
                    return Some(Err("a request without rmw_zenoh's attachment".into()));
                };
                if let Some(p) = query.payload()
                    && let Err(e) = crate::cdr::CdrReader::new(&p.to_bytes())
                {
                    return Some(Err(format!("a request that is not CDR: {e}")));
                }
                Some(Ok((query, sequence, gid)))
            },
            |(query, sequence, gid)| {
                query
                    .reply(query.key_expr().clone(), answer().encode())
                    .attachment(attachment(sequence, &gid))
                    .wait()
                    .map_err(|e| e.to_string())
            },
            |message| transport(&self.name, message),
        )
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    #[test]
    fn dds_names_and_attachments() {
        assert_eq!(dds_name(Image::TYPE), "sensor_msgs::msg::dds_::Image_");
        assert_eq!(dds_name(get_pose::TYPE), "vlp_msgs::srv::dds_::GetPose_");
        let gid: [u8; 16] = std::array::from_fn(|i| i as u8 * 3);
        let a = attachment(42, &gid);
        assert_eq!(a.len(), 33);
        assert_eq!(parse_attachment(&a), Some((42, gid)));
        assert_eq!(parse_attachment(&a[..32]), None);
        let mut bad = a.clone();
        bad[16] = 15;
        assert_eq!(parse_attachment(&bad), None);
    }
}
