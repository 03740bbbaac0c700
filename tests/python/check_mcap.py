#!/usr/bin/env python3
"""Reads a bodyscan MCAP file with the public Python readers (`mcap` + `mcap-protobuf-support`) and checks
that every channel decodes, that labels and points agree, and that camera labels agree with their
instance images.

Set-up once:  python3 -m pip install mcap mcap-protobuf-support numpy
Run:          python3 tests/python/check_mcap.py FILE.mcap
Exit status 0 when every check holds; otherwise it prints what failed.
"""
import json
import sys
from collections import Counter

import numpy as np

from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

EXPECTED_FIELDS = {  # name: (offset, Foxglove NumericType)
    "x": (0, 7), "y": (4, 7), "z": (8, 7), "intensity": (12, 7),
    "time": (16, 7), "instance": (20, 5), "ring": (24, 3), "part": (26, 3),
}


# A pan scanner's clouds (seed 002's device): 36-byte records, see export/src/pan.rs.
PAN_FIELDS = {
    "x": (0, 7), "y": (4, 7), "z": (8, 7), "intensity": (12, 7), "pan": (16, 7), "time": (20, 7),
    "instance": (24, 5), "step": (28, 3), "part": (30, 3), "mirror": (32, 1),
}
PAN_DTYPE = np.dtype({
    "names": list(PAN_FIELDS),
    "formats": ["<f4"] * 6 + ["<u4", "<u2", "<u2", "u1"],
    "offsets": [o for o, _ in PAN_FIELDS.values()],
    "itemsize": 36,
})


class JsonDecoderFactory(McapDecoderFactory):
    """Decodes `json` channels (the label channels)."""

    def decoder_for(self, message_encoding, schema):
        if message_encoding == "json":
            return lambda data: json.loads(data)
        return None


POINT_DTYPE = np.dtype([
    ("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"), ("time", "<f4"),
    ("instance", "<u4"), ("ring", "<u2"), ("part", "<u2"),
])


def check_pan_cloud(topic, decoded, pan_points):
    """A pan scanner's scan (organised, NaN for no return) or swing (returns only) cloud."""
    fields = {fl.name: (fl.offset, fl.type) for fl in decoded.fields}
    if fields != PAN_FIELDS or decoded.point_stride != 36 or len(decoded.data) % 36:
        fail(f"{topic}: pan cloud layout {fields}, stride {decoded.point_stride}")
    sensor, kind = topic.split("/")[2], topic.split("/")[3]
    if decoded.frame_id != sensor:
        fail(f"{topic}: frame_id {decoded.frame_id}")
    points = np.frombuffer(decoded.data, dtype=PAN_DTYPE)
    miss = np.isnan(points["x"])
    if (points["instance"][miss] != 0).any():
        fail(f"{topic}: a miss carries an instance")
    if kind == "swing":
        if miss.any():
            fail(f"{topic}: a swing cloud holds returns only")
        return
    if (np.diff(points["step"].astype(int)) != 1).any() or (np.diff(points["time"]) <= 0).any():
        fail(f"{topic}: steps are not in order, one point each, with rising times")
    on = ~miss & (points["instance"] != 0)
    per = Counter(zip(points["instance"][on].tolist(), points["mirror"][on].tolist()))
    pan_points.setdefault(sensor, []).append(per)


def fail(msg):
    print(f"FAIL: {msg}")
    sys.exit(1)


IMAGE_DTYPES = {"rgb8": (np.uint8, 3), "32FC1": (np.dtype("<f4"), 1), "16UC1": (np.dtype("<u2"), 1)}


def check_image(topic, decoded, log_time, images):
    """A camera image: its size, step and encoding agree; instance and part images are kept."""
    dtype, channels = IMAGE_DTYPES.get(decoded.encoding, (None, 0))
    if dtype is None:
        fail(f"{topic}: encoding {decoded.encoding}")
    itemsize = np.dtype(dtype).itemsize
    if decoded.step != decoded.width * channels * itemsize or len(decoded.data) != decoded.step * decoded.height:
        fail(f"{topic}: {decoded.width} x {decoded.height}, step {decoded.step}, {len(decoded.data)} bytes")
    _, _, camera, stream = topic.split("/")
    if stream in ("instance", "part"):
        images[(camera, stream, log_time)] = np.frombuffer(decoded.data, dtype=dtype).reshape(
            decoded.height, decoded.width)


def check_camera_labels(camera_labels, images):
    """Each person's box and pixel count equal what the instance image of the same frame shows."""
    for (camera, t), v in camera_labels.items():
        instance = images.get((camera, "instance", t))
        if instance is None:
            continue
        for p in v["people"]:
            rows, cols = np.nonzero(instance == p["id"])
            if len(rows) != p["visible_pixels"]:
                fail(f"{camera} at {t}: person {p['id']} has {len(rows)} pixels, labelled {p['visible_pixels']}")
            if len(rows):
                box = [cols.min(), rows.min(), cols.max() - cols.min() + 1, rows.max() - rows.min() + 1]
                if [float(b) for b in box] != p["bbox_xywh"]:
                    fail(f"{camera} at {t}: person {p['id']} box {box} vs label {p['bbox_xywh']}")
            if len(p["keypoints"]) != 17 or any(k[2] not in (0, 1, 2) for k in p["keypoints"]):
                fail(f"{camera} at {t}: person {p['id']} keypoints {p['keypoints']}")


