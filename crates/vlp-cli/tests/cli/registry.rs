//! `vlp registry` end to end: a registry served over Zenoh, asked and
//! changed by the command line, followed by a watcher, restarted from its
//! state folder. Inside a private network namespace with only loopback
//! (`unshare -n`, then `ip link set lo up`), on an explicit
//! `tcp/127.0.0.1` endpoint, bounded in time. Needs the `ros2` feature and
//! root (or user namespaces) for `unshare`.

#![cfg(feature = "ros2")]

use std::path::Path;
use std::process::Command;

use crate::common::{json_lines, s};
use serde_json::Value;

fn q(text: &str) -> String {
    format!("'{}'", text.replace('\'', "'\\''"))
}

fn paper(file: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/paper")
        .join(file);
    p.to_str().unwrap().to_owned()
}

fn read(dir: &Path, file: &str) -> String {
    std::fs::read_to_string(dir.join(file)).unwrap_or_default()
}

fn one(dir: &Path, file: &str) -> Value {
    let text = read(dir, file);
    let lines = json_lines(&text);
    assert_eq!(lines.len(), 1, "{file}: {text}");
    lines.into_iter().next().unwrap()
}

#[test]
fn a_registry_serves_takes_changes_publishes_them_and_keeps_them_over_a_restart() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    // The new map: the paper's with lamp 1 re-surveyed 3 mm over; a bad
    // one: a tone the camera's rows cannot resolve.
    let map = std::fs::read_to_string(paper("map.toml")).unwrap();
    let first = map.find("position = [").unwrap();
    let moved = map.replacen(
        &map[first..first + map[first..].find(']').unwrap() + 1],
        "position = [0.133, 1.59, 2.85]",
        1,
    );
    assert_ne!(moved, map, "the paper map's first lamp moved");
    std::fs::write(dir.join("new.toml"), &moved).unwrap();
    let fast = too_fast_tone(&map);
    std::fs::write(dir.join("bad.toml"), fast).unwrap();
    let end = "--connect tcp/127.0.0.1:17460 --timeout 5";
    let serve = format!(
        "{vlp} registry serve --state {state} --camera {camera} --listen tcp/127.0.0.1:17460 --duration 40",
        vlp = q(env!("CARGO_BIN_EXE_vlp")),
        state = q(s(&dir.join("state"))),
        camera = q(&paper("camera.yaml")),
    );
    let script = format!(
        "ip link set lo up; cd {dir}; V={vlp}
         {serve} --map {map} 2> serve1.log & srv=$!
         up() {{ for i in $(seq 100); do $V registry show {end} > $1 2>/dev/null && return 0; sleep 0.1; done; return 1; }}
         up show1.json || exit 11
         $V registry watch --connect tcp/127.0.0.1:17460 --count 3 --duration 30 > watch.jsonl 2> watch.log & w=$!
         for i in $(seq 100); do grep -q following watch.log && break; sleep 0.1; done
         $V registry set-hazard {end} --lamp 2 --note 'wet floor' > set1.json 2> set1.log
         $V registry load new.toml {end} > load.json 2> load.log
         $V registry set-hazard {end} --lamp 3 --note stairs --if-version 3 > set2.json 2> set2.log
         $V registry set-hazard {end} --lamp 3 --note again --if-version 3 > stale.json 2> stale.log; echo $? > stale.code
         $V registry load bad.toml {end} > bad.json 2> bad.log; echo $? > bad.code
         $V registry set-hazard {end} --lamp 99 --note x > unknown.json 2> unknown.log; echo $? > unknown.code
         wait $w; kill $srv; wait $srv
         {serve} 2> serve2.log & srv=$!
         up show2.json || exit 12
         $V registry show {end} --lamp 3 > lamp3.json
         $V registry show {end} --hazards > hazards.json
         $V registry fetch {end} -o fetched.toml 2> fetch.log
         kill $srv; wait $srv; exit 0",
        dir = q(s(dir)),
        vlp = q(env!("CARGO_BIN_EXE_vlp")),
        map = q(&paper("map.toml")),
    );
    let out = Command::new("timeout")
        .args(["120", "unshare", "-n", "sh", "-c", &script])
        .output()
        .expect("run unshare");
    let logs = [
        "serve1.log",
        "serve2.log",
        "watch.log",
        "set1.log",
        "load.log",
        "bad.log",
    ]
    .map(|f| format!("{f}: {}", read(dir, f)))
    .join("\n");
    assert!(out.status.success(), "{}\n{logs}", String::from_utf8_lossy(&out.stderr));

    let show1 = one(dir, "show1.json");
    assert_eq!(show1["version"], 1, "{show1}");
    assert_eq!(show1["lamps"], 3);
    assert!(
        show1.get("map_toml").is_none(),
        "show prints the version without the map"
    );
    let set1 = one(dir, "set1.json");
    assert_eq!(
        (set1["accepted"].as_bool(), set1["version"].as_u64()),
        (Some(true), Some(2)),
        "{set1}"
    );
    // A hazard note changes no fingerprint; a moved lamp does.
    assert_eq!(set1["fingerprint"], show1["fingerprint"]);
    let load = one(dir, "load.json");
    assert_eq!(load["version"], 3, "{load}");
    assert_ne!(load["fingerprint"], show1["fingerprint"]);
    assert_eq!(one(dir, "set2.json")["version"], 4);
    // Refused: a change made from a stale version, a map that fails the
    // check, a lamp not in the map; each a failure that says why, the
    // version unchanged.
    for (name, why) in [("stale", "not 3"), ("bad", "fails the check"), ("unknown", "lamp 99")] {
        let reply = one(dir, &format!("{name}.json"));
        assert_eq!(
            (reply["accepted"].as_bool(), reply["version"].as_u64()),
            (Some(false), Some(4)),
            "{reply}"
        );
        assert_ne!(read(dir, &format!("{name}.code")).trim(), "0", "{name}");
        assert!(
            read(dir, &format!("{name}.log")).contains(why),
            "{name}: {}",
            read(dir, &format!("{name}.log"))
        );
    }
    // The watcher saw every version taken, in order, and no other.
    let watched: Vec<u64> = json_lines(&read(dir, "watch.jsonl"))
        .iter()
        .map(|v| v["version"].as_u64().unwrap())
        .collect();
    assert_eq!(watched, [2, 3, 4], "{logs}");
    // Restarted from its folder alone: the last version, every change in it.
    let show2 = one(dir, "show2.json");
    assert_eq!(
        (show2["version"].as_u64(), &show2["fingerprint"]),
        (Some(4), &load["fingerprint"])
    );
    let lamp3 = one(dir, "lamp3.json");
    assert_eq!(lamp3["hazard"], "stairs", "{lamp3}");
    let hazards = one(dir, "hazards.json");
    // The loaded map replaced the one lamp 2's note was set on.
    let noted: Vec<u64> = hazards["hazards"]
        .as_array()
        .unwrap()
        .iter()
        .map(|h| h["id"].as_u64().unwrap())
        .collect();
    assert_eq!(noted, [3], "{hazards}");
    let fetched = std::fs::read_to_string(dir.join("fetched.toml")).unwrap();
    assert!(fetched.contains("0.133") && fetched.contains("stairs"), "{fetched}");
    let history = read(&dir.join("state"), "history.jsonl");
    assert_eq!(history.lines().count(), 4, "{history}");
}

