//! The registry over Zenoh (feature `zenoh`): queryables for the map, each
//! lamp and the hazard notes, a queryable that takes changes, every new
//! version published, and a liveliness token while it runs. No protocol of
//! vlp's own: JSON records ([`crate::store`]) on documented keys, under a
//! prefix (`vlp/registry` by default):
//!
//! | key | what |
//! | --- | --- |
//! | `PREFIX/map` | query: the current [`MapRecord`] |
//! | `PREFIX/lamp/ID` | query: that lamp's [`LampRecord`] |
//! | `PREFIX/hazards` | query: the [`HazardsRecord`] |
//! | `PREFIX/change` | query with a [`ChangeRequest`] payload: the [`ChangeReply`] |
//! | `PREFIX/updates` | published: each new version's [`MapRecord`] |
//! | `PREFIX/alive` | liveliness token of the running registry |
//!
//! Who may change the map is Zenoh's to enforce (access control on
//! `PREFIX/change`, TLS or mutual TLS on the links), set in a Zenoh
//! configuration file.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use zenoh::Wait;
use zenoh::handlers::FifoChannelHandler;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::query::{Query, Queryable};
use zenoh::sample::Sample;

use crate::store::{ChangeReply, ChangeRequest, HazardsRecord, LampRecord, MapRecord, Registry, now_unix_s};

/// The key prefix a registry serves under unless told otherwise.
pub const DEFAULT_PREFIX: &str = "vlp/registry";

/// What went wrong between the registry and its users.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// The Zenoh session or one of its entities could not be made.
    #[error("{what}: {message}")]
    Setup {
        /// What was being made.
        what: String,
        /// Zenoh's message.
        message: String,
    },
    /// A query or publication failed on the way.
    #[error("{key}: {message}")]
    Transport {
        /// The key.
        key: String,
        /// What happened.
        message: String,
    },
    /// No registry answered.
    #[error("{key}: no registry answered within {timeout_s} s (is `vlp registry serve` running and reachable?)")]
    NoAnswer {
        /// The key asked.
        key: String,
        /// How long it waited.
        timeout_s: f64,
    },
    /// The registry answered with an error, or with what is not a record.
    #[error("{key}: {message}")]
    Answer {
        /// The key asked.
        key: String,
        /// The registry's message, or why the answer does not read.
        message: String,
    },
}

fn setup(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> ServiceError {
    let what = what.into();
    move |e| ServiceError::Setup {
        what,
        message: e.to_string(),
    }
}

fn transport<E: std::fmt::Display>(key: &str) -> impl FnOnce(E) -> ServiceError {
    let key = key.to_owned();
    move |e| ServiceError::Transport {
        key,
        message: e.to_string(),
    }
}

/// A registry's record, from what came on `key`.
fn decode<T: serde::de::DeserializeOwned>(key: &str, payload: &zenoh::bytes::ZBytes) -> Result<T, ServiceError> {
    serde_json::from_slice(&payload.to_bytes()).map_err(|e| ServiceError::Answer {
        key: key.to_owned(),
        message: format!("not the registry's record: {e}"),
    })
}

/// The newest sample waiting on `subscriber`, without waiting.
fn newest(subscriber: &Subscriber<FifoChannelHandler<Sample>>, key: &str) -> Result<Option<Sample>, ServiceError> {
    let mut newest = None;
    while let Some(sample) = subscriber.try_recv().map_err(transport(key))? {
        newest = Some(sample);
    }
    Ok(newest)
}

/// Where the Zenoh session connects and listens.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Endpoints {
    /// Endpoints to connect to (a router, `tcp/192.168.1.10:7447`).
    pub connect: Vec<String>,
    /// Endpoints to listen on.
    pub listen: Vec<String>,
    /// A Zenoh configuration file (JSON5): mode, access control, TLS. The
    /// endpoints above are added to it.
    pub config_file: Option<PathBuf>,
}

