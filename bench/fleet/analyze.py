#!/usr/bin/env python3
"""The figures of a fleet run (`bench/fleet/run.sh OUT`):

- each robot's poses against the corridor's truth (matched by stamp: the
  camera node's first stamp and the frame rate give each image's frame,
  the recording looping), median, 95th percentile and largest error; the
  first second after each loop (the robot taken back from the corridor's
  end to its start between two images) is counted apart; and by the map
  version they were located with (version 4, the re-surveyed map, has
  lamp 110 2 mm off the world's);
- each change's reach: when each robot's locator took the new version
  (its log), and its first hazard warning of lamp 104 after that;
  warnings with an older note after a robot took a newer version;
- the diagnostics: each robot's map versions and their first stamps;
- CPU (share of one core) and memory (largest resident set) of the
  router, the registry and the robots over the run.

    analyze.py OUT
"""

import json
import os
import re
import statistics
import sys


def lines(path):
    with open(path) as f:
        return [l for l in f if l.strip()]


def main():
    out = sys.argv[1]
    run = json.load(open(os.path.join(out, "run.json")))
    n, fps, frames = run["robots"], run["fps"], run["frames"]
    truth = [json.loads(l) for l in lines(os.path.join(out, "co/truth.jsonl"))]
    t_first = truth[0]["t"]
    mon = [json.loads(l) for l in lines(os.path.join(out, "monitor.jsonl"))]
    robots = [f"robot{i}" for i in range(1, n + 1)]
    logs = {r: lines(os.path.join(out, f"{r}.log")) for r in robots}
    report = {"robots": n, "fps": fps, "seconds": run["seconds"]}

    # Accuracy.
    errors, counts, by_version = {}, {}, {}
    for r in robots:
        t0 = None
        for l in logs[r]:
            m = re.search(r"stamps from ([0-9.]+) s", l)
            if m:
                t0 = float(m.group(1))
                break
        # When the robot took each version (its log), to score the poses
        # by the map they were located with.
        taken = [float("-inf")]
        for l in logs[r]:
            ts, text = l.split(" ", 1)
            if "taken from registry" in text:
                taken.append(float(ts))
        e, jumps = [], 0
        for p in mon:
            if p.get("pose") != r or t0 is None:
                continue
            i = round((p["t"] - t0) * fps)
            k = i % frames
            counts[r] = counts.get(r, 0) + 1
            # The replay's loop moves the robot from the corridor's end
            # back to its start between two images: the filter bridges
            # the first second after as a robot cannot jump. Not scored.
            if i >= frames and k < fps:
                jumps += 1
                continue
            tr = truth[k]
            err = 1e3 * ((p["x"] - tr["x"]) ** 2 + (p["y"] - tr["y"]) ** 2) ** 0.5
            e.append(err)
            v = 1 + max(j for j, t in enumerate(taken) if t <= p["t"])
            by_version.setdefault(v, []).append(err)
        errors[r] = sorted(e)
        report.setdefault("after_loop_jump_not_scored", {})[r] = jumps
    def stats(e):
        if not e:
            return None
        return {"poses": len(e), "median_mm": round(statistics.median(e), 2),
                "p95_mm": round(e[int(0.95 * (len(e) - 1))], 2), "max_mm": round(e[-1], 2)}
    report["accuracy"] = {r: stats(errors[r]) for r in robots}
    everyone = sorted(x for r in robots for x in errors[r])
    report["accuracy_all"] = stats(everyone)
    # Version 4 is the re-surveyed map (lamp 110 2 mm off where the world
    # has it): its poses are scored apart.
    report["accuracy_by_map_version"] = {v: stats(sorted(e)) for v, e in sorted(by_version.items())}
    report["accuracy_surveyed_map"] = stats(sorted(x for v, e in by_version.items() if v < 4 for x in e))
    report["accuracy_resurveyed_map"] = stats(sorted(x for v, e in by_version.items() if v >= 4 for x in e))
    secs = run["seconds"]
    report["poses_per_s"] = {r: round(counts.get(r, 0) / secs, 2) for r in robots}

    # Changes.
    changes = []
    path = os.path.join(out, "changes.log")
    for l in (lines(path) if os.path.exists(path) else []):
        at, what = l.split(" ", 1)
        changes.append((float(at), what.strip()))
    reach = []
    for version, (at, what) in enumerate(changes, start=2):
        taken = {}
        for r in robots:
            for l in logs[r]:
                ts, text = l.split(" ", 1)
                if f"map version {version} " in text and "taken from registry" in text:
                    taken[r] = round(1e3 * (float(ts) - at), 1)
                    break
        warn = {}
        for r in robots:
            for p in mon:
                if p.get("hazard") == r and p["at"] > at and "lamp 104" in p["text"]:
                    warn[r] = {"after_s": round(p["at"] - at, 2), "text": p["text"]}
                    break
        reach.append({"change": what, "version": version,
                      "taken_ms": taken,
                      "taken_ms_max": max(taken.values()) if taken else None,
                      "robots_taken": len(taken),
                      "first_warning_of_lamp_104": warn})
    report["changes"] = reach

    # Stale warnings: a lamp 104 warning whose note is not the one of the
    # version the robot had taken at that moment.
    notes = [None]  # version 1: the corridor's own (none on lamp 104)
    for _, what in changes:
        m = re.search(r'--note (.*)$', what)
        if "set-hazard" in what and m:
            notes.append(m.group(1).strip().strip('"'))
        elif "--clear" in what:
            notes.append(None)
        else:
            notes.append(notes[-1])
    stale = []
    for r in robots:
        taken_at = [0.0]
        for version in range(2, len(changes) + 2):
            t = None
            for l in logs[r]:
                ts, text = l.split(" ", 1)
                if f"map version {version} " in text and "taken from registry" in text:
                    t = float(ts)
                    break
            taken_at.append(t if t is not None else float("inf"))
        for p in mon:
            if p.get("hazard") != r or "lamp 104" not in p["text"]:
                continue
            v = max(i for i, t in enumerate(taken_at) if t <= p["at"])
            note = notes[v]
            if note is None or note not in p["text"]:
                stale.append({"robot": r, "at": p["at"], "version": v + 1, "text": p["text"]})
    report["stale_warnings"] = stale

    # Diagnostics.
    def number(text):
        try:
            return float(text)
        except (TypeError, ValueError):
            return None

    diag = {}
    for p in mon:
        # Before its first image a version has no stamp ("no image yet").
        if "diagnostics" in p and number(p["from_stamp"]) is not None:
            d = diag.setdefault(p["diagnostics"], {})
            d.setdefault(p["version"], p["from_stamp"])
    report["diagnostics_versions"] = diag
    # Each version's first stamp is one of the robot's image stamps, after
    # the change was made, later than the version before: every image
    # was located with one version, switched between two images.
    t0s = {}
    for r in robots:
        for l in logs[r]:
            m = re.search(r"stamps from ([0-9.]+) s", l)
            if m:
                t0s[f"{r}_camera"] = float(m.group(1))
                break
    checked = {}
    for hw, versions in diag.items():
        t0 = t0s.get(hw)
        ok, last = True, None
        for v, stamp in sorted(((int(v), float(st)) for v, st in versions.items() if v.isdigit())):
            on_grid = t0 is not None and abs((stamp - t0) * fps - round((stamp - t0) * fps)) < 1e-2
            after = v == 1 or (v - 2 < len(changes) and stamp >= changes[v - 2][0] - 1.0 / fps)
            ok &= on_grid and after and (last is None or stamp > last)
            last = stamp
        checked[hw] = ok
    report["versions_switched_between_images"] = checked

    # Load.
    load = [json.loads(l) for l in lines(os.path.join(out, "load.jsonl"))]
    tck = os.sysconf("SC_CLK_TCK")
    by = {}
    for s in load:
        by.setdefault(s["who"], []).append(s)
    res = {}
    for who, ss in by.items():
        first, last = ss[0], ss[-1]
        dt = last["at"] - first["at"]
        cpu = (last["ticks"] - first["ticks"]) / tck / dt if dt > 0 else None
        res[who] = {"cpu_core_share": round(cpu, 4) if cpu is not None else None,
                    "rss_max_mb": round(max(s["rss_kb"] for s in ss) / 1024, 1),
                    "over_s": round(dt, 1)}
    report["load"] = res
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
