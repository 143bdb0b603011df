#!/usr/bin/env python3
"""A ROS 2 peer nobody here wrote the middleware of: Python `eclipse-zenoh`
speaking rmw_zenoh's key format, with `rosbags` for the CDR. It listens on
tcp/127.0.0.1:PORT (multicast scouting and gossip off), publishes PNG
frames as sensor_msgs/msg/Image on /camera/image_raw stamped
START + i / FPS, and prints each /vlp/pose it receives as a JSON line
(t, x, y, z, yaw, covariance diagonal). It sends the frames in rounds until
it has seen a pose (vlp may connect after the first frames), then once
more in full, and stops a few seconds after.

It keys everything as a C++ rmw_zenoh node does: with the REP-2016 type
hash of each type, computed by rosbags from ROS 2 Jazzy's definitions, and
listens only on those exact keys. At the end it prints the ROS graph's
liveliness tokens and how many messages each topic brought.

    zenoh_peer.py [--topics] [--odom DX,DY,DYAW TRUTH.jsonl] PORT START FPS FRAME.png...
    zenoh_peer.py --listen-only SECONDS PORT

With --odom it is also the robot's wheel odometry: before each frame it
publishes odom -> base_link on /tf, the truth moved by a fixed drift
(odom_from_map = DX, DY, DYAW), stamped halfway to the next frame (so the
locator interpolates), and it prints each transform it receives on /tf.
With --topics too, it publishes that odometry as nav_msgs/msg/Odometry on
/odom instead, and a level IMU (sensor_msgs/msg/Imu, the odometry's
heading) on /imu, as a robot's drivers do.

With --listen-only it publishes nothing: it prints the poses and counts
what /camera/camera_info and vlp's topics bring for SECONDS.
"""

import json
import os
import math
import struct
import sys
import threading
import time

import numpy as np
import zenoh
from PIL import Image as Pil
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

TOPICS = {
    "/vlp/pose": "geometry_msgs/msg/PoseWithCovarianceStamped",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/vlp/path": "nav_msgs/msg/Path",
    "/vlp/markers": "visualization_msgs/msg/MarkerArray",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/vlp/hazards": "std_msgs/msg/String",
    "/camera/camera_info": "sensor_msgs/msg/CameraInfo",
}


PRINT = threading.Lock()


def emit(obj):
    """One JSON line; callbacks run on several threads, lines never mix."""
    with PRINT:
        print(json.dumps(obj), flush=True)


def dds(name):
    *path, last = name.split("/")
    return "::".join(path) + "::dds_::" + last + "_"


def service_hash(store, base, request, response):
    """REP-2016 hash of a service, rosidl's way: a type with request,
    response and event messages. rosbags hashes the parts; its Jazzy store
    has ServiceEventInfo's char[16] as char where rosidl has uint8."""
    consts, fields = store.fielddefs["service_msgs/msg/ServiceEventInfo"]
    store.fielddefs["service_msgs/msg/ServiceEventInfo"] = (consts, [
        (n, (d[0], ((d[1][0][0], ("uint8", 0)), 16)) if n == "client_gid" else d) for n, d in fields])

    def fix(o):
        if isinstance(o, str):
            return o.replace("/srv/msg/", "/srv/")
        if isinstance(o, (list, tuple)):
            return type(o)(fix(x) for x in o)
        return o

    def reg(name, text):
        store.register({fix(k): fix(v) for k, v in get_types_from_msg(text, name).items()})

    reg(base + "_Request", request)
    reg(base + "_Response", response)
    reg(base + "_Event", f"service_msgs/ServiceEventInfo info\n{base}_Request[<=1] request\n{base}_Response[<=1] response\n")
    reg(base, f"{base}_Request request_message\n{base}_Response response_message\n{base}_Event event_message\n")
    return store.hash_rihs01(base)