def main(path):
    counts = Counter()
    people_points = {}  # (sensor, sweep) -> Counter(instance -> points)
    labels = {}
    pan_points = {}  # sensor -> [per-scan Counter((instance, mirror) -> points)]
    pan_labels = {}  # sensor -> [scan-line labels]
    images = {}  # (camera, stream, log time) -> numpy image
    camera_labels = {}  # (camera, log time) -> labels
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory(), JsonDecoderFactory()])
        summary = reader.get_summary()
        if summary is None:
            fail("no summary section (file not finished?)")
        sweep_of_sensor = Counter()
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            if schema.name == "foxglove.PointCloud" and {fl.name for fl in decoded.fields} == set(PAN_FIELDS):
                check_pan_cloud(channel.topic, decoded, pan_points)
            elif schema.name == "bodyscan.ScanLineLabels":
                pan_labels.setdefault(decoded["sensor"], []).append(decoded)
            elif schema.name == "foxglove.PointCloud":
                fields = {fl.name: (fl.offset, fl.type) for fl in decoded.fields}
                if fields != EXPECTED_FIELDS:
                    fail(f"{channel.topic}: fields {fields}")
                if decoded.point_stride != 28 or len(decoded.data) % 28:
                    fail(f"{channel.topic}: stride {decoded.point_stride}, {len(decoded.data)} bytes")
                sensor = channel.topic.split("/")[2]
                if decoded.frame_id != sensor:
                    fail(f"{channel.topic}: frame_id {decoded.frame_id}")
                points = np.frombuffer(decoded.data, dtype=POINT_DTYPE)
                miss = np.isnan(points["x"])
                if (points["instance"][miss] != 0).any() or (points["part"][miss] != 0).any():
                    fail(f"{channel.topic}: a miss carries an instance or a part")
                on_people = ~miss & (points["instance"] != 0)
                parts = points["part"][on_people]
                if ((parts < 1) | (parts > 21)).any():
                    fail(f"{channel.topic}: a person point without a body part")
                ids, n = np.unique(points["instance"][on_people], return_counts=True)
                per = Counter(dict(zip(ids.tolist(), n.tolist())))
                k = sweep_of_sensor[sensor]
                sweep_of_sensor[sensor] += 1
                people_points[(sensor, k)] = per
            elif channel.topic == "/labels/people":
                if schema.encoding != "jsonschema" or channel.message_encoding != "json":
                    fail("labels channel is not JSON with a JSON schema")
                required = json.loads(schema.data)["required"]
                v = decoded
                missing = [r for r in required if r not in v]
                if missing:
                    fail(f"labels lack {missing}")
                labels[(v["sensor"], v["sweep"])] = {p["id"]: p for p in v["people"]}
            elif schema.name == "foxglove.RawImage":
                check_image(channel.topic, decoded, message.log_time, images)
            elif schema.name == "foxglove.CameraCalibration":
                if (decoded.distortion_model != "plumb_bob" or len(decoded.D) != 5 or len(decoded.K) != 9
                        or len(decoded.P) != 12 or not decoded.frame_id.endswith("_optical")):
                    fail(f"{channel.topic}: calibration {decoded}")
            elif schema.name == "bodyscan.CameraLabels":
                camera_labels[(decoded["camera"], message.log_time)] = decoded
            elif schema.name in ("foxglove.FrameTransforms", "foxglove.SceneUpdate", "foxglove.ImageAnnotations"):
                pass  # decoding without an exception is the check
    if not counts:
        fail("no messages")
    for key, per in people_points.items():
        lab = labels.get(key)
        if lab is None:
            fail(f"no labels for sensor {key[0]} sweep {key[1]}")
        for pid, person in lab.items():
            if person["num_points"] != per.get(pid, 0):
                fail(f"{key}: person {pid} labelled {person['num_points']} points, cloud has {per.get(pid, 0)}")
        extra = set(per) - set(lab)
        if extra:
            fail(f"{key}: points on unlabelled instances {extra}")
    for sensor, scans in pan_points.items():
        lines = pan_labels.get(sensor, [])
        if len(lines) != len(scans):
            fail(f"{sensor}: {len(scans)} scans but {len(lines)} scan-line labels")
        for per, line in zip(scans, lines):
            for person in line["people"]:
                by_mirror = [per.get((person["id"], m), 0) for m in range(len(line["mirrors"]) + 1)]
                if by_mirror != person["points_by_mirror"] or sum(by_mirror) != person["num_points"]:
                    fail(f"{sensor} scan {line['scan']}: person {person['id']} labelled "
                         f"{person['points_by_mirror']}, cloud has {by_mirror}")
            labelled = {p["id"] for p in line["people"]}
            if {i for i, _ in per} - labelled:
                fail(f"{sensor} scan {line['scan']}: points on unlabelled people")
        print(f"ok: {sensor}: {len(scans)} pan scans, scan-line labels agree with points by mirror")
    check_camera_labels(camera_labels, images)
    print(f"ok: {path}: " + ", ".join(f"{t} {n}" for t, n in sorted(counts.items())))
    print(f"ok: {len(people_points)} clouds decoded, labels agree with points for every person and sweep")
    if camera_labels:
        print(f"ok: {len(camera_labels)} camera frames: boxes and pixel counts agree with the instance images")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
