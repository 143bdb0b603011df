//! Sending the signed configuration commands of `vlp lamps config` to
//! lamps: each lamp's commands in order over a [`LampLink`], each reply
//! checked (the lamp signs it) before the next command goes.
//!
//! Two links: Bluetooth LE (feature `ble`, `crate::ble`), and lamps
//! simulated in this process by the firmware's own logic (`vlp-lamp`), for
//! a dry run of a commissioning file before anyone climbs a ladder.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use vlp_core::MacAddress;
use vlp_lamp::protocol::{
    COMMAND_MAX, Command, Lamp, ProtocolError, REPLY_MAX, decode_command, decode_reply, lamp_key,
};
use vlp_lamp::{Boot, Timer};

use crate::commission::command_name;

/// One line of a commands file.
#[derive(Debug, Clone, PartialEq)]
pub struct CommandLine {
    /// Its line number in the file (1-based), for messages.
    pub line: usize,
    /// The lamp's LED-ID.
    pub id: u64,
    /// The lamp's MAC.
    pub mac: [u8; 6],
    /// The command's name (`set_id`, `commit`, ...).
    pub command: String,
    /// The command's counter.
    pub counter: u64,
    /// The frame to write.
    pub frame: Vec<u8>,
}

/// A commands file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CommandsError {
    /// It cannot be read.
    #[error("cannot read {}: {source}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A line that is not a command.
    #[error("{}: line {line}: {message}", file.display())]
    Line {
        /// The file.
        file: PathBuf,
        /// From 1.
        line: usize,
        /// What is wrong, naming the field.
        message: String,
    },
    /// A file without a command.
    #[error("{}: no commands", file.display())]
    Empty {
        /// The file.
        file: PathBuf,
    },
}

/// Reads a commands file (JSON lines of `vlp lamps config`); errors name
/// the file, the line and the field.
pub fn read_commands(path: &Path) -> Result<Vec<CommandLine>, CommandsError> {
    let text = std::fs::read_to_string(path).map_err(|source| CommandsError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let bad = |message: String| CommandsError::Line {
            file: path.to_path_buf(),
            line: i + 1,
            message,
        };
        let r: crate::records::CommandRecord =
            serde_json::from_str(line).map_err(|e| bad(format!("not a command: {e}")))?;
        let mac: MacAddress = r.mac.parse().map_err(|e: String| bad(format!("`mac`: {e}")))?;
        let frame = from_hex(&r.frame)
            .filter(|frame| frame.len() <= COMMAND_MAX)
            .ok_or_else(|| {
                bad(format!(
                    "`frame` is not the hex of a command frame (at most {COMMAND_MAX} bytes)"
                ))
            })?;
        out.push(CommandLine {
            line: i + 1,
            id: r.id,
            mac: mac.0,
            command: r.command,
            counter: r.counter,
            frame,
        });
    }
    if out.is_empty() {
        return Err(CommandsError::Empty {
            file: path.to_path_buf(),
        });
    }
    Ok(out)
}

/// Bytes as lower-case hex.
pub fn to_hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Hex (either case, two digits a byte) as bytes; `None` if it is not.
pub fn from_hex(hex: &str) -> Option<Vec<u8>> {
    if !hex.len().is_multiple_of(2) || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
        return None;
    }
    (0..hex.len() / 2)
        .map(|k| u8::from_str_radix(&hex[2 * k..2 * k + 2], 16).ok())
        .collect()
}

/// Why a link could not reach a lamp or exchange a frame with it.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// An exchange without a connected lamp.
    #[error("no lamp connected")]
    NotConnected,
    /// The lamp was not found in time.
    #[error("not seen advertising the lamp service within {0:?}")]
    NotFound(std::time::Duration),
    /// A step that took longer than the link's timeout.
    #[error("{0} timed out")]
    Timeout(&'static str),
    /// A step the transport refused, with its reason.
    #[error("{what}: {message}")]
    Transport {
        /// What was being done (`cannot connect`, `the write failed`).
        what: String,
        /// The transport's reason.
        message: String,
    },
}

