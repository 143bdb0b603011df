#!/usr/bin/env python3
"""A ROS 2 DDS peer nobody here wrote: Eclipse Cyclone DDS (the DDS under
rmw_cyclonedds_cpp) from its Python binding, on loopback only (multicast
off, 127.0.0.1 its one peer). It speaks ROS 2's DDS conventions: topics
rt/<name>, types pkg::msg::dds_::Type_, services on rq/<name>Request and
rr/<name>Reply with rmw_cyclonedds' request header (client guid, sequence
number) before the payload.

It publishes PNG frames as sensor_msgs/msg/Image on /camera/image_raw
stamped START + i / FPS, and prints each /vlp/pose it receives as a JSON
line (t, x, y, z, yaw, covariance diagonal), decoded by Cyclone from the
types below. It sends the frames in rounds until it has seen a pose (vlp
may be discovered after the first frames), then once more in full, asks
/vlp/get_pose for the current pose, and prints the topics and types the
DDS discovery shows for vlp's participant.

    dds_peer.py START FPS FRAME.png...
    dds_peer.py --listen-only SECONDS

With --listen-only it publishes nothing: it prints the poses it receives,
and at the end how many /vlp/pose and /camera/camera_info messages came,
for SECONDS or until 3 s after the last pose.
"""

import json
import math
import os
import sys
import time
from dataclasses import dataclass

os.environ["CYCLONEDDS_URI"] = (
    "<CycloneDDS><Domain id='any'><General><Interfaces><NetworkInterface name='lo'/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex>"
    "<Peers><Peer Address='127.0.0.1'/></Peers></Discovery></Domain></CycloneDDS>"
)

import cyclonedds.idl.types as t  # noqa: E402
from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication, BuiltinTopicDcpsSubscription  # noqa: E402,E501
from cyclonedds.core import Qos, Policy  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.internal import InvalidSample  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402
from PIL import Image as Pil  # noqa: E402


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: t.int32
    nanosec: t.uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class Image(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    header: Header
    height: t.uint32
    width: t.uint32
    encoding: str
    is_bigendian: t.uint8
    step: t.uint32
    data: t.sequence[t.uint8]


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float
    y: float
    z: float


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float
    y: float
    z: float
    w: float


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point
    orientation: Quaternion


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose
    covariance: t.array[float, 36]


@dataclass
class PoseWithCovarianceStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovarianceStamped_"):
    header: Header
    pose: PoseWithCovariance


@dataclass
class RegionOfInterest(IdlStruct, typename="sensor_msgs::msg::dds_::RegionOfInterest_"):
    x_offset: t.uint32
    y_offset: t.uint32
    height: t.uint32
    width: t.uint32
    do_rectify: bool


@dataclass
class CameraInfo(IdlStruct, typename="sensor_msgs::msg::dds_::CameraInfo_"):
    header: Header
    height: t.uint32
    width: t.uint32
    distortion_model: str
    d: t.sequence[float]
    k: t.array[float, 9]
    r: t.array[float, 9]
    p: t.array[float, 12]
    binning_x: t.uint32
    binning_y: t.uint32
    roi: RegionOfInterest


@dataclass
class GetPoseRequest(IdlStruct, typename="vlp_msgs::srv::dds_::GetPose_Request_"):
    # rmw_cyclonedds' header, then the request's one placeholder octet.
    client_guid: t.uint64
    sequence: t.int64
    structure_needs_at_least_one_member: t.uint8


@dataclass
class GetPoseResponse(IdlStruct, typename="vlp_msgs::srv::dds_::GetPose_Response_"):
    client_guid: t.uint64
    sequence: t.int64
    ok: bool
    pose: PoseWithCovarianceStamped
    message: str


def valid(samples):
    """The samples with data: a writer that leaves (a node's end) is told
    to readers as a sample without any."""
    return [m for m in samples if not isinstance(m, InvalidSample)]


def emit(obj):
    print(json.dumps(obj), flush=True)


def seconds(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


def pose_line(m):
    q = m.pose.pose.orientation
    return {
        "t": seconds(m.header.stamp),
        "frame": m.header.frame_id,
        "x": m.pose.pose.position.x,
        "y": m.pose.pose.position.y,
        "z": m.pose.pose.position.z,
        "yaw": 2 * math.atan2(q.z, q.w),
        "variances": [float(m.pose.covariance[7 * i]) for i in range(6)],
    }


def listen_only(seconds_):
    dp = DomainParticipant(0)
    reliable = Qos(Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)), Policy.History.KeepLast(64))
    poses = DataReader(dp, Topic(dp, "rt/vlp/pose", PoseWithCovarianceStamped), reliable)
    infos = DataReader(dp, Topic(dp, "rt/camera/camera_info", CameraInfo), reliable)
    if os.environ.get("VLP_PEER_READY"):
        open(os.environ["VLP_PEER_READY"], "w").close()
    counts = {"/vlp/pose": 0, "/camera/camera_info": 0}
    deadline, last = time.time() + seconds_, None
    try:
        while time.time() < deadline and (last is None or time.time() - last < 3.0):
            for m in valid(poses.take(64)):
                counts["/vlp/pose"] += 1
                last = time.time()
                emit(pose_line(m))
            for m in valid(infos.take(64)):
                if m.width > 0 and m.k[0] > 0:
                    counts["/camera/camera_info"] += 1
            time.sleep(0.05)
    except Exception as e:
        emit({"error": repr(e)})
        raise
    finally:
        emit({"counts": counts})


