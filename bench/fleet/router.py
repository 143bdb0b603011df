#!/usr/bin/env python3
"""A Zenoh router (Python `eclipse-zenoh` in router mode: the same Rust
runtime as `zenohd`), listening on ENDPOINT, multicast scouting and gossip
off, for SECONDS.

    router.py ENDPOINT SECONDS
"""

import sys
import time

import zenoh


def main():
    endpoint, seconds = sys.argv[1], float(sys.argv[2])
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", f'["{endpoint}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    session = zenoh.open(conf)
    time.sleep(seconds)
    session.close()


if __name__ == "__main__":
    main()