impl LinkError {
    /// A transport's refusal of `what`.
    pub fn transport(what: impl Into<String>, why: impl std::fmt::Display) -> Self {
        LinkError::Transport {
            what: what.into(),
            message: why.to_string(),
        }
    }
}

/// A way to reach lamps: connect to one by MAC, write frames to its
/// configuration characteristic and read its replies.
pub trait LampLink {
    /// Connects to the lamp with `mac`.
    fn connect(&mut self, mac: [u8; 6]) -> Result<(), LinkError>;
    /// Writes one command frame to the connected lamp and returns its
    /// reply frame.
    fn exchange(&mut self, frame: &[u8]) -> Result<Vec<u8>, LinkError>;
    /// Ends the connection (errors are only reported).
    fn disconnect(&mut self) -> Result<(), LinkError>;
}

/// Lamps fresh from the factory (blank stores), run by the firmware's
/// logic in this process, keyed from the installation key. Commits are
/// kept for the run, so a lamp configured twice in one file sees its
/// counters.
pub struct SimulatedLamps {
    installation_key: [u8; 32],
    timer: Timer,
    lamps: BTreeMap<[u8; 6], Lamp>,
    current: Option<[u8; 6]>,
}

impl SimulatedLamps {
    /// Simulated lamps of an installation, on controllers with `timer`.
    pub fn new(installation_key: [u8; 32], timer: Timer) -> Self {
        Self {
            installation_key,
            timer,
            lamps: BTreeMap::new(),
            current: None,
        }
    }

    /// The simulated lamp with `mac`, if it was configured.
    pub fn lamp(&self, mac: [u8; 6]) -> Option<&Lamp> {
        self.lamps.get(&mac)
    }
}

impl LampLink for SimulatedLamps {
    fn connect(&mut self, mac: [u8; 6]) -> Result<(), LinkError> {
        let (key, timer) = (lamp_key(&self.installation_key, mac), self.timer);
        self.lamps
            .entry(mac)
            .or_insert_with(|| Lamp::new(key, mac, timer, &Boot::load(&[], &[], &timer)));
        self.current = Some(mac);
        Ok(())
    }

    fn exchange(&mut self, frame: &[u8]) -> Result<Vec<u8>, LinkError> {
        let lamp = self
            .current
            .and_then(|mac| self.lamps.get_mut(&mac))
            .ok_or(LinkError::NotConnected)?;
        let mut reply = [0u8; REPLY_MAX];
        let outcome = lamp.handle(frame, &mut reply);
        Ok(reply[..outcome.reply_len].to_vec())
    }

    fn disconnect(&mut self) -> Result<(), LinkError> {
        self.current = None;
        Ok(())
    }
}

/// What sending did to one lamp.
#[derive(Debug, Clone, PartialEq)]
pub struct LampOutcome {
    /// The lamp's LED-ID as its signed commands set it (for a lamp whose
    /// commands were refused before sending, the file's label).
    pub id: u64,
    /// Its MAC.
    pub mac: [u8; 6],
    /// Commands the lamp accepted, in order.
    pub accepted: Vec<String>,
    /// Commands for it in the file.
    pub commands: usize,
    /// Why it stopped before its last command, if it did.
    pub error: Option<String>,
    /// Why it did not disconnect cleanly, if it did not (its commands
    /// stand).
    pub disconnect_error: Option<String>,
}

