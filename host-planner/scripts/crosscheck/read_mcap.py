"""Reads a DreamToNav run.mcap with the independent readers (the `mcap` package and
`mcap-ros2-support`'s decoder) and checks it against plan.json.

    python3 read_mcap.py RUN.mcap PLAN.json

Prints one JSON object: messages per topic, the schema names, and the largest distance between
the /dreamtonav/plan Path (and the /dreamtonav/plan/points cloud) and plan.json's start and
waypoints (m); the scene photo's camera info `[width, height, fx, fy, cx, cy]` and, for a PNG, its
size. Exits 1 on any failure (a
schema that does not resolve, a message that does not decode, a missing topic).
"""
import json
import struct
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

EXPECTED = {
    "/dreamtonav/dream/compressed", "/dreamtonav/dream/camera_info", "/tf", "/dreamtonav/robot/measured",
    "/dreamtonav/trajectory", "/dreamtonav/plan", "/dreamtonav/detections",
    "/dreamtonav/trajectory/points", "/dreamtonav/plan/points",
}


def cloud_points(cloud):
    """The (x, y) of a PointCloud2 of little-endian float32 x, y, z fields."""
    offsets = {f.name: f.offset for f in cloud.fields if f.datatype == 7 and f.count == 1}
    assert set(offsets) >= {"x", "y", "z"} and not cloud.is_bigendian, cloud.fields
    data = bytes(cloud.data)
    step = cloud.point_step
    assert len(data) == step * cloud.width * cloud.height, (len(data), step, cloud.width)
    return [(struct.unpack_from("<f", data, i * step + offsets["x"])[0], struct.unpack_from("<f", data, i * step + offsets["y"])[0])
            for i in range(cloud.width * cloud.height)]


def main():
    mcap_path, plan_path = sys.argv[1], sys.argv[2]
    counts, schemas = {}, {}
    plan_msg = None
    plan_cloud = None
    first_image = None
    scene_camera = scene_size = None
    with open(mcap_path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            schemas[channel.topic] = schema.name
            if channel.message_encoding == "cdr":
                decoded = DecoderFactory().decoder_for("cdr", schema)(message.data)
                if channel.topic == "/dreamtonav/plan":
                    plan_msg = decoded
                if channel.topic == "/dreamtonav/plan/points":
                    plan_cloud = cloud_points(decoded)
                if channel.topic == "/dreamtonav/scene/camera_info":
                    scene_camera = [decoded.width, decoded.height, decoded.k[0], decoded.k[4], decoded.k[2], decoded.k[5]]
                if channel.topic == "/dreamtonav/scene/compressed" and bytes(decoded.data[:8]) == b"\x89PNG\r\n\x1a\n":
                    scene_size = list(struct.unpack(">II", bytes(decoded.data[16:24])))
                if channel.topic == "/dreamtonav/dream/compressed" and first_image is None:
                    first_image = (decoded.format, bytes(decoded.data[:3]))
            else:
                json.loads(message.data)
    missing = sorted(EXPECTED - set(counts))
    plan = json.load(open(plan_path))
    want = [(plan["start"]["x_m"], plan["start"]["y_m"])] + [(w["x_m"], w["y_m"]) for w in plan["waypoints"]]
    got = [(p.pose.position.x, p.pose.position.y) for p in plan_msg.poses] if plan_msg else []
    worst = max((abs(a[0] - b[0]) + abs(a[1] - b[1]) for a, b in zip(want, got)), default=float("inf"))
    cloud = plan_cloud or []
    cloud_worst = max((abs(a[0] - b[0]) + abs(a[1] - b[1]) for a, b in zip(want, cloud)), default=float("inf"))
    out = {
        "counts": counts, "schemas": schemas, "missing": missing, "plan_points": [len(want), len(got)],
        "plan_max_error_m": worst, "plan_cloud_points": len(cloud), "plan_cloud_max_error_m": cloud_worst, "first_image": [first_image[0], first_image[1].hex()] if first_image else None,
        "summary_channels": len(summary.channels) if summary else 0,
        "scene_camera": scene_camera, "scene_png_size": scene_size,
    }
    print(json.dumps(out))
    ok = not missing and len(want) == len(got) == len(cloud) and worst <= 0.001 and cloud_worst <= 0.001 and first_image and first_image[1] == b"\xff\xd8\xff"
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
