//! `vlp registry`: the plant's lamp registry served to a fleet over Zenoh
//! (`serve`), and the tools that ask it and change it. The logic is
//! `vlp-registry`'s (`store`, `service`); this reads the flags and prints.
//! Built with the `ros2` feature.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use vlp_app::live::HealthPublisher;
use vlp_core::LampMap;
use vlp_registry::health::HealthConfig;
use vlp_registry::service::{Client, DEFAULT_PREFIX, Endpoints, Keys, Server};
use vlp_registry::store::{ChangeReply, ChangeRequest, Registry, now_unix_s};
use vlp_ros::live::{Connection, Middleware};

use crate::inputs::{CheckFlags, deadline, seconds};

#[derive(clap::Subcommand)]
pub enum Command {
    /// Serve the map, each lamp and the hazard notes, take changes (each new map checked for the camera, then persisted), publish every new version.
    Serve(ServeArgs),
    /// Print the registry's current version (without the map), a lamp's entry (--lamp) or the hazard notes (--hazards): one JSON line.
    Show(ShowArgs),
    /// Write the registry's current map to a file.
    Fetch(FetchArgs),
    /// Set or clear a lamp's hazard note.
    SetHazard(SetHazardArgs),
    /// Replace the registry's map with a new one (re-surveyed, re-commissioned); the registry takes it only if it passes its check.
    Load(LoadArgs),
    /// Print each new version as the registry publishes it: one JSON line each (without the map).
    Watch(WatchArgs),
    /// Print the lamps' health the registry gathers from the robots' sightings: dead, dim and drifting lamps.
    Report(ReportArgs),
}

/// How to reach the registry.
#[derive(clap::Args)]
pub struct Net {
    /// Zenoh endpoint to connect to (repeatable), e.g. tcp/192.168.1.10:7447 for the plant's router.
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// Zenoh endpoint to listen on (repeatable), e.g. tcp/127.0.0.1:7448.
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// A Zenoh configuration file (JSON5: mode, access control, TLS); --connect and --listen are added to it. Without it: multicast scouting and gossip off; with --connect alone a client of its router (`serve` waiting for it), else a peer.
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    /// The registry's key prefix.
    #[arg(long, value_name = "KEY", default_value = DEFAULT_PREFIX)]
    prefix: String,
}

impl Net {
    fn endpoints(&self) -> Result<(Endpoints, Keys)> {
        let endpoints = Endpoints {
            connect: self.connect.clone(),
            listen: self.listen.clone(),
            config_file: self.zenoh_config.clone(),
        };
        if endpoints.reach_nobody() {
            bail!("give --connect ENDPOINT (the plant's router), --listen ENDPOINT or --zenoh-config FILE");
        }
        let keys = Keys::new(&self.prefix)?;
        Ok((endpoints, keys))
    }
}

/// A client's flags: the network and how long to wait.
#[derive(clap::Args)]
pub struct Ask {
    #[command(flatten)]
    net: Net,
    /// Seconds to wait for the registry's answer.
    #[arg(long, value_name = "S", default_value_t = 5.0)]
    timeout: f64,
}

impl Ask {
    fn client(&self) -> Result<Client> {
        let timeout = seconds("--timeout", self.timeout)?;
        let (endpoints, keys) = self.net.endpoints()?;
        Ok(Client::connect(&endpoints, keys, timeout)?)
    }
}

#[derive(clap::Args)]
pub struct ServeArgs {
    /// The folder the registry keeps its state in (made if missing): a restarted registry serves the last version from it.
    #[arg(long, value_name = "DIR")]
    state: PathBuf,
    /// The map to start a new registry with; with a folder that has state already, it must be the map held there.
    #[arg(long, value_name = "MAP")]
    map: Option<PathBuf>,
    #[command(flatten)]
    checks: CheckFlags,
    #[command(flatten)]
    net: Net,
    /// Stop after this many seconds (default: run until killed).
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    #[command(flatten)]
    health: HealthFlags,
}