/// Opens a Zenoh session: from the configuration file if given, else a
/// peer with multicast scouting and gossip off (nothing is sent where the
/// endpoints do not say), with the endpoints given.
pub fn open_session(e: &Endpoints) -> Result<zenoh::Session, ServiceError> {
    let mut cfg = match &e.config_file {
        Some(f) => zenoh::Config::from_file(f).map_err(setup(format!("zenoh configuration {}", f.display())))?,
        None => {
            let mut cfg = zenoh::Config::default();
            for (key, value) in [
                ("mode", "\"peer\""),
                ("scouting/multicast/enabled", "false"),
                ("scouting/gossip/enabled", "false"),
            ] {
                cfg.insert_json5(key, value)
                    .map_err(setup(format!("zenoh setting {key} = {value}")))?;
            }
            cfg
        }
    };
    let list = |v: &[String]| serde_json::to_string(v).unwrap_or_else(|_| "[]".to_owned());
    if !e.connect.is_empty() {
        cfg.insert_json5("connect/endpoints", &list(&e.connect))
            .map_err(setup(format!("--connect {}", e.connect.join(" "))))?;
    }
    if !e.listen.is_empty() {
        cfg.insert_json5("listen/endpoints", &list(&e.listen))
            .map_err(setup(format!("--listen {}", e.listen.join(" "))))?;
    }
    zenoh::open(cfg).wait().map_err(setup("zenoh session"))
}

/// The registry's keys under one prefix.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    prefix: String,
}

impl Keys {
    /// The keys under `prefix` (no trailing `/`, no wildcards).
    pub fn new(prefix: &str) -> Result<Self, ServiceError> {
        let prefix = prefix.trim_end_matches('/');
        let bad = prefix.is_empty() || prefix.contains(['*', '$', '?', '#']) || prefix.starts_with('/');
        if bad || zenoh::key_expr::KeyExpr::try_from(prefix).is_err() {
            return Err(ServiceError::Setup {
                what: format!("key prefix {prefix:?}"),
                message: "give a key like vlp/registry: no wildcards, no leading or trailing /".to_owned(),
            });
        }
        Ok(Self {
            prefix: prefix.to_owned(),
        })
    }

    /// `PREFIX/map`.
    pub fn map(&self) -> String {
        format!("{}/map", self.prefix)
    }
    /// `PREFIX/lamp/ID`.
    pub fn lamp(&self, id: u16) -> String {
        format!("{}/lamp/{id}", self.prefix)
    }
    /// `PREFIX/hazards`.
    pub fn hazards(&self) -> String {
        format!("{}/hazards", self.prefix)
    }
    /// `PREFIX/change`.
    pub fn change(&self) -> String {
        format!("{}/change", self.prefix)
    }
    /// `PREFIX/updates`.
    pub fn updates(&self) -> String {
        format!("{}/updates", self.prefix)
    }
    /// `PREFIX/alive`.
    pub fn alive(&self) -> String {
        format!("{}/alive", self.prefix)
    }
    /// What a key under the prefix asks for.
    fn route(&self, key: &str) -> Option<Route> {
        let rest = key.strip_prefix(&self.prefix)?.strip_prefix('/')?;
        match rest {
            "map" => Some(Route::Map),
            "hazards" => Some(Route::Hazards),
            "change" => Some(Route::Change),
            _ => rest.strip_prefix("lamp/").map(|id| Route::Lamp(id.parse().ok())),
        }
    }
}

enum Route {
    Map,
    Hazards,
    Change,
    /// `None` for an ID that is not a number.
    Lamp(Option<u16>),
}

/// A running registry: its queryables, its publisher and its token on one
/// session, and the [`Registry`] they serve.
pub struct Server {
    keys: Keys,
    registry: Registry,
    queryable: Queryable<FifoChannelHandler<Query>>,
    updates: Publisher<'static>,
    _alive: LivelinessToken,
    _session: zenoh::Session,
}

impl Server {
    /// Declares the registry's entities on `session`.
    pub fn new(session: zenoh::Session, keys: Keys, registry: Registry) -> Result<Self, ServiceError> {
        let all = format!("{}/**", keys.prefix);
        let queryable = session
            .declare_queryable(all.clone())
            .wait()
            .map_err(setup(format!("queryable {all}")))?;
        let updates = session
            .declare_publisher(keys.updates())
            .wait()
            .map_err(setup(format!("publisher {}", keys.updates())))?;
        let alive = session
            .liveliness()
            .declare_token(keys.alive())
            .wait()
            .map_err(setup(format!("liveliness token {}", keys.alive())))?;
        Ok(Self {
            keys,
            registry,
            queryable,
            updates,
            _alive: alive,
            _session: session,
        })
    }

    /// Opens a session on `endpoints` and serves `registry` on it.
    pub fn open(endpoints: &Endpoints, keys: Keys, registry: Registry) -> Result<Self, ServiceError> {
        Self::new(open_session(endpoints)?, keys, registry)
    }

