//! `vlp lamps`: the lamp registry and commissioning (check a map against a
//! camera, plan tones for a plant, make each lamp's signed configuration
//! commands, make an installation key). The logic is `vlp-registry`'s and
//! `vlp-lamp`'s; this reads the files and prints.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use vlp_core::{CameraInfo, LampMap, MacAddress};
use vlp_lamp::Timer;
use vlp_registry::records::{CommandRecord, FindingRecord, SendRecord};
use vlp_registry::{PlanConfig, Severity};

use crate::inputs::{CheckFlags, Viewpoint, parse_timer};

#[derive(clap::Subcommand)]
pub enum Command {
    /// Check a map for a camera: tones it cannot tell apart between lamps seen together, lamps whose images merge, tones out of its band, declared hazards with no warning lamp.
    Check(CheckArgs),
    /// Give tones to lamp positions so that lamps seen together are far apart in tone; writes a map.
    Plan(PlanArgs),
    /// Make each lamp's signed configuration commands (set ID, tone, position, hazard; commit): one JSON line per command.
    Config(ConfigArgs),
    /// How many ID bits coded lamps (OOK-1 frames) can carry with a camera: a table over lamp sizes and distances.
    Capacity(CapacityArgs),
    /// Make a new random installation key (32 bytes, hex) for `vlp lamps config`.
    Key(KeyArgs),
    /// Measure each lamp's real tone over recordings, each lamp identified by where it is (the frame's pose from its recognised lamps, or a known place), and write the map with the measured tones and the tolerances they justify.
    Measure(MeasureArgs),
    /// Send the commands of `vlp lamps config` to the lamps over Bluetooth LE (feature `ble`), or to simulated lamps (`--dry-run`): in order, each lamp's signed reply checked; a lamp stops at its first refused command, so it is never committed half-configured. One JSON line per lamp.
    Send(SendArgs),
}

#[derive(clap::Args)]
pub struct MeasureArgs {
    #[command(flatten)]
    files: crate::inputs::MapCamera,
    /// Frames (image files, or folders of them) of the lamps to measure.
    #[arg(required = true)]
    recordings: Vec<PathBuf>,
    /// The camera's known place, X,Y (its optical centre's floor position, metres) or X,Y,YAW (radians): the lamps are identified from there instead of from each frame's recognised lamps.
    #[arg(long, value_name = "X,Y[,YAW]")]
    at: Option<String>,
    /// Relative frequency drift to allow for beyond the measurement (temperature, ageing).
    #[arg(long, value_name = "FRACTION", default_value_t = 0.002)]
    frequency_drift: f64,
    /// Duty drift to allow for beyond the measurement.
    #[arg(long, value_name = "DUTY", default_value_t = 0.01)]
    duty_drift: f64,
    /// Readings a lamp needs for its measured tone to be written (with fewer it keeps the map's): 1 for a single photo.
    #[arg(long, value_name = "N", default_value_t = 3, value_parser = clap::value_parser!(u16).range(1..))]
    min_readings: u16,
    /// The measured map to write (TOML).
    #[arg(short, long)]
    output: PathBuf,
}

