#!/usr/bin/env python3
"""What a fleet publishes, as one JSON line per message with its time of
arrival: every robot's /ROBOT/vlp/pose and /ROBOT/vlp/hazards, and the
locators' /diagnostics (map version and its first stamp), read through
the router at ENDPOINT with rmw_zenoh's keys (decoded with `rosbags`).

    monitor.py ENDPOINT SECONDS
"""

import json
import math
import sys
import threading
import time

import zenoh
from rosbags.typesys import Stores, get_typestore

LOCK = threading.Lock()


def emit(obj):
    with LOCK:
        print(json.dumps(obj), flush=True)


def dds(name):
    *path, last = name.split("/")
    return "::".join(path) + "::dds_::" + last + "_"


def main():
    endpoint, seconds = sys.argv[1], float(sys.argv[2])
    store = get_typestore(Stores.ROS2_JAZZY)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", f'["{endpoint}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)

    def key(topic, typ):
        # rmw_zenoh's data key: domain, topic, type and its hash.
        return f"0/{topic}/{dds(typ)}/{store.hash_rihs01(typ)}"

    def robot_of(k):
        # 0/robot3/vlp/pose/TYPE/HASH -> robot3
        return str(k).split("/")[1]

    def on_pose(sample):
        now = time.time()
        robot = robot_of(sample.key_expr)
        msg = store.deserialize_cdr(bytes(sample.payload.to_bytes()),
                                    "geometry_msgs/msg/PoseWithCovarianceStamped")
        q = msg.pose.pose.orientation
        emit({"pose": robot, "at": now,
              "t": msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
              "x": msg.pose.pose.position.x, "y": msg.pose.pose.position.y,
              "yaw": 2 * math.atan2(q.z, q.w)})

    def on_hazard(sample):
        now = time.time()
        robot = robot_of(sample.key_expr)
        msg = store.deserialize_cdr(bytes(sample.payload.to_bytes()), "std_msgs/msg/String")
        emit({"hazard": robot, "at": now, "text": msg.data})

    def on_diagnostics(sample):
        now = time.time()
        msg = store.deserialize_cdr(bytes(sample.payload.to_bytes()),
                                    "diagnostic_msgs/msg/DiagnosticArray")
        for s in msg.status:
            values = {v.key: v.value for v in s.values}
            if "map version" in values:
                emit({"diagnostics": s.hardware_id, "at": now, "name": s.name,
                      "version": values.get("map version"),
                      "from_stamp": values.get("map version from stamp")})

    pose = "geometry_msgs/msg/PoseWithCovarianceStamped"
    subs = [
        session.declare_subscriber(key("*/vlp/pose", pose), on_pose),
        session.declare_subscriber(key("*/vlp/hazards", "std_msgs/msg/String"), on_hazard),
        session.declare_subscriber(key("diagnostics", "diagnostic_msgs/msg/DiagnosticArray"), on_diagnostics),
    ]
    emit({"monitor": "up", "at": time.time()})
    time.sleep(seconds)
    del subs
    session.close()


if __name__ == "__main__":
    main()