/// Checks one lamp's commands as the lamp will, before any is sent: each
/// frame opens with the lamp's key and names its MAC, says the counter and
/// command its line says, the counters follow one another, and the
/// sequence sets an LED-ID and ends in its one commit. Returns the LED-ID
/// the signed frames set (the file's `id` is only a label).
fn verify_sequence(key: &[u8; 32], mac: [u8; 6], mine: &[&CommandLine]) -> Result<u16, String> {
    let mut id = None;
    let mut last: Option<&CommandLine> = None;
    for (k, c) in mine.iter().enumerate() {
        let at = |why: String| format!("line {}, {}: {why}", c.line, c.command);
        let (counter, cmd) = decode_command(key, mac, 0, &c.frame).map_err(|e| {
            at(format!(
                "the frame does not open with the installation's key for this lamp: {e}"
            ))
        })?;
        if counter != c.counter || command_name(&cmd) != c.command {
            return Err(at(format!(
                "the signed frame is {} at counter {counter}, not what its line says",
                command_name(&cmd)
            )));
        }
        if let Some(p) = last
            && counter != p.counter + 1
        {
            return Err(at(format!(
                "counter {counter} does not follow {} of line {}: a command is missing",
                p.counter, p.line
            )));
        }
        match cmd {
            Command::SetId(v) => id = Some(v),
            Command::Commit if k + 1 < mine.len() => {
                return Err(at("a commit before the lamp's last command".into()));
            }
            _ => {}
        }
        last = Some(c);
    }
    let last = last.ok_or("no commands")?;
    if last.command != "commit" {
        return Err(format!(
            "line {}: the sequence ends in {}, not a commit: the lamp would not keep it",
            last.line, last.command
        ));
    }
    let id = id.ok_or_else(|| "no set_id: the commands do not say which lamp this is".to_owned())?;
    if mine.iter().any(|c| c.id != u64::from(id)) {
        return Err(format!("the file labels lamp {id} as lamp {}", mine[0].id));
    }
    Ok(id)
}