#[derive(clap::Args)]
pub struct CheckArgs {
    /// The lamp map (TOML).
    map: PathBuf,
    #[command(flatten)]
    checks: CheckFlags,
    /// One JSON object a finding instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
pub struct PlanArgs {
    /// Lamp positions: a text file with one `x, y, z` (metres, `map` frame) a line; `#` starts a comment.
    #[arg(long, value_name = "FILE", conflicts_with = "grid", required_unless_present = "grid")]
    positions: Option<PathBuf>,
    /// A rectangular grid of NX x NY lamps instead (with --spacing and --ceiling).
    #[arg(long, value_name = "NXxNY", requires_all = ["spacing", "ceiling"])]
    grid: Option<String>,
    /// Grid spacing, metres.
    #[arg(long, value_name = "METRES")]
    spacing: Option<f64>,
    /// Height of the lamps of the grid, metres.
    #[arg(long, value_name = "Z")]
    ceiling: Option<f64>,
    /// The grid's first lamp, `map` x,y.
    #[arg(long, value_name = "X,Y", default_value = "0,0", value_parser = parse_pair)]
    origin: [f64; 2],
    #[command(flatten)]
    viewpoint: Viewpoint,
    /// Lamp diameter, metres.
    #[arg(long, value_name = "METRES", default_value_t = 0.15)]
    diameter: f64,
    /// The first LED-ID (then in order).
    #[arg(long, value_name = "ID", default_value_t = 1)]
    first_id: u16,
    /// The first lamp's BLE MAC; the others count up from it (without it, the map has no MACs).
    #[arg(long, value_name = "MAC")]
    first_mac: Option<MacAddress>,
    /// The map to write.
    #[arg(short, long, value_name = "MAP.toml")]
    output: PathBuf,
}

#[derive(clap::Args)]
pub struct ConfigArgs {
    /// The lamp map (TOML); every lamp needs a `mac`.
    map: PathBuf,
    /// The installation key file (64 hex digits, from `vlp lamps key`).
    #[arg(long, value_name = "FILE")]
    key: PathBuf,
    /// The first command counter (each lamp accepts only counters above the last one it took; default: microseconds since 1970, so later runs always count higher).
    #[arg(long, value_name = "N")]
    counter: Option<u64>,
    /// The lamps' controller timer: CLOCK_HZ,COUNTER_BITS,MAX_PRESCALER.
    #[arg(long, value_name = "HZ,BITS,DIV", default_value = "16000000,16,128", value_parser = parse_timer)]
    timer: Timer,
}

#[derive(clap::Args)]
pub struct CapacityArgs {
    /// The camera (ROS camera_info YAML with line_time and exposure_time).
    #[arg(long)]
    camera: PathBuf,
    /// Rows a chip spans (the chip rate is 1 / (rows * line_time); at least 2).
    #[arg(long, value_name = "ROWS", default_value_t = 2.5)]
    rows_per_chip: f64,
    /// Lamp diameters, metres.
    #[arg(long, value_name = "M,M,...", value_delimiter = ',', default_values_t = [0.15, 0.25, 0.4])]
    diameters: Vec<f64>,
    /// Distances from the camera up to the lamps, metres.
    #[arg(long, value_name = "M,M,...", value_delimiter = ',', default_values_t = [2.0, 3.0, 4.0, 5.0, 6.0])]
    distances: Vec<f64>,
}

#[derive(clap::Args)]
pub struct SendArgs {
    /// The commands (JSON lines from `vlp lamps config`).
    commands: PathBuf,
    /// The installation key file: each lamp's reply is signed with its key.
    #[arg(long, value_name = "FILE")]
    key: PathBuf,
    /// Only these lamps: LED-IDs or MACs.
    #[arg(long, value_name = "ID|MAC,...", value_delimiter = ',')]
    only: Vec<String>,
    /// Send to lamps simulated by the firmware's own logic, fresh from the factory, instead of over Bluetooth: checks a commissioning file (keys, counters, values) before it goes to the plant.
    #[arg(long)]
    dry_run: bool,
    /// The simulated lamps' controller timer (--dry-run): CLOCK_HZ,COUNTER_BITS,MAX_PRESCALER.
    #[arg(long, value_name = "HZ,BITS,DIV", default_value = "16000000,16,128", value_parser = parse_timer)]
    timer: Timer,
    /// The Bluetooth adapter, by index (0 is the first).
    #[arg(long, value_name = "N", default_value_t = 0)]
    adapter: usize,
    /// Seconds allowed for each scan, connection and reply.
    #[arg(long, value_name = "S", default_value_t = 10.0)]
    timeout: f64,
}

#[derive(clap::Args)]
pub struct KeyArgs {
    /// Where to write the key (created; never overwritten).
    #[arg(short, long, value_name = "FILE")]
    output: PathBuf,
}

fn parse_pair(s: &str) -> Result<[f64; 2], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>().map_err(|e| format!("`{p}`: {e}")))
        .collect::<Result<_, _>>()?;
    match v[..] {
        [x, y] if x.is_finite() && y.is_finite() => Ok([x, y]),
        _ => Err("give X,Y".into()),
    }
}