/// How the registry judges its lamps' health from the robots' sightings.
#[derive(clap::Args)]
pub struct HealthFlags {
    /// Seconds between health reports when no lamp's status changed (a change is published at once).
    #[arg(long, value_name = "S", default_value_t = 5.0)]
    health_period: f64,
    /// A lamp expected in view this many times in a row, and not seen, is dead ...
    #[arg(long, value_name = "N", default_value_t = HealthConfig::default().dead_misses)]
    dead_misses: u32,
    /// ... if those misses span at least this many seconds.
    #[arg(long, value_name = "S", default_value_t = HealthConfig::default().dead_span_s)]
    dead_span: f64,
    /// A lamp below this fraction of the level a robot saw it at before is dim.
    #[arg(long, value_name = "RATIO", default_value_t = HealthConfig::default().dim_ratio)]
    dim_ratio: f64,
    /// A lamp whose tone strays more than this fraction of its tolerance band from the map's is drifting.
    #[arg(long, value_name = "FRACTION", default_value_t = HealthConfig::default().drift_band_fraction)]
    drift_band_fraction: f64,
    /// Publish the health on ROS 2's /diagnostics too (diagnostic_msgs, for rqt_robot_monitor and the aggregator), over rmw_zenoh.
    #[arg(long)]
    ros_diagnostics: bool,
    /// Zenoh endpoint of the ROS 2 graph to publish the diagnostics to (repeatable); default: --connect's, else rmw_zenoh's own (a router at tcp/localhost:7447).
    #[arg(long, value_name = "ENDPOINT", requires = "ros_diagnostics")]
    ros_connect: Vec<String>,
    /// ROS domain id of the diagnostics.
    #[arg(long, value_name = "N", default_value_t = 0, env = "ROS_DOMAIN_ID")]
    ros_domain_id: u16,
}

impl HealthFlags {
    fn config(&self) -> HealthConfig {
        HealthConfig {
            dead_misses: self.dead_misses,
            dead_span_s: self.dead_span,
            dim_ratio: self.dim_ratio,
            drift_band_fraction: self.drift_band_fraction,
            ..HealthConfig::default()
        }
    }
}

#[derive(clap::Args)]
pub struct ReportArgs {
    #[command(flatten)]
    ask: Ask,
    /// Every lamp, not only those found dead, dim or drifting.
    #[arg(long)]
    all: bool,
    /// The report as one JSON line.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
pub struct ShowArgs {
    #[command(flatten)]
    ask: Ask,
    /// The entry of this lamp (LED-ID).
    #[arg(long, value_name = "ID", conflicts_with = "hazards")]
    lamp: Option<u16>,
    /// The hazard notes.
    #[arg(long)]
    hazards: bool,
}

#[derive(clap::Args)]
pub struct FetchArgs {
    #[command(flatten)]
    ask: Ask,
    /// Where to write the map (TOML).
    #[arg(short, long, value_name = "FILE")]
    output: PathBuf,
}

#[derive(clap::Args)]
pub struct SetHazardArgs {
    #[command(flatten)]
    ask: Ask,
    /// The lamp (LED-ID).
    #[arg(long, value_name = "ID")]
    lamp: u16,
    /// The note (what the lamp warns of: stairs, a spill, a hot pipe).
    #[arg(
        long,
        value_name = "TEXT",
        required_unless_present = "clear",
        conflicts_with = "clear"
    )]
    note: Option<String>,
    /// Clear the lamp's note instead.
    #[arg(long)]
    clear: bool,
    /// Only if the registry is still at this version (the one the change was made from).
    #[arg(long, value_name = "V")]
    if_version: Option<u64>,
}

#[derive(clap::Args)]
pub struct LoadArgs {
    /// The new map (TOML).
    map: PathBuf,
    #[command(flatten)]
    ask: Ask,
    /// Only if the registry is still at this version.
    #[arg(long, value_name = "V")]
    if_version: Option<u64>,
}

#[derive(clap::Args)]
pub struct WatchArgs {
    #[command(flatten)]
    net: Net,
    /// Stop after this many versions.
    #[arg(long, value_name = "N")]
    count: Option<usize>,
    /// Stop after this many seconds (default: run until killed).
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
}

fn json_line<T: serde::Serialize>(value: &T) -> Result<()> {
    crate::emit(&(serde_json::to_string(value)? + "\n"))
}

