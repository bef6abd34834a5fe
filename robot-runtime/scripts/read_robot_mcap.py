"""Reads a `dtn-robot record` MCAP file with the independent readers (the `mcap` package and
`mcap-ros2-support`'s CDR decoder) and checks it.

    python3 read_robot_mcap.py FILE.mcap [--plan PLAN.json] [--stream]

Default: the indexed reader (needs the footer and summary a cleanly finished file has; without
them it prints `has_summary: false` and the reader's error, and exits 1). `--stream`: the
streaming reader, record by record from the start, as for a file whose recorder was killed
(no summary, no footer, perhaps a cut-off last record: reading stops there and says so).

Prints one JSON object: messages per topic, schema names, whether the file has a summary (and
whether its statistics agree with the messages read), whether the tail was cut off, how far
/odom moved (m), and, with --plan, the largest distance between the last /dreamtonav/plan Path
and plan.json's start and waypoints (m). Exits 1 when a schema does not resolve, a message does
not decode, a required topic is missing, or the Path differs from plan.json by more than 1 mm.
"""
import argparse
import json
import math
import sys

from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory

REQUIRED = {"/dreamtonav/plan", "/cmd_vel", "/odom", "/tf", "/dreamtonav/driver_status", "/dreamtonav/follower_status"}


def stream_messages(f):
    """(schema, channel, message) from a stream of records; stops at a cut-off tail."""
    schemas, channels = {}, {}
    truncated = None
    try:
        for record in StreamReader(f).records:
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                ch = channels[record.channel_id]
                yield schemas[ch.schema_id], ch, record
    except Exception as e:  # the reader's EndOfFile / struct errors on a record cut short
        truncated = f"{type(e).__name__}: {e}"
    stream_messages.truncated = truncated


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mcap")
    ap.add_argument("--plan")
    ap.add_argument("--stream", action="store_true")
    a = ap.parse_args()
    decoders, counts, schemas, errors = {}, {}, {}, []
    plan_msg, odom = None, []
    summary = None
    with open(a.mcap, "rb") as f:
        if a.stream:
            it = stream_messages(f)
        else:
            reader = make_reader(f)
            try:
                summary = reader.get_summary()
            except Exception as e:  # no footer: a recorder that was killed
                print(json.dumps({"has_summary": False, "indexed_reader_error": f"{type(e).__name__}: {e}"}))
                sys.exit(1)
            it = reader.iter_messages()
        for schema, channel, message in it:
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            schemas[channel.topic] = schema.name
            try:
                if schema.id not in decoders:
                    decoders[schema.id] = DecoderFactory().decoder_for(channel.message_encoding, schema)
                msg = decoders[schema.id](message.data)
            except Exception as e:
                errors.append(f"{channel.topic}: {type(e).__name__}: {e}")
                continue
            if channel.topic == "/dreamtonav/plan":
                plan_msg = msg
            elif channel.topic == "/odom":
                odom.append((msg.pose.pose.position.x, msg.pose.pose.position.y, msg.header.frame_id, msg.child_frame_id))
    out = {
        "counts": counts, "schemas": schemas, "decode_errors": errors[:5], "missing": sorted(REQUIRED - set(counts)),
        "has_summary": summary is not None, "truncated_tail": getattr(stream_messages, "truncated", None) if a.stream else None,
    }
    ok = not errors and not out["missing"]
    if summary is not None:
        stats = summary.statistics
        out["summary_messages"] = stats.message_count if stats else None
        out["summary_channels"] = sorted(c.topic for c in summary.channels.values())
        ok = ok and stats is not None and stats.message_count == sum(counts.values())
    if odom:
        out["odom_frames"] = [odom[0][2], odom[0][3]]
        out["odom_travel_m"] = max(math.hypot(x - odom[0][0], y - odom[0][1]) for x, y, _, _ in odom)
    if a.plan:
        plan = json.load(open(a.plan))
        want = [(plan["start"]["x_m"], plan["start"]["y_m"])] + [(w["x_m"], w["y_m"]) for w in plan["waypoints"]]
        got = [(p.pose.position.x, p.pose.position.y) for p in plan_msg.poses] if plan_msg else []
        worst = max((math.hypot(w[0] - g[0], w[1] - g[1]) for w, g in zip(want, got)), default=float("inf"))
        out["plan_points"] = [len(want), len(got)]
        out["plan_frame"] = plan_msg.header.frame_id if plan_msg else None
        out["plan_max_error_m"] = worst
        ok = ok and len(want) == len(got) and worst <= 0.001
    print(json.dumps(out))
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
