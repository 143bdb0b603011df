#!/usr/bin/env python3
"""A third-party ROS 2 bag writer for vlp's tests: the pure-Python `rosbags`
package writes PNG frames as sensor_msgs/msg/Image (mono8) messages to a
rosbag2 folder in MCAP storage, stamped start + i / fps.

    write_bag.py OUT_DIR TOPIC START FPS FRAME.png...
"""

import sys

import numpy as np
from PIL import Image as Pil
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore


def main():
    out, topic, start, fps, frames = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4]), sys.argv[5:]
    store = get_typestore(Stores.ROS2_JAZZY)
    Image = store.types["sensor_msgs/msg/Image"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(topic, Image.__msgtype__, typestore=store)
        for i, path in enumerate(frames):
            pixels = np.asarray(Pil.open(path).convert("L"), dtype=np.uint8)
            t_ns = round((start + i / fps) * 1e9)
            msg = Image(
                header=Header(stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id="camera_optical"),
                height=pixels.shape[0],
                width=pixels.shape[1],
                encoding="mono8",
                is_bigendian=0,
                step=pixels.shape[1],
                data=pixels.reshape(-1),
            )
            writer.write(conn, t_ns, store.serialize_cdr(msg, Image.__msgtype__))


if __name__ == "__main__":
    main()