pub fn run(command: &Command) -> Result<()> {
    match command {
        Command::Check(a) => check(a),
        Command::Plan(a) => plan(a),
        Command::Config(a) => config(a),
        Command::Key(a) => key(a),
        Command::Capacity(a) => capacity(a),
        Command::Send(a) => send(a),
        Command::Measure(a) => measure(a),
    }
}

fn send(args: &SendArgs) -> Result<()> {
    use vlp_registry::send::{LampLink, SimulatedLamps, read_commands, send_all};
    let key = vlp_registry::files::read_key(&args.key)?;
    let mut commands = read_commands(&args.commands)?;
    if !args.only.is_empty() {
        let mut wanted = Vec::new();
        for o in &args.only {
            match (o.parse::<u64>(), o.parse::<MacAddress>()) {
                (Ok(id), _) => wanted.push((Some(id), None)),
                (_, Ok(mac)) => wanted.push((None, Some(mac.0))),
                _ => bail!("--only {o}: neither an LED-ID nor a MAC address"),
            }
        }
        commands.retain(|c| wanted.iter().any(|&(id, mac)| id == Some(c.id) || mac == Some(c.mac)));
        if commands.is_empty() {
            bail!(
                "{}: no commands for --only {}",
                args.commands.display(),
                args.only.join(",")
            );
        }
    }
    if !(args.timeout.is_finite() && args.timeout > 0.0) {
        bail!("--timeout {}: a positive number of seconds", args.timeout);
    }
    let mut link: Box<dyn LampLink> = if args.dry_run {
        Box::new(SimulatedLamps::new(key, args.timer))
    } else {
        ble_link(args)?
    };
    let outcomes = send_all(&commands, &key, link.as_mut());
    for e in outcomes.iter().filter_map(|o| o.disconnect_error.as_deref()) {
        eprintln!("vlp lamps send: {e}");
    }
    let records: Vec<SendRecord> = outcomes.iter().map(SendRecord::from).collect();
    crate::emit(&json_lines(&records)?)?;
    let failed: Vec<String> = outcomes
        .iter()
        .filter(|o| o.error.is_some())
        .map(|o| format!("{} ({})", o.id, MacAddress(o.mac)))
        .collect();
    let how = if args.dry_run {
        "simulated lamps"
    } else {
        "Bluetooth LE"
    };
    if !failed.is_empty() {
        bail!(
            "{} of {} lamps not configured over {how}: {}",
            failed.len(),
            outcomes.len(),
            failed.join(", ")
        );
    }
    eprintln!(
        "vlp lamps send: {} lamps configured over {how}, {} commands accepted",
        outcomes.len(),
        outcomes.iter().map(|o| o.accepted.len()).sum::<usize>()
    );
    Ok(())
}

#[cfg(feature = "ble")]
fn ble_link(args: &SendArgs) -> Result<Box<dyn vlp_registry::send::LampLink>> {
    let link = vlp_registry::ble::BleLink::open(args.adapter, std::time::Duration::from_secs_f64(args.timeout))?;
    Ok(Box::new(link))
}

#[cfg(not(feature = "ble"))]
fn ble_link(_: &SendArgs) -> Result<Box<dyn vlp_registry::send::LampLink>> {
    bail!("this vlp is built without Bluetooth: build it with `--features ble`, or check the file with --dry-run")
}

