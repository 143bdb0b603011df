//! The registry's lamp health as ROS 2 diagnostics (`diagnostic_msgs`),
//! for `rqt_robot_monitor` and the diagnostic aggregator: one status for
//! the plant's lamps, and one for each lamp that is dead, dim or drifting.

use std::collections::BTreeSet;

use vlp_registry::health::{HealthReport, LampHealth, LampStatus};
use vlp_ros::msg::{DiagnosticArray, DiagnosticStatus, Header, Time};

/// The prefix of every status's name.
pub const DIAGNOSTIC_NAME: &str = "vlp registry";

/// Turns health reports into diagnostics. A plant of thousands of lamps
/// is not sent whole every time: the summary and the lamps found wrong,
/// and once more, as OK, a lamp that has recovered.
#[derive(Debug, Default)]
pub struct HealthDiagnostics {
    reported: BTreeSet<u16>,
}

impl HealthDiagnostics {
    /// The message of `report`.
    pub fn message(&mut self, report: &HealthReport) -> DiagnosticArray {
        let wrong: Vec<&LampHealth> = report
            .lamps
            .iter()
            .filter(|l| matches!(l.status, LampStatus::Dead | LampStatus::Dim | LampStatus::Drifting))
            .collect();
        let count = |s: LampStatus| report.counts.get(s.as_str()).copied().unwrap_or(0);
        let (dead, dim, drifting) = (
            count(LampStatus::Dead),
            count(LampStatus::Dim),
            count(LampStatus::Drifting),
        );
        let level = if dead > 0 {
            DiagnosticStatus::ERROR
        } else if dim + drifting > 0 {
            DiagnosticStatus::WARN
        } else {
            DiagnosticStatus::OK
        };
        let message = if wrong.is_empty() {
            format!("{} lamps: none found wrong", report.lamps.len())
        } else {
            format!(
                "{} lamps: {dead} dead, {dim} dim, {drifting} drifting",
                report.lamps.len()
            )
        };
        let mut values: Vec<(String, String)> = report.counts.iter().map(|(k, v)| (k.clone(), v.to_string())).collect();
        values.push(("map version".into(), report.version.to_string()));
        values.push(("robots".into(), report.robots.len().to_string()));
        let mut status = vec![DiagnosticStatus {
            level,
            name: format!("{DIAGNOSTIC_NAME}: lamps"),
            message,
            hardware_id: "lamps".into(),
            values,
        }];
        let now: BTreeSet<u16> = wrong.iter().map(|l| l.id).collect();
        status.extend(wrong.iter().map(|l| lamp_status(l)));
        status.extend(
            report
                .lamps
                .iter()
                .filter(|l| self.reported.contains(&l.id) && !now.contains(&l.id))
                .map(lamp_status),
        );
        self.reported = now;
        DiagnosticArray {
            header: Header {
                stamp: Time::from_secs(report.unix_s),
                frame_id: String::new(),
            },
            status,
        }
    }
}

fn lamp_status(l: &LampHealth) -> DiagnosticStatus {
    let level = match l.status {
        LampStatus::Dead => DiagnosticStatus::ERROR,
        LampStatus::Dim | LampStatus::Drifting => DiagnosticStatus::WARN,
        LampStatus::Ok => DiagnosticStatus::OK,
        LampStatus::Unseen => DiagnosticStatus::STALE,
    };
    let name = match &l.name {
        Some(n) => format!("{DIAGNOSTIC_NAME}: lamp {} ({n})", l.id),
        None => format!("{DIAGNOSTIC_NAME}: lamp {}", l.id),
    };
    let message = match l.findings.is_empty() {
        true => l.status.as_str().to_owned(),
        false => format!("{}: {}", l.status.as_str(), l.findings.join("; ")),
    };
    let mut values = vec![
        ("status".to_owned(), l.status.as_str().to_owned()),
        ("sightings".to_owned(), l.sightings.to_string()),
        ("misses".to_owned(), l.misses.to_string()),
        ("misses since seen".to_owned(), l.misses_since_seen.to_string()),
    ];
    let mut add = |k: &str, v: Option<String>| {
        if let Some(v) = v {
            values.push((k.to_owned(), v));
        }
    };
    add("level ratio", l.level_ratio.map(|r| format!("{r:.3}")));
    add("frequency (Hz)", l.frequency_hz.map(|f| format!("{f:.1}")));
    add("frequency band used", l.frequency_band_used.map(|u| format!("{u:.2}")));
    add("frequency change", l.frequency_change.map(|c| format!("{c:+.5}")));
    add("duty", l.duty.map(|d| format!("{d:.3}")));
    add("towards lamp", l.towards.map(|t| t.to_string()));
    add("since (unix s)", l.since_unix_s.map(|t| format!("{t:.1}")));
    DiagnosticStatus {
        level,
        name,
        message,
        hardware_id: format!("lamp {}", l.id),
        values,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use std::collections::BTreeMap;

    fn lamp(id: u16, status: LampStatus) -> LampHealth {
        LampHealth {
            status,
            since_unix_s: Some(5.0),
            findings: match status {
                LampStatus::Ok | LampStatus::Unseen => Vec::new(),
                _ => vec!["what was found".into()],
            },
            sightings: 3,
            misses: 1,
            last_seen_unix_s: Some(4.0),
            level_ratio: Some(0.5),
            ..LampHealth::unseen(id, Some(format!("l{id}")))
        }
    }

    fn report(lamps: Vec<LampHealth>) -> HealthReport {
        let mut counts = BTreeMap::new();
        for l in &lamps {
            *counts.entry(l.status.as_str().to_owned()).or_insert(0) += 1;
        }
        HealthReport {
            version: 3,
            unix_s: 100.0,
            counts,
            lamps,
            robots: Vec::new(),
        }
    }

    #[test]
    fn the_summary_and_the_lamps_found_wrong_and_a_recovered_lamp_once() {
        let mut d = HealthDiagnostics::default();
        let m = d.message(&report(vec![
            lamp(1, LampStatus::Dead),
            lamp(2, LampStatus::Dim),
            lamp(3, LampStatus::Ok),
        ]));
        let names: Vec<&str> = m.status.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "vlp registry: lamps",
                "vlp registry: lamp 1 (l1)",
                "vlp registry: lamp 2 (l2)"
            ]
        );
        assert_eq!(m.status[0].level, DiagnosticStatus::ERROR);
        assert_eq!(m.status[0].message, "3 lamps: 1 dead, 1 dim, 0 drifting");
        assert_eq!(m.status[2].level, DiagnosticStatus::WARN);
        assert!(m.status[2].message.starts_with("dim: what was found"));
        assert!(m.status[2].values.contains(&("level ratio".into(), "0.500".into())));
        assert_eq!(m.header.stamp, Time::from_secs(100.0));
        // Lamp 2 recovered: sent once as OK, then no more.
        let m = d.message(&report(vec![
            lamp(1, LampStatus::Dead),
            lamp(2, LampStatus::Ok),
            lamp(3, LampStatus::Ok),
        ]));
        assert_eq!(m.status.len(), 3);
        assert_eq!(
            (m.status[2].hardware_id.as_str(), m.status[2].level),
            ("lamp 2", DiagnosticStatus::OK)
        );
        let m = d.message(&report(vec![lamp(1, LampStatus::Ok), lamp(2, LampStatus::Ok)]));
        assert_eq!(m.status.len(), 2, "lamp 1 once more, as OK");
        assert_eq!(m.status[0].level, DiagnosticStatus::OK);
        assert_eq!(d.message(&report(vec![lamp(1, LampStatus::Ok)])).status.len(), 1);
    }
}
