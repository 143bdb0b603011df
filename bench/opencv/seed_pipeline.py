#!/usr/bin/env python3
"""The seed paper's VLP pipeline in OpenCV-Python, for a side-by-side
throughput comparison with `vlp locate` (see BENCHMARKS.md).

The same steps as the seed's §III-IV, written the way an OpenCV user would:
PNG decoding (cv2.imread), Otsu threshold of the frame, a vertical closing
that joins each lamp's stripes, external contours as LED-ROIs, the lamp's
centre from its minimum enclosing circle, undistortion (cv2.undistortPoints),
the stripe frequency from the FFT of the ROI's row profile and the LED-ID as
the nearest tone of the map, then the double-LED algorithm (eqs 1 to 5: a
level camera at a known height, the two lamps farthest apart in the image).

Usage (in a throwaway virtual environment, never committed):
    python3 -m venv /tmp/cvenv && /tmp/cvenv/bin/pip install opencv-python-headless numpy
    /tmp/cvenv/bin/python bench/opencv/seed_pipeline.py --map DIR/map.toml \\
        --camera DIR/camera.yaml --height 0.25 DIR/images/*.png > opencv.jsonl

One JSON line per frame in the shape of `vlp locate`'s (so `vlp eval DIR
--located opencv.jsonl` scores it), and the throughput on stderr.
"""

import argparse
import json
import math
import re
import sys
import time
import tomllib

import cv2
import numpy as np


def load_camera(path):
    text = open(path, encoding="utf-8").read()

    def scalar(key):
        m = re.search(rf"^{key}:\s*([-+0-9.eE]+)", text, re.M)
        if not m:
            sys.exit(f"{path}: no `{key}`")
        return float(m.group(1))

    def block(key):
        m = re.search(rf"^{key}:\s*\n(?:\s+\w+:.*\n)*?\s+data:\s*\[([^\]]*)\]", text, re.M)
        if not m:
            sys.exit(f"{path}: no `{key}` data")
        return [float(v) for v in m.group(1).split(",")]

    k = np.array(block("camera_matrix"), dtype=np.float64).reshape(3, 3)
    dist = np.array(block("distortion_coefficients"), dtype=np.float64)
    return {"K": k, "dist": dist, "line_time": scalar("line_time"), "width": int(scalar("image_width"))}


def load_map(path):
    with open(path, "rb") as f:
        lamps = tomllib.load(f)["lamp"]
    return [
        {"id": l["id"], "pos": np.array(l["position"], dtype=np.float64), "f": l["frequency"], "d": l["diameter"]}
        for l in lamps
    ]


def locate(img, cam, lamps, height):
    lt = cam["line_time"]
    periods = [1.0 / (l["f"] * lt) for l in lamps]
    # LED-ROI extraction: Otsu, then a vertical closing as long as the
    # longest dark stripe, so that each lamp's stripes make one blob.
    _, mask = cv2.threshold(img, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    k = int(math.ceil(max(periods))) + 1
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_RECT, (3, k)))
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    found = []
    for c in contours:
        x, y, w, h = cv2.boundingRect(c)
        if w < 8 or h < 8:
            continue  # hot pixels, radiation specks
        (cx, cy), r = cv2.minEnclosingCircle(c)
        # The stripe frequency: FFT of the row profile of the ROI's middle.
        roi = img[y : y + h, x + w // 4 : x + w - w // 4].astype(np.float32)
        if roi.size == 0:
            continue
        profile = roi.mean(axis=1)
        profile -= profile.mean()
        n = 4096
        spectrum = np.abs(np.fft.rfft(profile * np.hanning(len(profile)), n))
        freqs = np.fft.rfftfreq(n)  # cycles per row
        band = (freqs > 1.0 / (1.4 * max(periods))) & (freqs < 1.0 / (0.7 * min(periods)))
        if not band.any():
            continue
        f_rows = freqs[band][np.argmax(spectrum[band])]
        f_hz = f_rows / lt
        # LED-ID: the nearest tone, within 10 %.
        best = min(lamps, key=lambda l: abs(l["f"] - f_hz))
        if abs(best["f"] - f_hz) > 0.1 * best["f"]:
            continue
        found.append((best, cx, cy))
    if len(found) < 2:
        return None, f"{len(found)} lamp(s) recognised"
    # Double-LED positioning on the pair farthest apart in the image.
    pts = np.array([[p[1], p[2]] for p in found], dtype=np.float64).reshape(-1, 1, 2)
    rays = cv2.undistortPoints(pts, cam["K"], cam["dist"]).reshape(-1, 2)
    i, j, far = 0, 1, -1.0
    for a in range(len(found)):
        for b in range(a + 1, len(found)):
            d = float(np.hypot(*(pts[a, 0] - pts[b, 0])))
            if d > far:
                i, j, far = a, b, d
    li, lj = found[i][0], found[j][0]
    pc_i = rays[i] * (li["pos"][2] - height)
    pc_j = rays[j] * (lj["pos"][2] - height)
    dc = pc_i - pc_j
    dw = li["pos"][:2] - lj["pos"][:2]
    yaw = math.atan2(dw[1], dw[0]) - math.atan2(dc[1], dc[0])
    cy_, sy = math.cos(yaw), math.sin(yaw)
    rot = np.array([[cy_, -sy], [sy, cy_]])
    c = li["pos"][:2] - rot @ pc_i
    yaw = math.atan2(math.sin(yaw), math.cos(yaw))
    leds = [{"id": l[0]["id"], "u": l[1], "v": l[2]} for l in found]
    return {"x": c[0], "y": c[1], "z": height, "yaw": yaw, "leds": leds}, None


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", required=True)
    ap.add_argument("--camera", required=True)
    ap.add_argument("--height", type=float, required=True, help="camera height above the floor, m")
    ap.add_argument("--threads", type=int, default=1, help="OpenCV's threads (0: its default, all cores)")
    ap.add_argument("frames", nargs="+")
    a = ap.parse_args()
    cam, lamps = load_camera(a.camera), load_map(a.map)
    if a.threads > 0:
        cv2.setNumThreads(a.threads)
    t0 = time.perf_counter()
    ok = 0
    for path in a.frames:
        img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if img is None:
            print(json.dumps({"image": path, "ok": False, "error": "cannot read"}))
            continue
        pose, err = locate(img, cam, lamps, a.height)
        if pose is None:
            print(json.dumps({"image": path, "ok": False, "error": err}))
        else:
            ok += 1
            print(json.dumps({"image": path, "ok": True, **pose}))
    dt = time.perf_counter() - t0
    n = len(a.frames)
    print(f"opencv seed pipeline: {n} frames in {dt:.2f} s ({1e3 * dt / n:.1f} ms per frame, "
          f"{n / dt:.1f} frames/s, OpenCV threads {cv2.getNumThreads()}), {ok} located", file=sys.stderr)


if __name__ == "__main__":
    main()