def main():
    listen_only = None
    odom = None
    topics = sys.argv[1] == "--topics"
    if topics:
        del sys.argv[1]
    if sys.argv[1] == "--odom":
        dx, dy, dyaw = (float(v) for v in sys.argv[2].split(","))
        with open(sys.argv[3]) as f:
            truth = [json.loads(line) for line in f if line.strip()]
        odom = (dx, dy, dyaw, truth)
        del sys.argv[1:4]
    if sys.argv[1] == "--listen-only":
        listen_only = float(sys.argv[2])
        port, start, fps, files = int(sys.argv[3]), 0.0, 1.0, []
    else:
        port, start, fps, files = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), sys.argv[4:]
        del TOPICS["/camera/camera_info"]
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(
        "bool ok\ngeometry_msgs/PoseWithCovarianceStamped pose\nstring message\n",
        "vlp_msgs/msg/GetPoseResponse"))
    # The method checked on a service whose Jazzy hash is published.
    add = service_hash(store, "example_interfaces/srv/AddTwoInts", "int64 a\nint64 b\n", "int64 sum\n")
    assert add == "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a", add
    get_pose = service_hash(store, "vlp_msgs/srv/GetPose", "",
                            "bool ok\ngeometry_msgs/PoseWithCovarianceStamped pose\nstring message\n")
    get_parameters = service_hash(store, "rcl_interfaces/srv/GetParameters", "string[] names\n",
                                  "rcl_interfaces/ParameterValue[] values\n")
    assert get_parameters == "RIHS01_bf9803d5c74cf989a5de3e0c2e99444599a627c7ff75f97b8c05b01003675cbc", get_parameters
    set_parameters = service_hash(store, "rcl_interfaces/srv/SetParameters", "rcl_interfaces/Parameter[] parameters\n",
                                  "rcl_interfaces/SetParametersResult[] results\n")
    assert set_parameters == "RIHS01_56eed9a67e169f9cb6c1f987bc88f868c14a8fc9f743a263bc734c154015d7e0", set_parameters
    store.register(get_types_from_msg("rcl_interfaces/Parameter[] parameters\n", "vlp_test/msg/Set"))
    store.register(get_types_from_msg("rcl_interfaces/SetParametersResult[] results\n", "vlp_test/msg/SetResults"))
    store.register(get_types_from_msg("string[] names\n", "vlp_test/msg/Names"))
    store.register(get_types_from_msg("rcl_interfaces/ParameterValue[] values\n", "vlp_test/msg/Values"))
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
    poses, lock, last = [], threading.Lock(), [0.0]
    counts = {topic: 0 for topic in TOPICS}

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
            last[0] = time.time()
        emit(line)

    def counter(topic, typ):
        def on_message(sample):
            store.deserialize_cdr(bytes(sample.payload.to_bytes()), typ)
            with lock:
                counts[topic] += 1
        return on_message

    def key(topic, typ, hash_):
        return f"0/{topic.strip('/')}/{dds(typ)}/{hash_}"

    def on_tf(sample):
        msg = store.deserialize_cdr(bytes(sample.payload.to_bytes()), "tf2_msgs/msg/TFMessage")
        for tf in msg.transforms:
            if tf.header.frame_id == "odom":
                continue  # our own odometry
            q = tf.transform.rotation
            emit({"tf": {
                "t": tf.header.stamp.sec + tf.header.stamp.nanosec * 1e-9,
                "parent": tf.header.frame_id, "child": tf.child_frame_id,
                "x": tf.transform.translation.x, "y": tf.transform.translation.y,
                "yaw": math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z)),
            }})

    subscribers = [session.declare_subscriber(key("/vlp/pose", TOPICS["/vlp/pose"], store.hash_rihs01(TOPICS["/vlp/pose"])), on_pose)]
    if odom is not None:
        subscribers.append(session.declare_subscriber(key("/tf", TOPICS["/tf"], store.hash_rihs01(TOPICS["/tf"])), on_tf))
    for topic, typ in TOPICS.items():
        subscribers.append(session.declare_subscriber(key(topic, typ, store.hash_rihs01(typ)), counter(topic, typ)))
    pub = session.declare_publisher(key("/camera/image_raw", "sensor_msgs/msg/Image", store.hash_rihs01("sensor_msgs/msg/Image")))
    # Subscribed: a test that starts vlp's nodes after this file appears
    # loses no message to a peer slow to start (a loaded machine).
    if os.environ.get("VLP_PEER_READY"):
        open(os.environ["VLP_PEER_READY"], "w").close()
    tf_pub = session.declare_publisher(key("/tf", TOPICS["/tf"], store.hash_rihs01(TOPICS["/tf"])))
    odom_pub = session.declare_publisher(key("/odom", "nav_msgs/msg/Odometry", store.hash_rihs01("nav_msgs/msg/Odometry")))
    imu_pub = session.declare_publisher(key("/imu", "sensor_msgs/msg/Imu", store.hash_rihs01("sensor_msgs/msg/Imu")))
    T = store.types

    def stamp(t):
        t_ns = round(t * 1e9)
        return Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)

    def send_odometry(i):
        # The truth halfway to the next frame (the drive is straight and
        # its heading fixed between frames), then moved by the drift.
        dx, dy, dyaw, truth = odom
        a, b = truth[i], truth[min(i + 1, len(truth) - 1)]
        s = 0.5 if i + 1 < len(truth) else 0.0
        x, y = a["x"] + s * (b["x"] - a["x"]), a["y"] + s * (b["y"] - a["y"])
        yaw = a["yaw"] + s * (b["yaw"] - a["yaw"])
        c, n = math.cos(dyaw), math.sin(dyaw)
        ox, oy, oyaw = dx + c * x - n * y, dy + n * x + c * y, yaw + dyaw
        header = Header(stamp=stamp(start + (i + s) / fps), frame_id="odom")
        rotation = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(oyaw / 2), w=math.cos(oyaw / 2))
        if topics:
            zeros = np.zeros(36)
            msg = T["nav_msgs/msg/Odometry"](
                header=header, child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=T["geometry_msgs/msg/Pose"](
                        position=T["geometry_msgs/msg/Point"](x=ox, y=oy, z=0.0), orientation=rotation),
                    covariance=zeros),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](
                        linear=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                        angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)),
                    covariance=zeros))
            odom_pub.put(bytes(store.serialize_cdr(msg, "nav_msgs/msg/Odometry")))
            v = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
            imu = T["sensor_msgs/msg/Imu"](
                header=Header(stamp=header.stamp, frame_id="imu_link"), orientation=rotation,
                orientation_covariance=np.zeros(9), angular_velocity=v, angular_velocity_covariance=np.zeros(9),
                linear_acceleration=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=9.81),
                linear_acceleration_covariance=np.zeros(9))
            imu_pub.put(bytes(store.serialize_cdr(imu, "sensor_msgs/msg/Imu")))
            return
        tf = T["geometry_msgs/msg/TransformStamped"](
            header=header, child_frame_id="base_link",
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=ox, y=oy, z=a["z"]), rotation=rotation))
        tf_pub.put(bytes(store.serialize_cdr(T["tf2_msgs/msg/TFMessage"](transforms=[tf]), "tf2_msgs/msg/TFMessage")))

    def send_all():
        for i, pixels in enumerate(frames):
            if odom is not None:
                send_odometry(i)
            t_ns = round((start + i / fps) * 1e9)
            msg = Image(
                header=Header(stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id="camera_optical"),
                height=pixels.shape[0], width=pixels.shape[1], encoding="mono8", is_bigendian=0,
                step=pixels.shape[1], data=pixels.reshape(-1),
            )
            pub.put(bytes(store.serialize_cdr(msg, "sensor_msgs/msg/Image")))
            time.sleep(1.0 / fps)

    if listen_only is not None:
        # Until SECONDS have passed, or 3 s after the last pose.
        deadline = time.time() + listen_only
        while time.time() < deadline:
            time.sleep(0.2)
            with lock:
                if poses and time.time() - last[0] > 3.0:
                    break
        with lock:
            emit({"counts": counts})
        session.close()
        return

    deadline = time.time() + 60
    while time.time() < deadline:
        send_all()
        with lock:
            if poses:
                break
    # vlp is connected: the whole sequence once more, from a later start so
    # that the stamps keep increasing.
    start += len(frames) / fps + 10.0
    emit({"round": "full", "start": start})
    send_all()
    # The location request: vlp_msgs/srv/GetPose, an empty request (one
    # placeholder byte) with rmw_zenoh's attachment (sequence number,
    # timestamp, the client's gid as a length-prefixed array, as zenoh-ext
    # serialises them).
    attachment = struct.pack("<qq", 1, time.time_ns()) + bytes([16]) + bytes(range(16))
    replies = session.get(key("/vlp/get_pose", "vlp_msgs/srv/GetPose", get_pose), payload=bytes([0, 1, 0, 0, 0]), attachment=attachment, timeout=5.0)
    for reply in replies:
        if reply.ok is None:
            emit({"service_error": str(reply.err.payload.to_string())})
            continue
        r = store.deserialize_cdr(bytes(reply.ok.payload.to_bytes()), "vlp_msgs/msg/GetPoseResponse")
        pose = r.pose.pose.pose
        q = pose.orientation
        emit({"service": {
            "key": str(reply.ok.key_expr), "ok": bool(r.ok), "message": r.message,
            "t": r.pose.header.stamp.sec + r.pose.header.stamp.nanosec * 1e-9,
            "x": pose.position.x, "y": pose.position.y, "yaw": 2 * math.atan2(q.z, q.w),
        }})
    # ROS 2 parameters, as `ros2 param get /vlp_locator NAME` asks for them.
    names = ["image_topic", "map_frame", "max_bridge", "accel_sigma", "camera"]
    request = store.serialize_cdr(store.types["vlp_test/msg/Names"](names=names), "vlp_test/msg/Names")
    attachment = struct.pack("<qq", 2, time.time_ns()) + bytes([16]) + bytes(range(16))
    for reply in session.get(key("/vlp_locator/get_parameters", "rcl_interfaces/srv/GetParameters", get_parameters),
                             payload=bytes(request), attachment=attachment, timeout=5.0):
        if reply.ok is None:
            emit({"parameters_error": str(reply.err.payload.to_string())})
            continue
        values = store.deserialize_cdr(bytes(reply.ok.payload.to_bytes()), "vlp_test/msg/Values").values
        fields = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value"}
        emit({"parameters": {
            n: getattr(v, fields[v.type]) if v.type in fields else None for n, v in zip(names, values)}})
    # `ros2 param set /vlp_locator ...`, three at once: a settable one to a
    # good value (taken), a read-only one (refused) and a settable one out
    # of range (refused), each with its result.
    T = store.types

    def value(kind, double=0.0, text=""):
        return T["rcl_interfaces/msg/ParameterValue"](
            type=kind, bool_value=False, integer_value=0, double_value=double, string_value=text,
            byte_array_value=np.zeros(0, dtype=np.uint8), bool_array_value=np.zeros(0, dtype=np.bool_),
            integer_array_value=np.zeros(0, dtype=np.int64),
            double_array_value=np.zeros(0, dtype=np.float64), string_array_value=[])
    sets = [("hazard_radius", value(3, double=0.5)), ("map_frame", value(4, text="elsewhere")),
            ("max_bridge", value(3, double=-1.0))]
    request = store.serialize_cdr(
        T["vlp_test/msg/Set"](parameters=[T["rcl_interfaces/msg/Parameter"](name=n, value=v) for n, v in sets]),
        "vlp_test/msg/Set")
    attachment = struct.pack("<qq", 3, time.time_ns()) + bytes([16]) + bytes(range(16))
    for reply in session.get(key("/vlp_locator/set_parameters", "rcl_interfaces/srv/SetParameters", set_parameters),
                             payload=bytes(request), attachment=attachment, timeout=5.0):
        if reply.ok is not None:
            results = store.deserialize_cdr(bytes(reply.ok.payload.to_bytes()), "vlp_test/msg/SetResults").results
            emit({"set_parameters": [{"name": n, "successful": bool(r.successful), "reason": r.reason}
                                     for (n, _), r in zip(sets, results)]})
    # And `ros2 param get` again: the new value, the others as they were.
    names = ["hazard_radius", "map_frame", "max_bridge"]
    request = store.serialize_cdr(store.types["vlp_test/msg/Names"](names=names), "vlp_test/msg/Names")
    attachment = struct.pack("<qq", 4, time.time_ns()) + bytes([16]) + bytes(range(16))
    for reply in session.get(key("/vlp_locator/get_parameters", "rcl_interfaces/srv/GetParameters", get_parameters),
                             payload=bytes(request), attachment=attachment, timeout=5.0):
        if reply.ok is not None:
            values = store.deserialize_cdr(bytes(reply.ok.payload.to_bytes()), "vlp_test/msg/Values").values
            emit({"parameters_after": {
                n: getattr(v, fields[v.type]) if v.type in fields else None for n, v in zip(names, values)}})
    time.sleep(1)
    tokens = [str(r.ok.key_expr) for r in session.liveliness().get("@ros2_lv/0/**", timeout=3.0) if r.ok is not None]
    with lock:
        emit({"tokens": tokens, "counts": counts})
    session.close()


if __name__ == "__main__":
    main()