/// Runs `script` in a private network namespace with only loopback, for
/// two minutes at most; its failure shows its stderr and `dir/log`.
fn in_loopback(script: &str, dir: &Path, log: &str) {
    let out = Command::new("timeout")
        .args(["120", "unshare", "-n", "sh", "-c", script])
        .output()
        .expect("run unshare");
    assert!(
        out.status.success(),
        "{}\n{log}: {}",
        String::from_utf8_lossy(&out.stderr),
        read(dir, log)
    );
}

/// The paper's map with its first lamp's tone too fast for the camera.
fn too_fast_tone(map: &str) -> String {
    let at = map.find("frequency = ").unwrap();
    let end = at + map[at..].find('\n').unwrap();
    format!("{}frequency = 30000.0{}", &map[..at], &map[end..])
}

#[test]
fn a_locator_takes_its_map_from_the_registry_follows_a_new_version_and_keeps_it_when_the_registry_goes() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let scenario = crate::common::drive_scenario(dir, 3);
    let out = crate::common::vlp(&["simulate", s(&scenario), "-o", s(&dir.join("drive")), "--ideal"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let end = "--connect tcp/127.0.0.1:17462 --timeout 5";
    let script = format!(
        "ip link set lo up; cd {dir}; V={vlp}
         $V registry serve --state st --map drive/map.toml --camera drive/camera.yaml --listen tcp/127.0.0.1:17462 --duration 40 2> serve.log & srv=$!
         for i in $(seq 100); do $V registry show {end} > /dev/null 2>&1 && break; sleep 0.1; done
         $V ros run --map drive/map.toml --camera drive/camera.yaml drive/images/*.png --fps 15 --loop --wait 0 \
            --listen tcp/127.0.0.1:17463 --registry --registry-connect tcp/127.0.0.1:17462 --duration 10 2> run.log & r=$!
         for i in $(seq 200); do grep -q 'from the registry' run.log && break; sleep 0.1; done
         sleep 2
         $V registry set-hazard {end} --lamp 2 --note 'wet floor' > set.json 2> set.log
         for i in $(seq 100); do grep -q 'map version 2' run.log && break; sleep 0.1; done
         sleep 1
         $V registry report {end} --json > health.json 2> health.log
         $V registry report {end} --all > health.txt 2>> health.log
         kill $srv; wait $srv
         for i in $(seq 100); do grep -q 'registry is gone' run.log && break; sleep 0.1; done
         sleep 1
         wait $r; exit 0",
        dir = q(s(dir)),
        vlp = q(env!("CARGO_BIN_EXE_vlp")),
    );
    in_loopback(&script, dir, "run.log");
    let log = read(dir, "run.log");
    let at = |needle: &str| log.find(needle).unwrap_or_else(|| panic!("no {needle:?} in\n{log}"));
    // The registry's version 1, then its version 2 taken between two
    // images, then kept when the registry went.
    let first = at("map version 1 (3 lamps, fingerprint ");
    assert!(
        log[first..].lines().next().unwrap().ends_with("from the registry"),
        "{log}"
    );
    let second = at("map version 2 (fingerprint ");
    assert!(
        log[second..]
            .lines()
            .next()
            .unwrap()
            .ends_with("taken from registry, was version 1"),
        "{log}"
    );
    let gone = at("the registry is gone: the map is kept");
    assert!(first < second && second < gone, "{log}");
    assert_eq!(one(dir, "set.json")["version"], 2);
    // Located all along: poses for most of the images.
    let counts = &log[at(" image(s) received, ")..];
    let published: usize = counts
        .split(", ")
        .nth(1)
        .and_then(|p| p.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{log}"));
    assert!(published >= 30, "{log}");
    // The robot's sightings reached the registry: every lamp seen, none
    // found wrong.
    let health = one(dir, "health.json");
    let robots = health["robots"].as_array().unwrap();
    assert_eq!(robots.len(), 1, "{health}");
    assert_eq!(robots[0]["robot"], "vlp_locator");
    assert!(robots[0]["images"].as_u64().unwrap() >= 20, "{health}");
    let lamps = health["lamps"].as_array().unwrap();
    assert_eq!(lamps.len(), 3, "{health}");
    for l in lamps {
        assert_eq!(l["status"], "ok", "{health}");
        assert!(l["sightings"].as_u64().unwrap() >= 20, "{health}");
    }
    // Killed, the registry had kept the health as each lamp's status
    // changed (unseen to ok).
    let kept: Value = serde_json::from_str(&read(dir, "st/health.json")).unwrap();
    assert_eq!(kept["lamps"].as_object().unwrap().len(), 3, "{kept}");
    let text = read(dir, "health.txt");
    assert!(text.starts_with("map version 2: 3 lamps, 3 ok\n"), "{text}");
    assert_eq!(text.lines().filter(|l| l.starts_with("lamp ")).count(), 3, "{text}");
    assert!(text.contains("robot vlp_locator: "), "{text}");
}

#[test]
fn the_registry_publishes_the_lamps_health_on_ros_diagnostics() {
    let Some(py) = crate::common::python_peer("eclipse-zenoh, rosbags, numpy and pillow") else {
        return;
    };
    let peer = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/zenoh_peer.py");
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let scenario = crate::common::drive_scenario(dir, 4);
    let out = crate::common::vlp(&["simulate", s(&scenario), "-o", s(&dir.join("drive")), "--ideal"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // The peer is the ROS 2 graph; the robot's own ROS session reaches
    // only the registry's Zenoh session, so what the peer gets on
    // /diagnostics is the registry's.
    let script = format!(
        "ip link set lo up; cd {dir}; V={vlp}
         VLP_PEER_READY=peer.ready timeout 60 {py} {peer} --listen-only 14 17465 > peer.jsonl 2> peer.log & p=$!
         for i in $(seq 300); do [ -e peer.ready ] && break; sleep 0.1; done
         $V registry serve --state st --map drive/map.toml --camera drive/camera.yaml --listen tcp/127.0.0.1:17464 \
            --duration 12 --health-period 1 --ros-diagnostics --ros-connect tcp/127.0.0.1:17465 2> serve.log & srv=$!
         for i in $(seq 100); do $V registry show --connect tcp/127.0.0.1:17464 > /dev/null 2>&1 && break; sleep 0.1; done
         $V ros run --map drive/map.toml --camera drive/camera.yaml drive/images/*.png --fps 15 --loop --wait 0 \
            --listen tcp/127.0.0.1:17466 --registry --registry-connect tcp/127.0.0.1:17464 --duration 6 2> run.log
         wait $srv; wait $p; exit 0",
        dir = q(s(dir)),
        vlp = q(env!("CARGO_BIN_EXE_vlp")),
        py = q(s(&py)),
        peer = q(s(&peer)),
    );
    in_loopback(&script, dir, "serve.log");
    let serve = read(dir, "serve.log");
    assert!(
        serve.contains("publishing the lamps' health on /diagnostics (domain 0)"),
        "{serve}"
    );
    let lines = json_lines(&read(dir, "peer.jsonl"));
    let counts = lines.iter().find_map(|l| l.get("counts")).unwrap_or_else(|| {
        panic!(
            "{lines:?}
{}",
            read(dir, "peer.log")
        )
    });
    // Reports every second while the robot's sightings come: a few.
    let n = counts["/diagnostics"].as_u64().unwrap();
    assert!(
        n >= 2,
        "{counts}
{serve}
{}",
        read(dir, "run.log")
    );
    assert_eq!(counts["/vlp/pose"], 0, "the robot's own graph is apart: {counts}");
}

/// A plant's deployment: every session connects to one Zenoh router (a
/// third-party one: Python `eclipse-zenoh` in router mode). The registry
/// and its users meet through it, and two robots on it, each in its own
/// namespace, take only their own images.
#[test]
fn a_registry_and_two_robots_meet_through_a_router_each_robot_apart() {
    let Some(py) = crate::common::python_peer("eclipse-zenoh") else {
        return;
    };
    let router = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../bench/fleet/router.py");
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let scenario = crate::common::drive_scenario(dir, 5);
    let out = crate::common::vlp(&["simulate", s(&scenario), "-o", s(&dir.join("drive")), "--ideal"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r = "tcp/127.0.0.1:17467";
    let script = format!(
        "ip link set lo up; cd {dir}; V={vlp}
         timeout 60 {py} {router} {r} 30 2> router.log & p=$!
         sleep 1
         $V registry serve --state st --map drive/map.toml --camera drive/camera.yaml --connect {r} --duration 20 2> serve.log & srv=$!
         for i in $(seq 100); do $V registry show --connect {r} > /dev/null 2>&1 && break; sleep 0.1; done
         robot() {{ $V ros run --namespace /robot$1 --robot-frame robot$1/base_link --connect {r} --map drive/map.toml \
               --camera drive/camera.yaml drive/images/*.png --fps 10 --loop --wait 0 \
               --registry --registry-connect {r} --duration 6 2> robot$1.log; }}
         robot 1 & r1=$!
         robot 2 & r2=$!
         wait $r1 $r2
         $V registry report --connect {r} --json > health.json 2> health.log
         kill $srv $p; wait; exit 0",
        dir = q(s(dir)),
        vlp = q(env!("CARGO_BIN_EXE_vlp")),
        py = q(s(&py)),
        router = q(s(&router)),
    );
    in_loopback(&script, dir, "serve.log");
    let serve = read(dir, "serve.log");
    let health = one(dir, "health.json");
    let robots: Vec<&str> = health["robots"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["robot"].as_str().unwrap())
        .collect();
    assert_eq!(robots, ["robot1", "robot2"], "{health}\n{serve}");
    for n in [1, 2] {
        let log = read(dir, &format!("robot{n}.log"));
        assert!(log.contains("from the registry"), "{log}");
        // What its own camera published, its locator received: no more.
        let number = |after: &str| -> usize {
            let at = log.find(after).unwrap_or_else(|| panic!("no {after:?} in {log}"));
            log[..at].rsplit([' ', ':']).next().unwrap().trim().parse().unwrap()
        };
        let sent = number(" frame(s) published on camera/image_raw");
        let received = number(" image(s) received");
        assert!(
            sent >= 30 && received <= sent,
            "robot{n}: {received} received, {sent} sent\n{log}"
        );
    }
}

#[test]
fn a_registry_with_no_endpoint_is_refused_before_its_state_is_made() {
    // Regression: with neither --connect nor --listen the registry wrote
    // its state folder, then failed on Zenoh's own words.
    let tmp = tempfile::tempdir().unwrap();
    let state = tmp.path().join("state");
    let err = crate::common::fails(&[
        "registry",
        "serve",
        "--state",
        s(&state),
        "--camera",
        &paper("camera.yaml"),
        "--map",
        &paper("map.toml"),
        "--duration",
        "1",
    ]);
    assert!(err.contains("--connect") && err.contains("--listen"), "{err}");
    assert!(!state.exists(), "state made: {err}");
    let err = crate::common::fails(&["registry", "show"]);
    assert!(err.contains("--connect"), "{err}");
}

#[test]
fn a_registry_whose_router_never_answers_ends_at_its_duration() {
    // Regression: the wait for the router ignored --duration, and a
    // script's registry hung when its router failed to start.
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let script = format!(
        "ip link set lo up; cd {dir}
         if {vlp} registry serve --state st --map {map} --camera {camera} --connect tcp/127.0.0.1:17469 \
            --duration 2 2> serve.log; then echo served >> serve.log; exit 1; fi; exit 0",
        dir = q(s(dir)),
        vlp = q(env!("CARGO_BIN_EXE_vlp")),
        map = q(&paper("map.toml")),
        camera = q(&paper("camera.yaml")),
    );
    let started = std::time::Instant::now();
    in_loopback(&script, dir, "serve.log");
    let log = read(dir, "serve.log");
    assert!(started.elapsed() < std::time::Duration::from_secs(60), "{log}");
    assert!(log.contains("waiting for the router at tcp/127.0.0.1:17469"), "{log}");
    assert!(
        log.contains("no router answered at tcp/127.0.0.1:17469 within --duration"),
        "{log}"
    );
}
