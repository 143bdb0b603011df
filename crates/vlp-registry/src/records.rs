//! The JSON lines of `vlp lamps`, typed once for whoever writes and reads
//! them: the commands of `config` (which `send` reads back), the outcome
//! of `send` for each lamp, and the findings of `check --json`.

use serde::{Deserialize, Serialize};
use vlp_core::MacAddress;

use crate::send::{LampOutcome, to_hex};
use crate::{Finding, LampCommands, Severity};

/// One signed command for one lamp, in the order to send it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommandRecord {
    /// The lamp's LED-ID.
    pub id: u64,
    /// The lamp's BLE MAC, `AA:BB:CC:DD:EE:FF`.
    pub mac: String,
    /// The command's counter (each lamp accepts only rising ones).
    pub counter: u64,
    /// The command's name (`set_id`, `set_tone`, ..., `commit`).
    pub command: String,
    /// The frame to write to the lamp's configuration characteristic, hex.
    pub frame: String,
    /// What the lamp's timer makes of its modulation (`set_tone` and
    /// `set_code` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timer: Option<TimerRecord>,
}

/// A lamp's modulation as its timer makes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum TimerRecord {
    /// A tone: the PWM registers, the tone they make and its error.
    Tone {
        /// Clock divider.
        prescaler: u32,
        /// Counter top (a period of `top + 1` ticks).
        top: u32,
        /// On while the counter is below this.
        compare: u32,
        /// Hz.
        frequency: f64,
        /// On fraction.
        duty: f64,
        /// Hz, made less asked.
        frequency_error: f64,
        /// Made less asked.
        duty_error: f64,
    },
    /// A code: the chip rate the timer makes, chips per second.
    Code {
        /// Chips per second.
        chip_rate: f64,
    },
}

impl CommandRecord {
    /// The lines of every lamp's commands, in order.
    pub fn of_all(lamps: &[LampCommands]) -> Vec<Self> {
        let mut out = Vec::new();
        for lamp in lamps {
            let mac = MacAddress(lamp.mac).to_string();
            for (counter, command, frame) in &lamp.frames {
                let timer = match (*command, &lamp.timing, lamp.chip_rate_hz) {
                    ("set_tone", Some(t), _) => {
                        let r = t.registers();
                        Some(TimerRecord::Tone {
                            prescaler: r.prescaler,
                            top: r.top,
                            compare: r.compare,
                            frequency: t.frequency_hz(),
                            duty: t.duty(),
                            frequency_error: t.frequency_error_hz(),
                            duty_error: t.duty_error(),
                        })
                    }
                    ("set_code", _, Some(rate)) => Some(TimerRecord::Code { chip_rate: rate }),
                    _ => None,
                };
                out.push(Self {
                    id: u64::from(lamp.id),
                    mac: mac.clone(),
                    counter: *counter,
                    command: (*command).to_owned(),
                    frame: to_hex(frame),
                    timer,
                });
            }
        }
        out
    }
}

/// What `vlp lamps send` did to one lamp.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SendRecord {
    /// The lamp's LED-ID.
    pub id: u64,
    /// Its MAC.
    pub mac: String,
    /// Every command for it was accepted.
    pub ok: bool,
    /// How many were.
    pub accepted: usize,
    /// How many there were.
    pub commands: usize,
    /// Why it stopped, if it did.
    pub error: Option<String>,
}

impl From<&LampOutcome> for SendRecord {
    fn from(o: &LampOutcome) -> Self {
        Self {
            id: o.id,
            mac: MacAddress(o.mac).to_string(),
            ok: o.error.is_none(),
            accepted: o.accepted.len(),
            commands: o.commands,
            error: o.error.clone(),
        }
    }
}

/// One finding of `vlp lamps check --json`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct FindingRecord {
    /// `error` or `warning`.
    pub severity: String,
    /// The finding's kind (`confusable`, `tolerance`, `band`, ...).
    pub kind: String,
    /// The lamps concerned.
    pub lamps: Vec<u16>,
    /// What is wrong, with the figures.
    pub message: String,
}

impl Severity {
    /// `error` or `warning`, as the records and the text say it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Error => "error",
            Self::Warning => "warning",
        }
    }
}

impl From<&Finding> for FindingRecord {
    fn from(f: &Finding) -> Self {
        Self {
            severity: f.severity.name().to_owned(),
            kind: f.kind.to_owned(),
            lamps: f.lamps.clone(),
            message: f.message.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use vlp_core::{Lamp, LampMap};

    #[test]
    fn the_commands_written_are_the_commands_read() {
        let mut lamp = Lamp::tone(7, [1.0, 2.0, 3.0], 0.15, 2500.0, 0.4);
        lamp.mac = Some("C0:4A:00:00:00:07".parse().unwrap());
        let map = LampMap::new(vec![lamp]).unwrap();
        let all = crate::commission(&map, &[9; 32], &vlp_lamp::Timer::BLE_SOC, 41).unwrap();
        let records = CommandRecord::of_all(&all);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.jsonl");
        let text: String = records
            .iter()
            .map(|r| serde_json::to_string(r).unwrap() + "\n")
            .collect();
        std::fs::write(&path, &text).unwrap();
        let read = crate::send::read_commands(&path).unwrap();
        assert_eq!(read.len(), records.len());
        for (r, c) in records.iter().zip(&read) {
            assert_eq!(
                (r.id, r.counter, r.command.as_str()),
                (c.id, c.counter, c.command.as_str())
            );
            assert_eq!(r.frame, to_hex(&c.frame));
        }
        // The tone's timer is on its command only, and reads back typed.
        let tone: Vec<&CommandRecord> = records.iter().filter(|r| r.timer.is_some()).collect();
        assert_eq!(tone.len(), 1);
        assert_eq!(tone[0].command, "set_tone");
        let back: CommandRecord = serde_json::from_str(&serde_json::to_string(tone[0]).unwrap()).unwrap();
        assert_eq!(&back, tone[0]);
    }
}
