#!/usr/bin/env python3
"""A live view of a vlp run in the Rerun viewer, for people without rviz.

Reads the JSON lines of `vlp track` or `vlp locate` (the contract's output,
one line a frame) as they are written, and shows:
- the map: each lamp at its position with its LED-ID and name, hazard lamps
  in orange with their note;
- the robot: its pose (position and heading), the path so far (measured
  frames in green, bridged ones in amber), its 3-sigma position ellipse from
  the line's covariance, magnified (`--ellipse-scale`, since a few mm would
  not show at the scale of a plant), and a ray to each lamp recognised in
  the frame, labelled with its ID;
- the camera: each frame's image with the recognised lamps' centres and IDs
  (`--images`);
- the quality over time: the position sigma, and the error against the
  simulator's truth when `--truth` is given; each `ok:false` frame's reason
  and each hazard warning in a log.

Usage (in a throwaway virtual environment; the viewer comes with the SDK):
    python3 -m venv /tmp/rrvenv && /tmp/rrvenv/bin/pip install rerun-sdk
    vlp track --map D/map.toml --camera D/camera.yaml --fps 10 D/images/*.png \\
        | /tmp/rrvenv/bin/python viz/rerun/vlp_rerun.py --map D/map.toml --images --spawn

`--spawn` starts a viewer; `--connect URL` streams to a running one (a
viewer on another machine: `rerun --serve-grpc` there, then its URL here);
`--save OUT.rrd` writes a recording to open later. A line that is not the
contract's JSON is reported on stderr with its line number and skipped: one
bad line never stops the view.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tomllib

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

GREEN = [60, 200, 90]
AMBER = [240, 170, 40]
ORANGE = [255, 120, 30]
LAMP = [250, 240, 190]
TRUTH = [150, 150, 150]


def load_map(path: str) -> dict[int, dict]:
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as e:
        sys.exit(f"{path}: {e}")
    lamps = {}
    for i, lamp in enumerate(doc.get("lamp", [])):
        try:
            lamps[int(lamp["id"])] = {
                "position": [float(v) for v in lamp["position"]],
                "name": str(lamp.get("name", "")),
                "hazard": lamp.get("hazard"),
                "diameter": float(lamp.get("diameter", 0.2)),
            }
        except (KeyError, TypeError, ValueError) as e:
            sys.exit(f"{path}: lamp {i + 1}: bad or missing field ({e})")
    if not lamps:
        sys.exit(f"{path}: no [[lamp]] entries")
    return lamps


def load_truth(path: str) -> dict[str, dict]:
    """The simulator's truth.jsonl, by image file name."""
    truth = {}
    with open(path, encoding="utf-8") as f:
        for n, line in enumerate(f, 1):
            try:
                t = json.loads(line)
                truth[os.path.basename(t["image"])] = t
            except (json.JSONDecodeError, KeyError, TypeError) as e:
                print(f"{path}:{n}: not a truth line ({e}); skipped", file=sys.stderr)
    return truth


def ellipse(cov_xy: np.ndarray, centre: list[float], scale: float, sigmas: float = 3.0) -> np.ndarray:
    """The `sigmas` ellipse of a 2x2 covariance around `centre`, magnified."""
    w, v = np.linalg.eigh(cov_xy)
    w = np.sqrt(np.clip(w, 0.0, None)) * sigmas * scale
    a = np.linspace(0.0, 2.0 * math.pi, 49)
    pts = (v @ np.vstack([w[0] * np.cos(a), w[1] * np.sin(a)])).T
    return np.column_stack([pts[:, 0] + centre[0], pts[:, 1] + centre[1], np.full(len(a), centre[2])])


