#!/usr/bin/env python3
"""Baseline for the datasets read benchmark: read every frame of /rig/samples into one list per
field with `rosbags` (its MCAP storage reader and its CDR deserializer, the message type
registered from the file's own schema); print the wall time [s]. Usage: FILE.mcap"""
import sys
import time
from pathlib import Path

from rosbags.highlevel import AnyReader


def main(path):
    start = time.perf_counter()
    columns = None
    with AnyReader([Path(path)]) as reader:
        conns = [c for c in reader.connections if c.topic == "/rig/samples"]
        for conn, timestamp, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if columns is None:
                names = [n for n in msg.__dataclass_fields__ if n != "__msgtype__"]
                columns = {n: [] for n in names}
                columns["log_time"] = []
            columns["log_time"].append(timestamp)
            for n in names:
                columns[n].append(getattr(msg, n))
    print(time.perf_counter() - start)
    return columns


if __name__ == "__main__":
    main(sys.argv[1])
