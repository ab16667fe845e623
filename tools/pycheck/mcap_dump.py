#!/usr/bin/env python3
"""Independent reader for the format checks: reads a gyrorig MCAP file with the python `mcap`
package and its official ROS 2 decoder (no gyrorig code) and prints what it holds as JSON
(the `/events` channel, JSON, with python's json).

Floats are printed as the integer of their IEEE-754 bits, so that the comparison with what Rust wrote is bit for bit.
Usage: mcap_dump.py FILE  (exit 1 with a message if the file cannot be read in full)
"""
import hashlib
import json
import struct
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def bits(x):
    return struct.unpack("<Q", struct.pack("<d", float(x)))[0]


def main(path):
    out = {"channels": {}, "messages": [], "metadata": {}, "attachments": {}}
    out["events"] = []
    factory = DecoderFactory()
    decoders = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.message_encoding == "json":
                # The /events channel: foxglove.Log JSON, read with nothing but json.
                event = json.loads(message.data)
                out["events"].append(
                    {"topic": channel.topic, "schema": schema.name, "schema_encoding": schema.encoding,
                     "log_time": message.log_time, "event": event}
                )
                continue
            if channel.id not in decoders:
                decoders[channel.id] = factory.decoder_for(channel.message_encoding, schema)
            decoded = decoders[channel.id](message.data)
            fields = [name for name in decoded.__slots__]
            out["channels"].setdefault(
                channel.topic,
                {
                    "schema": schema.name,
                    "schema_encoding": schema.encoding,
                    "message_encoding": channel.message_encoding,
                    "fields": fields,
                    "metadata": dict(channel.metadata),
                },
            )
            values = [bits(getattr(decoded, n)) for n in fields[2:]]
            out["messages"].append(
                [
                    channel.topic,
                    message.log_time,
                    message.publish_time,
                    decoded.seq,
                    bits(decoded.device_time_s),
                    values,
                ]
            )
        for m in reader.iter_metadata():
            out["metadata"][m.name] = dict(m.metadata)
        for a in reader.iter_attachments():
            out["attachments"][a.name] = {
                "media_type": a.media_type,
                "sha256": hashlib.sha256(a.data).hexdigest(),
                "log_time": a.log_time,
            }
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    try:
        main(sys.argv[1])
    except Exception as e:  # one line, non-zero exit: the Rust test shows it
        print(f"mcap_dump: {sys.argv[1]}: {type(e).__name__}: {e}", file=sys.stderr)
        sys.exit(1)