fn capacity(args: &CapacityArgs) -> Result<()> {
    let camera = CameraInfo::load(&args.camera)?;
    if !(args.rows_per_chip >= 2.0 && args.rows_per_chip.is_finite()) {
        bail!("--rows-per-chip {}: at least 2 rows a chip", args.rows_per_chip);
    }
    if let Some(bad) = args
        .diameters
        .iter()
        .chain(&args.distances)
        .find(|v| !(v.is_finite() && **v > 0.0))
    {
        bail!("{bad}: diameters and distances are positive metres");
    }
    let rate = 1.0 / (args.rows_per_chip * camera.line_time_s);
    let mut text = format!(
        "OOK-1 capacity of `{}`: {} rows a chip ({rate:.0} chips/s); ID bits (IDs) by lamp diameter and distance\n\n| diameter |",
        camera.name, args.rows_per_chip
    );
    for d in &args.distances {
        let _ = write!(text, " {d} m |");
    }
    text.push_str("\n| --- |");
    text.push_str(&" --- |".repeat(args.distances.len()));
    text.push('\n');
    for dia in &args.diameters {
        let _ = write!(text, "| {dia} m |");
        for d in &args.distances {
            let bits = vlp_registry::code_capacity_bits(&camera, *dia, *d, args.rows_per_chip);
            if bits == 0 {
                text.push_str(" none |");
            } else {
                let _ = write!(text, " {bits} ({}) |", 1u64 << bits);
            }
        }
        text.push('\n');
    }
    crate::emit(&text)
}

fn check(args: &CheckArgs) -> Result<()> {
    let map = LampMap::load(&args.map)?;
    let cfg = args.checks.config()?;
    let findings = vlp_registry::check(&map, &cfg);
    let mut text = String::new();
    if args.json {
        let records: Vec<FindingRecord> = findings.iter().map(FindingRecord::from).collect();
        text = json_lines(&records)?;
    } else {
        for f in &findings {
            let _ = writeln!(text, "{} [{}]: {}", f.severity.name(), f.kind, f.message);
        }
    }
    crate::emit(&text)?;
    let errors = findings.iter().filter(|f| f.severity == Severity::Error).count();
    eprintln!(
        "vlp lamps check: {}: {} lamps, {errors} error(s), {} warning(s)",
        args.map.display(),
        map.lamps().len(),
        findings.len() - errors
    );
    if errors > 0 {
        bail!("{}: {errors} error(s) (listed on stdout)", args.map.display());
    }
    Ok(())
}

/// Reads a hazards file, naming the file, the entry and the field.
fn plan(args: &PlanArgs) -> Result<()> {
    let positions = match (&args.positions, &args.grid) {
        (Some(p), _) => vlp_registry::files::read_positions(p)?,
        (None, Some(g)) => {
            let (nx, ny) = g
                .split_once(['x', 'X'])
                .and_then(|(a, b)| Some((a.trim().parse::<usize>().ok()?, b.trim().parse::<usize>().ok()?)))
                .filter(|&(a, b)| a > 0 && b > 0 && a * b <= 65_536)
                .with_context(|| format!("--grid {g}: give NXxNY, e.g. 10x10"))?;
            let (Some(s), Some(z)) = (args.spacing, args.ceiling) else {
                bail!("--grid needs --spacing and --ceiling");
            };
            if !(s.is_finite() && s > 0.0 && z.is_finite()) {
                bail!("--spacing must be positive metres and --ceiling finite");
            }
            vlp_registry::plan::grid_positions(nx, ny, s, z, args.origin)?
        }
        (None, None) => bail!("give --positions FILE or --grid NXxNY"),
    };
    let mut cfg = PlanConfig::new(args.viewpoint.load()?);
    cfg.diameter_m = args.diameter;
    cfg.first_id = args.first_id;
    let (map, report) = vlp_registry::plan(&positions, &cfg)?;
    let map = match args.first_mac {
        Some(first) => vlp_registry::plan::with_consecutive_macs(&map, first)?,
        None => map,
    };
    map.save(&args.output)?;
    eprintln!(
        "vlp lamps plan: {} lamps written to {}: {} candidate tones for {:.0}-row lamp images; up to {} lamps in one view; \
         the closest tones of lamps seen together are {:.2} times the separation this camera needs",
        map.lamps().len(),
        args.output.display(),
        report.tones,
        report.rows,
        report.max_covisible,
        report.min_covisible_separation
    );
    Ok(())
}

