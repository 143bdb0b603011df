//! `vlp lamps config`: the signed commands that commission each lamp of a
//! map (set its ID, tone, position and hazard note, then commit), in the
//! protocol of `vlp-lamp`, for any BLE tool to write to the lamp's
//! configuration characteristic.

use vlp_core::{Lamp, LampMap};
use vlp_lamp::protocol::COMMAND_MAX;
use vlp_lamp::{Code, Command, Hazard, Timer, ToneTiming, encode_command, lamp_key};

/// One lamp's commands, in the order to send them.
#[derive(Debug, Clone, PartialEq)]
pub struct LampCommands {
    /// LED-ID.
    pub id: u16,
    /// The lamp's BLE MAC.
    pub mac: [u8; 6],
    /// A tone lamp's tone as its timer makes it.
    pub timing: Option<ToneTiming>,
    /// A coded lamp's chip rate as its timer makes it, chips per second.
    pub chip_rate_hz: Option<f64>,
    /// `(counter, what, frame bytes)` of each command.
    pub frames: Vec<(u64, &'static str, Vec<u8>)>,
}

/// Why a lamp cannot be commissioned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommissionError {
    /// The lamp has no MAC in the map, so no key.
    #[error("lamp {0}: no `mac` in the map (its key is derived from it)")]
    NoMac(u16),
    /// The lamp's controller cannot make its tone or chip rate.
    #[error("lamp {id}: its controller cannot make its modulation: {why}")]
    Tone {
        /// LED-ID.
        id: u16,
        /// Why.
        why: String,
    },
    /// The hazard note is too long for the lamp.
    #[error("lamp {0}: hazard note longer than {max} bytes", max = vlp_lamp::config::HAZARD_MAX)]
    Hazard(u16),
    /// A modulation the protocol has no command for.
    #[error("lamp {0}: a modulation the lamp protocol cannot set")]
    Coded(u16),
    /// A position beyond what the lamp stores.
    #[error("lamp {0}: position beyond 100 km of the origin")]
    Position(u16),
}

/// The commands for every lamp of `map`, counters from `first_counter` up
/// (each lamp accepts only counters above the last it accepted: use a
/// clock, as `vlp lamps config` does by default).
pub fn commission(
    map: &LampMap,
    installation_key: &[u8; 32],
    timer: &Timer,
    first_counter: u64,
) -> Result<Vec<LampCommands>, CommissionError> {
    let mut counter = first_counter;
    map.lamps()
        .iter()
        .map(|l| {
            let out = one(l, installation_key, timer, counter)?;
            counter += out.frames.len() as u64;
            Ok(out)
        })
        .collect()
}

fn one(l: &Lamp, installation_key: &[u8; 32], timer: &Timer, counter: u64) -> Result<LampCommands, CommissionError> {
    let mac = l.mac.ok_or(CommissionError::NoMac(l.id))?.0;
    let cannot = |e: &dyn std::fmt::Display| CommissionError::Tone {
        id: l.id,
        why: e.to_string(),
    };
    let (modulation, timing, chip_rate_hz) = match (l.tone_params(), l.code_params()) {
        (Some((f, duty)), _) => {
            let tone = crate::firmware_tone(f, duty);
            let timing = ToneTiming::new(timer, tone).map_err(|e| cannot(&e))?;
            (Command::SetTone(tone), Some(timing), None)
        }
        (None, Some((rate, bits))) => {
            let code = Code {
                chip_rate_hz: rate.round() as u32,
                bits: bits as u8,
            };
            let frame = vlp_lamp::code::CodeFrame::new(u32::from(l.id), bits).map_err(|e| cannot(&e))?;
            let (_, achieved) = frame.schedule(timer, code.chip_rate_hz).map_err(|e| cannot(&e))?;
            (Command::SetCode(code), None, Some(achieved))
        }
        (None, None) => return Err(CommissionError::Coded(l.id)),
    };
    let hazard = Hazard::new(l.hazard.as_deref().unwrap_or("")).ok_or(CommissionError::Hazard(l.id))?;
    let mm = |m: f64| {
        let v = (m * 1000.0).round();
        if v.abs() <= f64::from(vlp_lamp::config::POSITION_LIMIT_MM) {
            Ok(v as i32)
        } else {
            Err(CommissionError::Position(l.id))
        }
    };
    let position = [mm(l.position[0])?, mm(l.position[1])?, mm(l.position[2])?];
    let key = lamp_key(installation_key, mac);
    let commands = [
        Command::SetId(l.id),
        modulation,
        Command::SetPosition(position),
        Command::SetHazard(hazard),
        Command::Commit,
    ];
    let frames = commands
        .iter()
        .enumerate()
        .map(|(i, cmd)| {
            let mut buf = [0u8; COMMAND_MAX];
            let c = counter + i as u64;
            let n = encode_command(&key, mac, c, cmd, &mut buf);
            (c, command_name(cmd), buf[..n].to_vec())
        })
        .collect();
    Ok(LampCommands {
        id: l.id,
        mac,
        timing,
        chip_rate_hz,
        frames,
    })
}

/// A command's name in the commands file (`set_id`, ..., `commit`): the
/// name `vlp lamps config` writes and `vlp lamps send` checks.
pub fn command_name(c: &Command) -> &'static str {
    match c {
        Command::SetId(_) => "set_id",
        Command::SetTone(_) => "set_tone",
        Command::SetSteady => "set_steady",
        Command::SetPosition(_) => "set_position",
        Command::SetHazard(_) => "set_hazard",
        Command::SetCode(_) => "set_code",
        Command::ReadBack => "read_back",
        Command::Commit => "commit",
    }
}
