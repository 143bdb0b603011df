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
//! | `PREFIX/sightings/ROBOT` | published by each robot's locator: a [`SightingsRecord`] per located image |
//! | `PREFIX/health` | query, and published on every change of a lamp's status and periodically: the [`HealthReport`] |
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

use crate::health::{HealthConfig, HealthConfigError, HealthReport, Monitor, SightingsRecord};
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

impl Endpoints {
    /// Whether the registry's session on these endpoints is a client that
    /// waits for its router: it only connects, and no configuration file
    /// says otherwise.
    pub fn waits_for_router(&self) -> bool {
        self.config_file.is_none() && self.listen.is_empty() && !self.connect.is_empty()
    }

    /// Whether a session on these endpoints could reach nobody and nobody
    /// it: none to connect to or listen on, and no configuration file
    /// (scouting is off without one). A registry or a tool on them is
    /// refused.
    pub fn reach_nobody(&self) -> bool {
        self.config_file.is_none() && self.connect.is_empty() && self.listen.is_empty()
    }
}

/// Opens a Zenoh session: from the configuration file if given, else a
/// peer with multicast scouting and gossip off (nothing is sent where the
/// endpoints do not say), with the endpoints given. A peer opens without
/// what it connects to and keeps trying: a robot starts without its
/// router.
pub fn open_session(e: &Endpoints) -> Result<zenoh::Session, ServiceError> {
    open_as(e, Mode::Peer)
}

/// How a session takes part.
#[derive(Clone, Copy, PartialEq)]
enum Mode {
    /// A peer: opens at once, keeps trying its endpoints.
    Peer,
    /// A client of its router when it only connects, waiting for it (the
    /// registry): for ever, or at most this long.
    Service(Option<Duration>),
    /// A client of its router when it only connects, failing at once if
    /// it is not reachable (a command-line tool).
    Tool,
}

/// The session of the registry itself: as [`open_session`], but one that
/// only connects is a client of its router, which routes between it and
/// its users (a router does not route between two peers attached to it:
/// peers are meant to find each other by gossip). It waits for the
/// router to answer, at most `wait` where given.
fn open_service_session(e: &Endpoints, wait: Option<Duration>) -> Result<zenoh::Session, ServiceError> {
    open_as(e, Mode::Service(wait))
}