pub fn run(command: &Command) -> Result<()> {
    match command {
        Command::Serve(a) => serve(a),
        Command::Show(a) => {
            let client = a.ask.client()?;
            match (a.lamp, a.hazards) {
                (Some(id), _) => json_line(&client.lamp(id)?),
                (None, true) => json_line(&client.hazards()?),
                (None, false) => json_line(&client.map()?.summary()),
            }
        }
        Command::Fetch(a) => {
            let record = a.ask.client()?.map()?;
            // Read back before writing: a map that does not validate is not written.
            record.map("the registry's map")?;
            std::fs::write(&a.output, &record.map_toml)
                .with_context(|| format!("cannot write {}", a.output.display()))?;
            eprintln!(
                "vlp registry fetch: version {} ({} lamps, fingerprint {}) written to {}",
                record.version,
                record.lamps,
                record.fingerprint,
                a.output.display()
            );
            Ok(())
        }
        Command::SetHazard(a) => {
            let request = ChangeRequest::SetHazard {
                lamp: a.lamp,
                note: if a.clear { None } else { a.note.clone() },
                if_version: a.if_version,
            };
            changed(&a.ask.client()?.change(&request)?)
        }
        Command::Load(a) => {
            // Read here first: a file that is not a map is named before
            // anything is sent.
            let map = LampMap::load(&a.map)?;
            let request = ChangeRequest::Load {
                map_toml: map.to_toml_string(),
                origin: a.map.display().to_string(),
                if_version: a.if_version,
            };
            changed(&a.ask.client()?.change(&request)?)
        }
        Command::Watch(a) => {
            let (endpoints, keys) = a.net.endpoints()?;
            let key = keys.updates();
            let updates = Client::connect(&endpoints, keys, Duration::from_secs(1))?.updates()?;
            eprintln!("vlp registry watch: following {key}");
            let end = deadline(a.duration)?;
            let mut seen = 0;
            while a.count.is_none_or(|n| seen < n) {
                let wait = match end {
                    Some(d) if Instant::now() >= d => break,
                    Some(d) => (d - Instant::now()).min(Duration::from_millis(500)),
                    None => Duration::from_millis(500),
                };
                if let Some(record) = updates.next(wait)? {
                    json_line(&record.summary())?;
                    seen += 1;
                }
            }
            Ok(())
        }
        Command::Report(a) => {
            let report = a.ask.client()?.health()?;
            match a.json {
                true => json_line(&report),
                false => crate::emit(&report.table(a.all)),
            }
        }
    }
}

/// Prints a change's reply; a refused change is the command's failure.
fn changed(reply: &ChangeReply) -> Result<()> {
    json_line(reply)?;
    for f in &reply.findings {
        eprintln!("vlp registry: {} [{}]: {}", f.severity, f.kind, f.message);
    }
    if !reply.accepted {
        bail!("refused: {}", reply.message);
    }
    eprintln!("vlp registry: {}", reply.message);
    Ok(())
}

fn serve(a: &ServeArgs) -> Result<()> {
    let (endpoints, keys) = a.net.endpoints()?;
    let map = a.map.as_ref().map(LampMap::load).transpose()?;
    let registry = Registry::open(&a.state, map, a.checks.config()?, now_unix_s())?;
    let end = deadline(a.duration)?;
    let r = registry.map_record();
    eprintln!(
        "vlp registry serve: version {} of {} lamps (fingerprint {}, {} warning(s) of the check) from {}, under {}/",
        r.version,
        r.lamps,
        r.fingerprint,
        registry.warnings().len(),
        a.state.display(),
        a.net.prefix.trim_end_matches('/')
    );
    let connect = endpoints.connect.clone();
    let period = seconds("--health-period", a.health.health_period)?;
    let log = |line: &str| eprintln!("vlp registry serve: {line}");
    if endpoints.waits_for_router() {
        log(&format!("waiting for the router at {}", connect.join(", ")));
    }
    // --duration bounds the wait too: a script's registry whose router never
    // came ends, as a failure.
    let waits = endpoints.waits_for_router() && end.is_some();
    let server = Server::open_until(&endpoints, keys, registry, end).with_context(|| match waits {
        true => format!("no router answered at {} within --duration", connect.join(", ")),
        false => "the registry's Zenoh session".to_owned(),
    })?;
    let mut server = server.with_health(a.health.config(), period)?;
    log("serving");
    let mut diagnostics = match a.health.ros_diagnostics {
        true => {
            let connection = Connection {
                domain_id: a.health.ros_domain_id,
                connect: match a.health.ros_connect.is_empty() {
                    true => connect,
                    false => a.health.ros_connect.clone(),
                },
                listen: Vec::new(),
                middleware: Middleware::Zenoh,
            };
            let publisher = HealthPublisher::open(&connection)?;
            log(&format!(
                "publishing the lamps' health on /diagnostics (domain {})",
                a.health.ros_domain_id
            ));
            Some(publisher)
        }
        false => None,
    };
    server.run_with(end, &mut |line| log(line), &mut |report| {
        if let Some(p) = &mut diagnostics
            && let Err(e) = p.publish(report)
        {
            log(&format!("/diagnostics: {e}"));
        }
    })?;
    Ok(())
}