fn config(args: &ConfigArgs) -> Result<()> {
    let map = LampMap::load(&args.map)?;
    let key = vlp_registry::files::read_key(&args.key)?;
    let counter = match args.counter {
        Some(c) => c,
        None => std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .context("the system clock is before 1970: give --counter")?
            .as_micros() as u64,
    };
    let all = vlp_registry::commission(&map, &key, &args.timer, counter)
        .with_context(|| format!("{}: cannot commission", args.map.display()))?;
    crate::emit(&json_lines(&CommandRecord::of_all(&all))?)?;
    let last = all.last().and_then(|l| l.frames.last()).map_or(counter, |f| f.0);
    eprintln!(
        "vlp lamps config: {} lamps, {} commands, counters {counter} to {last}: write each `frame` (hex) to the lamp's configuration characteristic, in order",
        all.len(),
        all.iter().map(|l| l.frames.len()).sum::<usize>()
    );
    Ok(())
}

fn key(args: &KeyArgs) -> Result<()> {
    use std::io::{Read as _, Write as _};
    let mut key = [0u8; 32];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut key))
        .context("cannot read /dev/urandom for the key")?;
    let hex = vlp_registry::send::to_hex(&key);
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt as _;
        options.mode(0o600);
    }
    let mut file = options.open(&args.output).with_context(|| {
        format!(
            "cannot create {} (an existing key is never overwritten)",
            args.output.display()
        )
    })?;
    writeln!(file, "{hex}").with_context(|| format!("cannot write {}", args.output.display()))?;
    eprintln!(
        "vlp lamps key: a new installation key in {} (keep it secret: it configures every lamp)",
        args.output.display()
    );
    Ok(())
}

/// `X,Y` or `X,Y,YAW`.
fn parse_place(text: &str) -> Result<vlp_pipeline::measure::KnownPlace> {
    let v: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>().ok().filter(|v| v.is_finite()))
        .collect::<Option<_>>()
        .with_context(|| format!("--at {text}: not numbers"))?;
    match v.as_slice() {
        [x, y] => Ok(vlp_pipeline::measure::KnownPlace {
            xy: [*x, *y],
            yaw: None,
        }),
        [x, y, yaw] => Ok(vlp_pipeline::measure::KnownPlace {
            xy: [*x, *y],
            yaw: Some(*yaw),
        }),
        _ => bail!("--at {text}: give X,Y or X,Y,YAW"),
    }
}

fn measure(args: &MeasureArgs) -> Result<()> {
    let (map, camera) = args.files.load()?;
    let limits = args.files.read_limits(&camera);
    let place = args.at.as_deref().map(parse_place).transpose()?;
    for (flag, v) in [
        ("--frequency-drift", args.frequency_drift),
        ("--duty-drift", args.duty_drift),
    ] {
        if !(v.is_finite() && (0.0..0.2).contains(&v)) {
            bail!("{flag} {v}: out of range [0, 0.2)");
        }
    }
    let cfg = vlp_pipeline::measure::MeasureConfig {
        frequency_drift: args.frequency_drift,
        duty_drift: args.duty_drift,
        min_readings: usize::from(args.min_readings),
        ..vlp_pipeline::measure::MeasureConfig::default()
    };
    let files = vlp_app::source::all_image_files(&args.recordings)?;
    let log = |m: &str| eprintln!("vlp lamps measure: {m}");
    let survey = vlp_app::commissioning::survey_files(&map, &camera, &limits, &files, place, cfg, &log)?;
    eprintln!(
        "vlp lamps measure: {} frame(s) read, {} skipped; {} of {} lamp(s) measured",
        survey.frames_read,
        survey.frames_skipped,
        survey
            .tones
            .iter()
            .filter(|t| t.readings >= survey.min_readings)
            .count(),
        map.lamps().len()
    );
    for line in survey.lamp_lines(&map) {
        eprintln!("  {line}");
    }
    for (a, b) in survey.overlapping_bands() {
        eprintln!(
            "vlp lamps measure: warning: lamps {a} and {b} have overlapping bands: `vlp lamps check` says whether they are ever seen together"
        );
    }
    survey.measured.save(&args.output)?;
    eprintln!("vlp lamps measure: wrote {}", args.output.display());
    Ok(())
}

/// Records as JSON lines.
fn json_lines<T: serde::Serialize>(records: &[T]) -> Result<String> {
    let mut text = String::new();
    for r in records {
        text.push_str(&serde_json::to_string(r)?);
        text.push('\n');
    }
    Ok(text)
}
