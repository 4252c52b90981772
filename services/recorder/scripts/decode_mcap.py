#!/usr/bin/env python3
"""Decode every message of every channel of comanip MCAP files with an independent reader.

Uses Python's `mcap` and `mcap-ros2-support` from PyPI (not comanip's Rust code): each message is decoded with
the ros2msg schema stored in the file, so a wrong schema text, a CDR layout the schema does not describe or a
bad index fails here. Prints the message count per channel as JSON, one object per file.

    pip install mcap mcap-ros2-support
    python3 services/recorder/scripts/decode_mcap.py FILE.mcap [FILE.mcap ...] [--min-messages N]

Exit status 1 when a message fails to decode, a file is not in the ros2 profile, a channel's decoded count
differs from the file's statistics, the rosbag2 metadata is missing or a file has fewer than N messages.
"""
import argparse
import json
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def check(path, min_messages):
    problems = []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        if header.profile != "ros2":
            problems.append(f"profile is {header.profile!r}, not 'ros2'")
        summary = reader.get_summary()
        counts = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            if channel.message_encoding != "cdr" or schema is None or schema.encoding != "ros2msg":
                problems.append(f"{channel.topic}: encoding {channel.message_encoding}, schema {schema}")
            # Every comanip message starts with a std_msgs/Header except rosgraph_msgs/Clock (a Time) and
            # tf2_msgs/TFMessage (stamped transforms: the first one's stamp): read the stamp through the decoded
            # object, and check publish_time is that stamp.
            if schema.name == "rosgraph_msgs/msg/Clock":
                stamp = decoded.clock
            elif schema.name == "tf2_msgs/msg/TFMessage":
                stamp = decoded.transforms[0].header.stamp if decoded.transforms else None
            else:
                stamp = decoded.header.stamp
            stamp_ns = message.log_time if stamp is None else stamp.sec * 1_000_000_000 + stamp.nanosec
            if stamp_ns != message.publish_time:
                problems.append(f"{channel.topic}: publish_time {message.publish_time} != stamp {stamp_ns}")
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        total = sum(counts.values())
        if summary is None or summary.statistics is None:
            problems.append("no summary statistics")
        else:
            stats = summary.statistics
            if stats.message_count != total:
                problems.append(f"statistics say {stats.message_count} messages, decoded {total}")
            for cid, n in stats.channel_message_counts.items():
                topic = summary.channels[cid].topic
                if counts.get(topic, 0) != n:
                    problems.append(f"{topic}: statistics say {n}, decoded {counts.get(topic, 0)}")
        names = [m.name for m in reader.iter_metadata()]
        if "rosbag2" not in names:
            problems.append(f"no rosbag2 metadata record (metadata: {names})")
        if total < min_messages:
            problems.append(f"{total} messages, fewer than {min_messages}")
    return {"file": path, "messages": total, "channels": counts, "problems": problems}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+")
    parser.add_argument("--min-messages", type=int, default=1)
    args = parser.parse_args()
    failed = False
    for path in args.files:
        try:
            result = check(path, args.min_messages)
        except Exception as e:  # A decoder or reader error is a failed check, reported as such.
            result = {"file": path, "problems": [f"{type(e).__name__}: {e}"]}
        print(json.dumps(result, indent=2))
        failed |= bool(result["problems"])
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