/// Sends each lamp its commands in file order (lamps in the order they
/// first appear), each lamp's sequence checked first as the lamp will
/// check it (every frame opens with its key, counters without a gap, a
/// `set_id`, one commit at the end): a lamp whose sequence is incomplete
/// or altered gets none. A lamp's
/// sequence stops at its first refused command or failed exchange, so
/// nothing after it (above all, no commit) is sent; the other lamps go on.
/// A lamp is configured when its commit was acknowledged; its LED-ID is
/// the one its signed commands set.
pub fn send_all(commands: &[CommandLine], installation_key: &[u8; 32], link: &mut dyn LampLink) -> Vec<LampOutcome> {
    let mut order: Vec<[u8; 6]> = Vec::new();
    for c in commands {
        if !order.contains(&c.mac) {
            order.push(c.mac);
        }
    }
    order
        .into_iter()
        .map(|mac| {
            let mine: Vec<&CommandLine> = commands.iter().filter(|c| c.mac == mac).collect();
            let key = lamp_key(installation_key, mac);
            let verified = verify_sequence(&key, mac, &mine);
            let mut outcome = LampOutcome {
                // The signed LED-ID; for a lamp refused unsent, the
                // file's label (the only name it has).
                id: verified
                    .as_ref()
                    .map_or_else(|_| mine.first().map_or(0, |c| c.id), |&id| u64::from(id)),
                mac,
                accepted: Vec::new(),
                commands: mine.len(),
                error: None,
                disconnect_error: None,
            };
            if let Err(e) = verified {
                outcome.error = Some(format!("not sent: {e}"));
                return outcome;
            }
            if let Err(e) = link.connect(mac) {
                outcome.error = Some(format!("cannot connect: {e}"));
                return outcome;
            }
            for c in mine {
                let result = link.exchange(&c.frame).map_err(|e| e.to_string()).and_then(|reply| {
                    let r = decode_reply(&key, mac, &reply)
                        .map_err(|e| format!("its reply does not open with the installation's key: {e}"))?;
                    // A refusal first: a damaged frame's reply echoes the
                    // counter as the lamp read it.
                    if r.status != 0 {
                        return Err(format!(
                            "refused: {} (status {})",
                            ProtocolError::describe_code(r.status),
                            r.status
                        ));
                    }
                    if r.counter != c.counter {
                        return Err(format!("the reply is to counter {}, not {}", r.counter, c.counter));
                    }
                    Ok(())
                });
                match result {
                    Ok(()) => outcome.accepted.push(c.command.clone()),
                    Err(e) => {
                        outcome.error = Some(format!("line {}, {}: {e}", c.line, c.command));
                        break;
                    }
                }
            }
            if let Err(e) = link.disconnect() {
                outcome.disconnect_error = Some(format!("{}: disconnect: {e}", MacAddress(mac)));
            }
            outcome
        })
        .collect()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use vlp_lamp::{LampConfig, Modulation};

    const KEY: [u8; 32] = [7; 32];

    /// The commands `vlp lamps config` makes for the seed's three lamps.
    fn commands() -> (vlp_core::LampMap, Vec<CommandLine>) {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/paper/map.toml");
        let map = vlp_core::LampMap::load(&path).unwrap();
        let all = crate::commission(&map, &KEY, &Timer::BLE_SOC, 1000).unwrap();
        let mut lines = Vec::new();
        for lamp in all {
            for (counter, what, frame) in lamp.frames {
                lines.push(CommandLine {
                    line: lines.len() + 1,
                    id: u64::from(lamp.id),
                    mac: lamp.mac,
                    command: what.into(),
                    counter,
                    frame,
                });
            }
        }
        (map, lines)
    }

    #[test]
    fn every_lamp_ends_configured_as_its_map_entry() {
        let (map, lines) = commands();
        let mut link = SimulatedLamps::new(KEY, Timer::BLE_SOC);
        let out = send_all(&lines, &KEY, &mut link);
        assert_eq!(out.len(), 3);
        for (o, lamp) in out.iter().zip(map.lamps()) {
            assert_eq!(o.error, None, "{o:?}");
            assert_eq!(o.accepted.len(), o.commands);
            let active = link.lamp(o.mac).unwrap().active();
            assert_eq!(active.led_id, lamp.id);
            let Modulation::Tone(tone) = active.modulation else {
                panic!("lamp {} is not sending a tone: {active:?}", lamp.id)
            };
            let (f, _) = lamp.tone_params().unwrap();
            assert!(
                (f64::from(tone.frequency_mhz) * 1e-3 - f).abs() < 1e-3,
                "{tone:?} against {f}"
            );
        }
    }

    #[test]
    fn a_damaged_command_stops_its_lamp_before_the_commit_and_no_other() {
        let (_, mut lines) = commands();
        // Lamp 2's second command loses a bit on the way.
        let second = lines.iter().position(|l| l.id == 2).unwrap() + 1;
        lines[second].frame[12] ^= 0x10;
        let mut link = SimulatedLamps::new(KEY, Timer::BLE_SOC);
        let out = send_all(&lines, &KEY, &mut link);
        let bad = &out[1];
        let err = bad.error.as_deref().unwrap();
        assert!(
            err.starts_with("not sent: ") && err.contains(&format!("line {}", second + 1)) && err.contains("CRC"),
            "{err}"
        );
        // Checked before anything went: none of its commands was sent.
        assert!(bad.accepted.is_empty());
        // It was not even connected to (it runs as it came from the
        // factory); the others are done.
        assert!(link.lamp(bad.mac).is_none());
        assert!(out[0].error.is_none() && out[2].error.is_none(), "{out:?}");
    }

    #[test]
    fn a_lamp_is_configured_only_by_its_whole_signed_sequence() {
        let (_, lines) = commands();
        let configured = |lines: &[CommandLine]| {
            let mut link = SimulatedLamps::new(KEY, Timer::BLE_SOC);
            let out = send_all(lines, &KEY, &mut link);
            let active: Vec<LampConfig> = out
                .iter()
                .map(|o| *link.lamp(o.mac).map_or(&LampConfig::UNCONFIGURED, |l| l.active()))
                .collect();
            (out, active)
        };
        let lamp2: Vec<usize> = (0..lines.len()).filter(|&k| lines[k].id == 2).collect();
        // Its commit deleted: never reported configured, and it is not.
        let mut no_commit = lines.clone();
        no_commit.remove(*lamp2.last().unwrap());
        let (out, active) = configured(&no_commit);
        let err = out[1].error.as_deref().unwrap();
        assert!(err.contains("not a commit"), "{err}");
        assert_eq!(active[1], LampConfig::UNCONFIGURED);
        assert!(out[0].error.is_none() && out[2].error.is_none());
        // A line from its middle deleted: the counters have a gap.
        let mut gap = lines.clone();
        gap.remove(lamp2[2]);
        let err = configured(&gap).0[1].error.clone().unwrap();
        assert!(err.contains("a command is missing"), "{err}");
        // The file's `id` edited: its signed frames say which lamp it is.
        let mut relabelled = lines.clone();
        for &k in &lamp2 {
            relabelled[k].id = 99;
        }
        let (out, _) = configured(&relabelled);
        // No lamp 99 is configured (the refused one keeps the label).
        assert!(out.iter().all(|o| o.id != 99 || o.error.is_some()), "{out:?}");
        let err = out[1].error.as_deref().unwrap();
        assert!(err.contains("labels lamp 2 as lamp 99"), "{err}");
        // A line's command name or counter edited: not what was signed.
        let mut renamed = lines.clone();
        renamed[lamp2[1]].command = "commit".into();
        let err = configured(&renamed).0[1].error.clone().unwrap();
        assert!(err.contains("not what its line says"), "{err}");
        // The whole file: every lamp configured, with its signed LED-ID.
        let (out, active) = configured(&lines);
        for (o, a) in out.iter().zip(&active) {
            assert!(o.error.is_none(), "{o:?}");
            assert_eq!(o.id, u64::from(a.led_id));
        }
    }

    #[test]
    fn a_replayed_session_and_a_wrong_key_are_refused() {
        let (_, lines) = commands();
        let mut link = SimulatedLamps::new(KEY, Timer::BLE_SOC);
        assert!(send_all(&lines, &KEY, &mut link).iter().all(|o| o.error.is_none()));
        // The same session again: every lamp refuses its first command.
        for o in send_all(&lines, &KEY, &mut link) {
            let err = o.error.unwrap();
            assert!(err.contains("replay") && o.accepted.is_empty(), "{err}");
        }
        // Lamps of another installation cannot be configured (and their
        // replies are not trusted).
        let mut other = SimulatedLamps::new([9; 32], Timer::BLE_SOC);
        for o in send_all(&lines, &KEY, &mut other) {
            let err = o.error.unwrap();
            assert!(err.contains("does not open"), "{err}");
        }
    }

    #[test]
    fn hex_round_trips_and_refuses_what_is_not_hex() {
        let bytes = [0x00, 0x0f, 0xa5, 0xff];
        assert_eq!(to_hex(&bytes), "000fa5ff");
        assert_eq!(from_hex("000FA5FF").unwrap(), bytes);
        assert_eq!(from_hex("").unwrap(), Vec::<u8>::new());
        for bad in ["0", "0g", "+1", " 00", "éé"] {
            assert_eq!(from_hex(bad), None, "{bad}");
        }
    }

    #[test]
    fn a_commands_file_names_its_bad_line_and_field() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.jsonl");
        let good = r#"{"id": 1, "mac": "C0:4A:00:00:00:01", "counter": 5, "command": "commit", "frame": "00ff"}"#;
        std::fs::write(&path, format!("{good}\n{}\n", good.replace("C0:4A", "C0-4A"))).unwrap();
        let err = read_commands(&path).unwrap_err().to_string();
        assert!(err.contains("line 2") && err.contains("`mac`"), "{err}");
        std::fs::write(&path, good.replace("00ff", "0g")).unwrap();
        let err = read_commands(&path).unwrap_err().to_string();
        assert!(err.contains("line 1") && err.contains("`frame`"), "{err}");
        std::fs::write(&path, good.replace(r#""counter": 5, "#, "")).unwrap();
        let err = read_commands(&path).unwrap_err().to_string();
        assert!(err.contains("line 1") && err.contains("`counter`"), "{err}");
        std::fs::write(&path, good.replace("5", "-5")).unwrap();
        let err = read_commands(&path).unwrap_err().to_string();
        assert!(err.contains("line 1") && err.contains("not a command"), "{err}");
        std::fs::write(&path, format!("{good}\n")).unwrap();
        assert_eq!(read_commands(&path).unwrap()[0].frame, vec![0, 255]);
    }
}