    /// The registry served.
    pub fn registry(&self) -> &Registry {
        &self.registry
    }

    /// Answers queries until `deadline` (for ever without one); `log` gets
    /// a line for every change asked and what became of it, and for what
    /// could not be done (a state that cannot be written refuses the
    /// change, nothing lost; a reply that cannot be sent is lost to its
    /// asker alone). Returns early only if the session closes.
    pub fn run(&mut self, deadline: Option<Instant>, log: &mut dyn FnMut(&str)) -> Result<(), ServiceError> {
        loop {
            let wait = match deadline {
                Some(d) => match d.checked_duration_since(Instant::now()) {
                    Some(left) => left.min(Duration::from_millis(200)),
                    None => return Ok(()),
                },
                None => Duration::from_millis(200),
            };
            let query = self
                .queryable
                .recv_timeout(wait)
                .map_err(transport(&format!("{}/**", self.keys.prefix)))?;
            if let Some(query) = query {
                self.answer(&query, log);
            }
        }
    }

    fn answer(&mut self, query: &Query, log: &mut dyn FnMut(&str)) {
        let key = query.key_expr().as_str().to_owned();
        let answer: Result<String, String> = match self.keys.route(&key) {
            Some(Route::Map) => json(self.registry.map_record()),
            Some(Route::Hazards) => json(&self.registry.hazards()),
            Some(Route::Lamp(Some(id))) => match self.registry.lamp(id) {
                Some(lamp) => json(&lamp),
                None => Err(format!("lamp {id} is not in the map")),
            },
            Some(Route::Lamp(None)) => Err("a lamp's key ends in its LED-ID, a number".to_owned()),
            Some(Route::Change) => {
                let request = query
                    .payload()
                    .map(|p| p.to_bytes())
                    .ok_or_else(|| "a change query carries the change as its payload".to_owned())
                    .and_then(|b| {
                        serde_json::from_slice::<ChangeRequest>(&b).map_err(|e| format!("not a change: {e}"))
                    });
                match request {
                    Ok(request) => {
                        let before = self.registry.map_record().version;
                        match self.registry.apply(&request, now_unix_s()) {
                            Ok(reply) => {
                                log(&format!(
                                    "{}: {}",
                                    if reply.accepted { "taken" } else { "refused" },
                                    reply.message
                                ));
                                if reply.version != before
                                    && let Err(e) = self.publish()
                                {
                                    log(&e.to_string());
                                }
                                json(&reply)
                            }
                            Err(e) => {
                                let message = format!("refused: the registry's state cannot be written: {e}");
                                log(&message);
                                Err(message)
                            }
                        }
                    }
                    Err(e) => Err(e),
                }
            }
            // The queryable's wildcard also matches keys it does not serve
            // (its own updates, a wildcard query): no answer.
            None => return,
        };
        let sent = match answer {
            Ok(text) => query.reply(key.clone(), text).wait(),
            Err(message) => query.reply_err(message).wait(),
        };
        if let Err(e) = sent {
            log(&format!("{key}: the reply could not be sent: {e}"));
        }
    }

    fn publish(&self) -> Result<(), ServiceError> {
        let key = self.keys.updates();
        let text = serde_json::to_string(self.registry.map_record()).map_err(transport(&key))?;
        self.updates.put(text).wait().map_err(transport(&key))
    }
}

fn json<T: serde::Serialize>(value: &T) -> Result<String, String> {
    serde_json::to_string(value).map_err(|e| e.to_string())
}

/// A registry's user: a robot, a maintenance tool, the command line.
pub struct Client {
    session: zenoh::Session,
    keys: Keys,
    timeout: Duration,
}

impl Client {
    /// A client on `session`, waiting at most `timeout` for each answer.
    pub fn new(session: zenoh::Session, keys: Keys, timeout: Duration) -> Self {
        Self { session, keys, timeout }
    }

    /// A client on a session of its own on `endpoints`.
    pub fn open(endpoints: &Endpoints, keys: Keys, timeout: Duration) -> Result<Self, ServiceError> {
        Ok(Self::new(open_session(endpoints)?, keys, timeout))
    }

