#!/usr/bin/env python3
"""Baseline for the datasets read benchmark: read every frame of /rig/samples into one list per
field with the python `mcap` reader and its official ROS 2 decoder; print the wall time [s]."""
import sys
import time

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def main(path):
    start = time.perf_counter()
    columns = None
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, _channel, message, decoded in reader.iter_decoded_messages(topics=["/rig/samples"]):
            if columns is None:
                names = list(decoded.__slots__)
                columns = {n: [] for n in names}
                columns["log_time"] = []
            columns["log_time"].append(message.log_time)
            for n in names:
                columns[n].append(getattr(decoded, n))
    print(time.perf_counter() - start)


if __name__ == "__main__":
    main(sys.argv[1])