def blueprint(images: bool, lamps: dict[int, dict]) -> rrb.Blueprint:
    xs = [lamp["position"][0] for lamp in lamps.values()]
    ys = [lamp["position"][1] for lamp in lamps.values()]
    centre = [(min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2]
    span = max(max(xs) - min(xs), max(ys) - min(ys), 4.0)
    right = [
        rrb.TimeSeriesView(origin="quality", name="position sigma and error (mm)"),
        rrb.TextLogView(origin="log", name="not located, hazards"),
    ]
    if images:
        right.insert(0, rrb.Spatial2DView(origin="camera", name="camera"))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(
                origin="world",
                name="map, robot and recognised lamps",
                # The whole map from above and to one side: the robot's
                # path, its rays and the lamps around it in one view.
                eye_controls=rrb.EyeControls3D(
                    kind=rrb.Eye3DKind.Orbital,
                    position=[centre[0] - 0.05 * span, centre[1] - 0.75 * span, 0.55 * span],
                    look_target=[centre[0], centre[1], 0.0],
                ),
            ),
            rrb.Vertical(*right),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(state="collapsed"),
        collapse_panels=True,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("input", nargs="?", help="JSON lines of vlp track / locate (default: standard input)")
    ap.add_argument("--map", required=True, help="the lamp map (TOML) the run used")
    ap.add_argument("--truth", help="the simulator's truth.jsonl, to plot the error")
    ap.add_argument("--images", action="store_true", help="show each frame's image (read from the line's `image` path)")
    ap.add_argument("--image-every", type=int, default=1, metavar="N", help="show every Nth image (default 1)")
    ap.add_argument("--ellipse-scale", type=float, default=100.0, help="magnification of the 3-sigma ellipse (default 100)")
    out = ap.add_mutually_exclusive_group()
    out.add_argument("--spawn", action="store_true", help="start a viewer (the default)")
    out.add_argument("--connect", metavar="URL", help="stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy")
    out.add_argument("--save", metavar="OUT.rrd", help="write a recording instead")
    ap.add_argument("--screenshot", metavar="PNG", help="with --connect: the viewer saves a screenshot at the end")
    args = ap.parse_args()
    if args.image_every < 1:
        ap.error("--image-every must be at least 1")
    if args.screenshot and not args.connect:
        ap.error("--screenshot needs --connect (the viewer takes it)")

    lamps = load_map(args.map)
    truth = load_truth(args.truth) if args.truth else {}
    bp = blueprint(args.images, lamps)
    rr.init("vlp", spawn=False)
    if args.save:
        rr.save(args.save, default_blueprint=bp)
    elif args.connect:
        rr.connect_grpc(args.connect, default_blueprint=bp)
    else:
        rr.spawn(default_blueprint=bp)

    ids = sorted(lamps)
    rr.log(
        "world/lamps",
        rr.Points3D(
            [lamps[i]["position"] for i in ids],
            radii=[lamps[i]["diameter"] / 2 for i in ids],
            colors=[ORANGE if lamps[i]["hazard"] else LAMP for i in ids],
            labels=[f"{i}: {lamps[i]['hazard']}" if lamps[i]["hazard"] else str(i) for i in ids],
        ),
        static=True,
    )
    rr.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    path: list[list[float]] = []
    path_colors: list[list[int]] = []
    truth_path: list[list[float]] = []
    source = open(args.input, encoding="utf-8") if args.input else sys.stdin
    name = args.input or "standard input"
    for n, line in enumerate(source, 1):
        if not line.strip():
            continue
        try:
            r = json.loads(line)
            ok = bool(r["ok"])
        except (json.JSONDecodeError, KeyError, TypeError) as e:
            print(f"{name}:{n}: not a vlp output line ({e}); skipped", file=sys.stderr)
            continue
        rr.set_time("frame", sequence=n - 1)
        if isinstance(r.get("t"), (int, float)):
            rr.set_time("t", duration=float(r["t"]))
        image = r.get("image")
        if isinstance(image, str):
            t = truth.get(os.path.basename(image))
            if t is not None:
                truth_path.append([t["x"], t["y"], t["z"]])
                rr.log("world/truth", rr.LineStrips3D([truth_path], colors=[TRUTH], radii=[0.01]))
            if args.images and (n - 1) % args.image_every == 0 and os.path.isfile(image):
                rr.log("camera/image", rr.EncodedImage(path=image))
        else:
            t = None
        if not ok:
            rr.log("log", rr.TextLog(f"not located: {r.get('error', 'no reason given')}", level=rr.TextLogLevel.WARN))
            rr.log("world/rays", rr.Clear(recursive=False))
            rr.log("camera/image/leds", rr.Clear(recursive=False))
            continue
        try:
            x, y, yaw = (float(r[k]) for k in ("x", "y", "yaw"))
            # A predicted line has no height (the filter is on x, y, yaw).
            z = float(r.get("z", path[-1][2] if path else 0.0))
        except (KeyError, TypeError, ValueError) as e:
            print(f"{name}:{n}: an ok line without a pose ({e}); skipped", file=sys.stderr)
            continue
        predicted = r.get("source") == "predicted"
        path.append([x, y, z])
        path_colors.append(AMBER if predicted else GREEN)
        rr.log("world/path", rr.Points3D(path, colors=path_colors, radii=[0.02]))
        rr.log(
            "world/robot",
            rr.Transform3D(translation=[x, y, z], rotation=rr.RotationAxisAngle(axis=[0, 0, 1], radians=yaw)),
            rr.Arrows3D(vectors=[[0.6, 0.0, 0.0]], radii=[0.04], colors=[AMBER if predicted else GREEN]),
        )
        cov = r.get("covariance")
        if isinstance(cov, list) and len(cov) >= 2:
            c = np.array([row[:2] for row in cov[:2]], dtype=float)
            rr.log(
                "world/uncertainty",
                rr.LineStrips3D(
                    [ellipse(c, [x, y, z], args.ellipse_scale)],
                    colors=[AMBER if predicted else GREEN],
                    labels=[f"3 sigma x{args.ellipse_scale:g}"],
                ),
            )
            rr.log("quality/sigma_x_mm", rr.Scalars(1000.0 * math.sqrt(max(c[0, 0], 0.0))))
            rr.log("quality/sigma_y_mm", rr.Scalars(1000.0 * math.sqrt(max(c[1, 1], 0.0))))
        if t is not None:
            rr.log("quality/error_xy_mm", rr.Scalars(1000.0 * math.hypot(x - t["x"], y - t["y"])))
        leds = [led for led in r.get("leds", []) if isinstance(led, dict) and led.get("id") in lamps]
        # Rays from the robot to its recognised lamps, in the world frame.
        rr.log(
            "world/rays",
            rr.LineStrips3D(
                [[[x, y, z], lamps[led["id"]]["position"]] for led in leds],
                labels=[str(led["id"]) for led in leds],
                colors=[AMBER if predicted else GREEN],
                radii=[0.008],
            ),
        )
        if args.images:
            rr.log(
                "camera/image/leds",
                rr.Points2D(
                    [[led["u"], led["v"]] for led in leds if "u" in led and "v" in led],
                    labels=[str(led["id"]) for led in leds if "u" in led and "v" in led],
                    radii=[12.0],
                    colors=[GREEN],
                ),
            )
        for h in r.get("hazards", []):
            rr.log(
                "log",
                rr.TextLog(
                    f"hazard: lamp {h.get('id')}: {h.get('hazard')}, {h.get('distance', float('nan')):.2f} m away",
                    level=rr.TextLogLevel.INFO,
                ),
            )
    if source is not sys.stdin:
        source.close()
    if args.screenshot:
        recording = rr.get_global_data_recording()
        if recording is not None:
            recording.flush(timeout_sec=30.0)
        rr.Viewer.connect(args.connect).save_screenshot(os.path.abspath(args.screenshot))
    rr.disconnect()


if __name__ == "__main__":
    main()