def main():
    if sys.argv[1] == "--listen-only":
        listen_only(float(sys.argv[2]))
        return
    start, fps, files = float(sys.argv[1]), float(sys.argv[2]), sys.argv[3:]
    frames = [Pil.open(p).convert("L") for p in files]
    frames = [(f.size, f.tobytes()) for f in frames]
    dp = DomainParticipant(0)
    reliable = Qos(Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)), Policy.History.KeepLast(10))
    images = DataWriter(dp, Topic(dp, "rt/camera/image_raw", Image), reliable)
    poses = DataReader(dp, Topic(dp, "rt/vlp/pose", PoseWithCovarianceStamped), reliable)
    requests = DataWriter(dp, Topic(dp, "rq/vlp/get_poseRequest", GetPoseRequest), reliable)
    replies = DataReader(dp, Topic(dp, "rr/vlp/get_poseReply", GetPoseResponse), reliable)
    got = []

    def take_poses():
        for m in valid(poses.take(64)):
            line = pose_line(m)
            got.append(line)
            emit(line)

    def send_all(start):
        for i, ((width, height), pixels) in enumerate(frames):
            t_ns = round((start + i / fps) * 1e9)
            images.write(Image(
                header=Header(stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id="camera_optical"),
                height=height, width=width, encoding="mono8", is_bigendian=0, step=width, data=pixels))
            time.sleep(1.0 / fps)
            take_poses()

    deadline = time.time() + 60
    while time.time() < deadline and not got:
        send_all(start)
    start += len(frames) / fps + 10.0
    emit({"round": "full", "start": start})
    send_all(start)

    # The location request, as an rmw_cyclonedds client sends it, while
    # the last frame's pose is current.
    guid = 0x1234_5678_9ABC_DEF0
    answered = False
    for attempt in range(1, 6):
        requests.write(GetPoseRequest(client_guid=guid, sequence=attempt, structure_needs_at_least_one_member=0))
        end = time.time() + 2
        while time.time() < end and not answered:
            for r in valid(replies.take(8)):
                if r.sequence != attempt:
                    continue
                pose = r.pose.pose.pose
                q = pose.orientation
                emit({"service": {
                    "ok": bool(r.ok), "message": r.message, "sequence": r.sequence,
                    "guid_echoed": r.client_guid == guid, "t": seconds(r.pose.header.stamp),
                    "x": pose.position.x, "y": pose.position.y, "yaw": 2 * math.atan2(q.z, q.w),
                }})
                answered = True
            time.sleep(0.05)
        if answered:
            break
    end = time.time() + 3
    while time.time() < end:
        take_poses()
        time.sleep(0.1)

    # What the DDS discovery shows of the other participant's endpoints.
    endpoints = []
    for kind, builtin in (("publication", BuiltinTopicDcpsPublication), ("subscription", BuiltinTopicDcpsSubscription)):
        for e in BuiltinDataReader(dp, builtin).take(256):
            endpoints.append({"kind": kind, "topic": e.topic_name, "type": e.type_name})
    emit({"endpoints": endpoints})


if __name__ == "__main__":
    main()