    fn ask<T: serde::de::DeserializeOwned>(&self, key: &str, payload: Option<String>) -> Result<T, ServiceError> {
        let mut get = self.session.get(key).timeout(self.timeout);
        if let Some(p) = payload {
            get = get.payload(p);
        }
        let replies = get.wait().map_err(transport(key))?;
        let Ok(reply) = replies.recv() else {
            return Err(ServiceError::NoAnswer {
                key: key.to_owned(),
                timeout_s: self.timeout.as_secs_f64(),
            });
        };
        match reply.result() {
            Ok(sample) => decode(key, sample.payload()),
            Err(e) => Err(ServiceError::Answer {
                key: key.to_owned(),
                message: e
                    .payload()
                    .try_to_string()
                    .map_or_else(|_| "an error that is not text".to_owned(), |s| s.into_owned()),
            }),
        }
    }

    /// The current map.
    pub fn map(&self) -> Result<MapRecord, ServiceError> {
        self.ask(&self.keys.map(), None)
    }

    /// One lamp's entry.
    pub fn lamp(&self, id: u16) -> Result<LampRecord, ServiceError> {
        self.ask(&self.keys.lamp(id), None)
    }

    /// The hazard notes.
    pub fn hazards(&self) -> Result<HazardsRecord, ServiceError> {
        self.ask(&self.keys.hazards(), None)
    }

    /// Asks for a change; the reply says whether it was taken.
    pub fn change(&self, request: &ChangeRequest) -> Result<ChangeReply, ServiceError> {
        let payload = serde_json::to_string(request).map_err(transport(&self.keys.change()))?;
        self.ask(&self.keys.change(), Some(payload))
    }

    /// Follows the published versions from now on.
    pub fn updates(&self) -> Result<Updates, ServiceError> {
        let key = self.keys.updates();
        let subscriber = self
            .session
            .declare_subscriber(key.clone())
            .wait()
            .map_err(setup(format!("subscriber {key}")))?;
        Ok(Updates {
            key,
            subscriber,
            _session: self.session.clone(),
        })
    }

    /// Follows whether the registry runs (its liveliness token), from
    /// now on: the first change tells what it is now.
    pub fn presence(&self) -> Result<Presence, ServiceError> {
        let key = self.keys.alive();
        let subscriber = self
            .session
            .liveliness()
            .declare_subscriber(key.clone())
            .history(true)
            .wait()
            .map_err(setup(format!("liveliness subscriber {key}")))?;
        Ok(Presence {
            key,
            subscriber,
            _session: self.session.clone(),
        })
    }
}

/// Whether the registry runs, as its token comes and goes.
pub struct Presence {
    key: String,
    subscriber: Subscriber<FifoChannelHandler<Sample>>,
    _session: zenoh::Session,
}

impl Presence {
    /// The latest change waiting (`Some(true)`: the registry came,
    /// `Some(false)`: it went), without waiting; `None` if none.
    pub fn latest(&self) -> Result<Option<bool>, ServiceError> {
        Ok(newest(&self.subscriber, &self.key)?.map(|s| s.kind() == zenoh::sample::SampleKind::Put))
    }
}

/// The registry's published versions, as they come.
pub struct Updates {
    key: String,
    subscriber: Subscriber<FifoChannelHandler<Sample>>,
    // The subscription lives as long as its session.
    _session: zenoh::Session,
}

impl Updates {
    /// The next version published within `wait`; `None` if none was.
    pub fn next(&self, wait: Duration) -> Result<Option<MapRecord>, ServiceError> {
        let sample = self.subscriber.recv_timeout(wait).map_err(transport(&self.key))?;
        sample.map(|s| decode(&self.key, s.payload())).transpose()
    }

    /// The newest version waiting, without waiting (the older ones
    /// passed over); `None` if none is.
    pub fn latest(&self) -> Result<Option<MapRecord>, ServiceError> {
        newest(&self.subscriber, &self.key)?
            .map(|s| decode(&self.key, s.payload()))
            .transpose()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn keys_route_what_they_name_and_bad_prefixes_are_refused() {
        let k = Keys::new("plant/a/registry/").unwrap();
        assert_eq!(k.map(), "plant/a/registry/map");
        assert!(matches!(k.route(&k.lamp(12)), Some(Route::Lamp(Some(12)))));
        assert!(matches!(k.route("plant/a/registry/lamp/x"), Some(Route::Lamp(None))));
        assert!(matches!(k.route(&k.change()), Some(Route::Change)));
        assert!(k.route(&k.updates()).is_none());
        assert!(k.route("plant/a/registryx/map").is_none());
        for bad in ["", "/vlp", "vlp/*", "vlp/**/x", "a//b"] {
            assert!(Keys::new(bad).is_err(), "{bad:?}");
        }
    }
}
