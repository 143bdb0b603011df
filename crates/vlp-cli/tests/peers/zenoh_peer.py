#!/usr/bin/env python3
"""A ROS 2 peer nobody here wrote the middleware of: Python `eclipse-zenoh`
speaking rmw_zenoh's key format, with `rosbags` for the CDR. It listens on
tcp/127.0.0.1:PORT (multicast scouting and gossip off), publishes PNG
frames as sensor_msgs/msg/Image on /camera/image_raw stamped
START + i / FPS, and prints each /vlp/pose it receives as a JSON line
(t, x, y, z, yaw, covariance diagonal). It sends the frames in rounds until
it has seen a pose (vlp may connect after the first frames), then once
more in full, and stops a few seconds after.

    zenoh_peer.py PORT START FPS FRAME.png...
"""

import json
import math
import struct
import sys
import threading
import time

import numpy as np
import zenoh
from PIL import Image as Pil
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

HASH = "RIHS01_" + "0" * 64


def main():
    port, start, fps, files = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), sys.argv[4:]
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(
        "bool ok\ngeometry_msgs/PoseWithCovarianceStamped pose\nstring message\n",
        "vlp_msgs/msg/GetPoseResponse"))
    Image = store.types["sensor_msgs/msg/Image"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    frames = [np.asarray(Pil.open(p).convert("L"), dtype=np.uint8) for p in files]

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", f'["tcp/127.0.0.1:{port}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    session = zenoh.open(conf)
    poses, lock = [], threading.Lock()

    def on_pose(sample):
        msg = store.deserialize_cdr(bytes(sample.payload.to_bytes()),
                                    "geometry_msgs/msg/PoseWithCovarianceStamped")
        q = msg.pose.pose.orientation
        line = {
            "key": str(sample.key_expr),
            "t": msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
            "frame": msg.header.frame_id,
            "x": msg.pose.pose.position.x,
            "y": msg.pose.pose.position.y,
            "z": msg.pose.pose.position.z,
            "yaw": 2 * math.atan2(q.z, q.w),
            "variances": [float(msg.pose.covariance[7 * i]) for i in range(6)],
        }
        with lock:
            poses.append(line)
        print(json.dumps(line), flush=True)

    session.declare_subscriber("0/vlp/pose/**", on_pose)
    pub = session.declare_publisher(f"0/camera/image_raw/sensor_msgs::msg::dds_::Image_/{HASH}")

    def send_all():
        for i, pixels in enumerate(frames):
            t_ns = round((start + i / fps) * 1e9)
            msg = Image(
                header=Header(stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id="camera_optical"),
                height=pixels.shape[0], width=pixels.shape[1], encoding="mono8", is_bigendian=0,
                step=pixels.shape[1], data=pixels.reshape(-1),
            )
            pub.put(bytes(store.serialize_cdr(msg, "sensor_msgs/msg/Image")))
            time.sleep(1.0 / fps)

    deadline = time.time() + 60
    while time.time() < deadline:
        send_all()
        with lock:
            if poses:
                break
    # vlp is connected: the whole sequence once more, from a later start so
    # that the stamps keep increasing.
    start += len(frames) / fps + 10.0
    print(json.dumps({"round": "full", "start": start}), flush=True)
    send_all()
    # The location request: vlp_msgs/srv/GetPose, an empty request (one
    # placeholder byte) with rmw_zenoh's attachment (sequence number,
    # timestamp, the client's gid as a length-prefixed array, as zenoh-ext
    # serialises them).
    attachment = struct.pack("<qq", 1, time.time_ns()) + bytes([16]) + bytes(range(16))
    replies = session.get("0/vlp/get_pose/*/*", payload=bytes([0, 1, 0, 0, 0]), attachment=attachment, timeout=5.0)
    for reply in replies:
        if reply.ok is None:
            print(json.dumps({"service_error": str(reply.err.payload.to_string())}), flush=True)
            continue
        r = store.deserialize_cdr(bytes(reply.ok.payload.to_bytes()), "vlp_msgs/msg/GetPoseResponse")
        pose = r.pose.pose.pose
        q = pose.orientation
        print(json.dumps({"service": {
            "key": str(reply.ok.key_expr), "ok": bool(r.ok), "message": r.message,
            "t": r.pose.header.stamp.sec + r.pose.header.stamp.nanosec * 1e-9,
            "x": pose.position.x, "y": pose.position.y, "yaw": 2 * math.atan2(q.z, q.w),
        }}), flush=True)
    time.sleep(1)
    session.close()


if __name__ == "__main__":
    main()
