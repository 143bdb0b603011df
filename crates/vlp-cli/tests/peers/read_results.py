#!/usr/bin/env python3
"""Decodes every message of an MCAP file with the third-party
`mcap-ros2-support` decoder and prints, as JSON: the message count per
topic, and each /vlp/pose message's time, position, yaw and covariance.

    read_results.py FILE.mcap
"""

import json
import math
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def main():
    counts, poses, markers = {}, [], 0
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, ros in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/vlp/pose":
                q = ros.pose.pose.orientation
                poses.append(
                    {
                        "t": ros.header.stamp.sec + ros.header.stamp.nanosec * 1e-9,
                        "frame": ros.header.frame_id,
                        "x": ros.pose.pose.position.x,
                        "y": ros.pose.pose.position.y,
                        "z": ros.pose.pose.position.z,
                        "yaw": 2 * math.atan2(q.z, q.w),
                        "covariance": list(ros.pose.covariance),
                    }
                )
            elif channel.topic == "/vlp/markers":
                markers += len(ros.markers)
            elif channel.topic == "/tf":
                assert ros.transforms[0].child_frame_id, "a transform without a child frame"
            elif channel.topic == "/vlp/path":
                assert all(p.header.frame_id for p in ros.poses), "a path pose without a frame"
    print(json.dumps({"counts": counts, "poses": poses, "markers": markers}))


if __name__ == "__main__":
    main()