fn open_as(e: &Endpoints, mode: Mode) -> Result<zenoh::Session, ServiceError> {
    if mode != Mode::Peer && e.reach_nobody() {
        return Err(ServiceError::Setup {
            what: "zenoh session".to_owned(),
            message: "no endpoint: connect to the plant's router, or listen for the robots".to_owned(),
        });
    }
    let client = mode != Mode::Peer && e.waits_for_router();
    let mut cfg = match &e.config_file {
        Some(f) => zenoh::Config::from_file(f).map_err(setup(format!("zenoh configuration {}", f.display())))?,
        None => {
            let mut cfg = zenoh::Config::default();
            let mut settings = vec![
                ("mode", if client { "\"client\"" } else { "\"peer\"" }),
                ("scouting/multicast/enabled", "false"),
                ("scouting/gossip/enabled", "false"),
            ];
            let timeout_ms;
            if let (true, Mode::Service(wait)) = (client, mode) {
                // Until the router answers, retrying (or until `wait`).
                timeout_ms = wait.map_or("-1".to_owned(), |d| d.as_millis().max(1).to_string());
                settings.push(("connect/timeout_ms", &timeout_ms));
            }
            for (key, value) in settings {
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
    /// `PREFIX/health`.
    pub fn health(&self) -> String {
        format!("{}/health", self.prefix)
    }
    /// `PREFIX/sightings/ROBOT`, `robot` a name of one or more key
    /// chunks (a namespace's, `/` between them) without wildcards.
    pub fn sightings(&self, robot: &str) -> Result<String, ServiceError> {
        let robot = robot.trim_matches('/');
        let key = format!("{}/sightings/{robot}", self.prefix);
        if robot.is_empty()
            || robot.contains(['*', '$', '?', '#'])
            || zenoh::key_expr::KeyExpr::try_from(key.as_str()).is_err()
        {
            return Err(ServiceError::Setup {
                what: format!("robot name {robot:?}"),
                message: "give a name like robot3 or plant/robot3: no wildcards, no empty parts".to_owned(),
            });
        }
        Ok(key)
    }
    /// What a key under the prefix asks for.
    fn route(&self, key: &str) -> Option<Route> {
        let rest = key.strip_prefix(&self.prefix)?.strip_prefix('/')?;
        match rest {
            "map" => Some(Route::Map),
            "hazards" => Some(Route::Hazards),
            "change" => Some(Route::Change),
            "health" => Some(Route::Health),
            _ => rest.strip_prefix("lamp/").map(|id| Route::Lamp(id.parse().ok())),
        }
    }
}

enum Route {
    Map,
    Hazards,
    Change,
    Health,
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
    monitor: Monitor,
    sightings: Subscriber<FifoChannelHandler<Sample>>,
    health: Publisher<'static>,
    /// How often the health report is published and kept, and when it
    /// last was; whether sightings came since.
    health_period: Duration,
    health_sent: Instant,
    health_dirty: bool,
    /// When the health was last kept in the state folder; whether
    /// sightings came since.
    health_saved: Instant,
    health_unsaved: bool,
    /// Lines for the log from before it was given one.
    notes: Vec<String>,
}

/// How often the registry publishes its health report when no lamp's
/// status changed.
pub const HEALTH_PERIOD: Duration = Duration::from_secs(5);

/// How often the registry keeps the health gathered in its state folder
/// when no lamp's status changed (a change is kept at once). A plant's
/// `health.json` runs to megabytes, which each report period would
/// rewrite; a registry killed loses at most this much of its readings.
pub const HEALTH_SAVE_PERIOD: Duration = Duration::from_secs(60);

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
        let every = format!("{}/sightings/**", keys.prefix);
        let sightings = session
            .declare_subscriber(every.clone())
            .wait()
            .map_err(setup(format!("subscriber {every}")))?;
        let health = session
            .declare_publisher(keys.health())
            .wait()
            .map_err(setup(format!("publisher {}", keys.health())))?;
        let mut notes = Vec::new();
        let mut monitor = Monitor::new(registry.map(), HealthConfig::default()).map_err(|e| ServiceError::Setup {
            what: "lamp health".to_owned(),
            message: e.to_string(),
        })?;
        match registry.load_health() {
            Ok(Some(state)) => monitor.restore(state),
            Ok(None) => {}
            // The map is what robots need: its health starts afresh.
            Err(e) => notes.push(format!("{e}: the lamp health starts afresh")),
        }
        Ok(Self {
            keys,
            registry,
            queryable,
            updates,
            _alive: alive,
            _session: session,
            monitor,
            sightings,
            health,
            health_period: HEALTH_PERIOD,
            health_sent: Instant::now(),
            health_dirty: false,
            health_saved: Instant::now(),
            health_unsaved: false,
            notes,
        })
    }

    /// Judges lamp health by `cfg`, publishing its report every `period`
    /// (and at once when a lamp's status changes).
    pub fn with_health(mut self, cfg: HealthConfig, period: Duration) -> Result<Self, HealthConfigError> {
        let state = self.monitor.state();
        self.monitor = Monitor::new(self.registry.map(), cfg)?;
        self.monitor.restore(state);
        self.health_period = period;
        Ok(self)
    }

    /// The lamp health as it stands.
    pub fn health_report(&self) -> HealthReport {
        self.monitor.report(self.registry.map_record().version, now_unix_s())
    }

    /// Opens a session on `endpoints` and serves `registry` on it (waiting
    /// for the router, when it only connects).
    pub fn open(endpoints: &Endpoints, keys: Keys, registry: Registry) -> Result<Self, ServiceError> {
        Self::open_until(endpoints, keys, registry, None)
    }

    /// As [`Server::open`], waiting for the router only until `deadline`
    /// (an error after it: no router answered).
    pub fn open_until(
        endpoints: &Endpoints,
        keys: Keys,
        registry: Registry,
        deadline: Option<Instant>,
    ) -> Result<Self, ServiceError> {
        let wait = deadline.map(|d| d.saturating_duration_since(Instant::now()));
        Self::new(open_service_session(endpoints, wait)?, keys, registry)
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
        self.run_with(deadline, log, &mut |_| {})
    }

    /// As [`Server::run`], handing each health report published to
    /// `on_health` as well (to publish it on ROS 2's `/diagnostics`).
    pub fn run_with(
        &mut self,
        deadline: Option<Instant>,
        log: &mut dyn FnMut(&str),
        on_health: &mut dyn FnMut(&HealthReport),
    ) -> Result<(), ServiceError> {
        for note in self.notes.drain(..) {
            log(&note);
        }
        // Short waits: the robots' sightings are taken between queries.
        let step = Duration::from_millis(50);
        loop {
            let wait = match deadline {
                Some(d) => match d.checked_duration_since(Instant::now()) {
                    Some(left) => left.min(step),
                    None => {
                        self.keep_health(log, on_health, true);
                        return Ok(());
                    }
                },
                None => step,
            };
            let query = self
                .queryable
                .recv_timeout(wait)
                .map_err(transport(&format!("{}/**", self.keys.prefix)))?;
            if let Some(query) = query {
                self.answer(&query, log);
            }
            self.take_sightings(log, on_health)?;
        }
    }

    /// The sightings waiting: gathered; a lamp whose status changed is
    /// logged and the report published at once, else every period.
    fn take_sightings(
        &mut self,
        log: &mut dyn FnMut(&str),
        on_health: &mut dyn FnMut(&HealthReport),
    ) -> Result<(), ServiceError> {
        let key = format!("{}/sightings/**", self.keys.prefix);
        let mut changed = false;
        while let Some(sample) = self.sightings.try_recv().map_err(transport(&key))? {
            let from = sample.key_expr().as_str().to_owned();
            match decode::<SightingsRecord>(&from, sample.payload()) {
                Ok(record) => {
                    self.health_dirty = true;
                    self.health_unsaved = true;
                    for c in self.monitor.sightings(&record, now_unix_s()) {
                        changed = true;
                        let name = self.registry.map().get(c.id).and_then(|l| l.name.clone());
                        log(&format!(
                            "lamp {}{}: {} -> {}{}{} (from {})",
                            c.id,
                            name.map(|n| format!(" ({n})")).unwrap_or_default(),
                            c.from.as_str(),
                            c.to.as_str(),
                            if c.findings.is_empty() { "" } else { ": " },
                            c.findings.join("; "),
                            record.robot
                        ));
                    }
                }
                // One robot's bad record costs only itself.
                Err(e) => log(&e.to_string()),
            }
        }
        let publish = changed || (self.health_dirty && self.health_sent.elapsed() >= self.health_period);
        let save = changed || (self.health_unsaved && self.health_saved.elapsed() >= HEALTH_SAVE_PERIOD);
        if publish || save {
            self.keep_health(log, on_health, save);
        }
        Ok(())
    }

    /// Publishes the health report and, with `save`, keeps the health
    /// gathered.
    fn keep_health(&mut self, log: &mut dyn FnMut(&str), on_health: &mut dyn FnMut(&HealthReport), save: bool) {
        if self.health_dirty {
            self.health_sent = Instant::now();
            self.health_dirty = false;
            let key = self.keys.health();
            let report = self.health_report();
            on_health(&report);
            match serde_json::to_string(&report) {
                Ok(text) => {
                    if let Err(e) = self.health.put(text).wait() {
                        log(&format!("{key}: the report could not be published: {e}"));
                    }
                }
                Err(e) => log(&format!("{key}: {e}")),
            }
        }
        if !(save && self.health_unsaved) {
            return;
        }
        self.health_saved = Instant::now();
        self.health_unsaved = false;
        if let Err(e) = self.registry.save_health(&self.monitor.state()) {
            log(&format!("the lamp health could not be kept: {e}"));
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
            Some(Route::Health) => json(&self.health_report()),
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
                                if reply.version != before {
                                    self.monitor.replace_map(self.registry.map());
                                    if let Err(e) = self.publish() {
                                        log(&e.to_string());
                                    }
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

    /// A client on a session of its own on `endpoints`, a peer: it opens
    /// without them and keeps trying (a robot's locator).
    pub fn open(endpoints: &Endpoints, keys: Keys, timeout: Duration) -> Result<Self, ServiceError> {
        Ok(Self::new(open_session(endpoints)?, keys, timeout))
    }

    /// A client for a command: when it only connects, a Zenoh client of
    /// its router (routed to the registry at once), failing at once if
    /// the router is not reachable.
    pub fn connect(endpoints: &Endpoints, keys: Keys, timeout: Duration) -> Result<Self, ServiceError> {
        Ok(Self::new(open_as(endpoints, Mode::Tool)?, keys, timeout))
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

    /// The lamp health report.
    pub fn health(&self) -> Result<HealthReport, ServiceError> {
        self.ask(&self.keys.health(), None)
    }

    /// A publisher of `robot`'s sightings.
    pub fn sightings_publisher(&self, robot: &str) -> Result<SightingsPublisher, ServiceError> {
        let key = self.keys.sightings(robot)?;
        let publisher = self
            .session
            .declare_publisher(key.clone())
            .wait()
            .map_err(setup(format!("publisher {key}")))?;
        Ok(SightingsPublisher {
            key,
            publisher,
            _session: self.session.clone(),
        })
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

/// A robot's sightings, published to the registry.
pub struct SightingsPublisher {
    key: String,
    publisher: Publisher<'static>,
    _session: zenoh::Session,
}

impl SightingsPublisher {
    /// Publishes one image's sightings (dropped by Zenoh when no registry
    /// listens).
    pub fn put(&self, record: &SightingsRecord) -> Result<(), ServiceError> {
        let text = serde_json::to_string(record).map_err(transport(&self.key))?;
        self.publisher.put(text).wait().map_err(transport(&self.key))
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
        assert!(matches!(k.route(&k.health()), Some(Route::Health)));
        assert_eq!(
            k.sightings("/fleet/robot3/").unwrap(),
            "plant/a/registry/sightings/fleet/robot3"
        );
        assert!(k.route(&k.sightings("r1").unwrap()).is_none());
        for bad in ["", "/", "r*", "a//b"] {
            assert!(k.sightings(bad).is_err(), "{bad:?}");
        }
        assert!(k.route("plant/a/registryx/map").is_none());
        for bad in ["", "/vlp", "vlp/*", "vlp/**/x", "a//b"] {
            assert!(Keys::new(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn a_registry_or_a_tool_with_no_endpoint_is_refused_by_name() {
        // Regression: such a session was a client with nothing to connect
        // to, and Zenoh's own error did not say which flag was missing.
        let none = Endpoints::default();
        for mode in [Mode::Service(None), Mode::Tool] {
            let e = open_as(&none, mode).err().unwrap();
            assert!(e.to_string().contains("no endpoint"), "{e}");
        }
        assert!(!none.waits_for_router() && none.reach_nobody());
        let router = Endpoints {
            connect: vec!["tcp/127.0.0.1:7447".to_owned()],
            ..Endpoints::default()
        };
        assert!(router.waits_for_router() && !router.reach_nobody());
        let both = Endpoints {
            listen: vec!["tcp/127.0.0.1:7448".to_owned()],
            ..router.clone()
        };
        assert!(!both.waits_for_router());
    }
}
