#!/usr/bin/env python3
"""Tests for the Python dataset loader (python/bodyscan_dataset) on synthetic datasets written here by the
format contract (manifest, sidecars, zstd MCAP shards, hand-encoded Foxglove protobuf), so they need
neither the Rust binary nor the protobuf package.

Set-up once:  python3 -m pip install mcap numpy
Run:          python3 tests/python/test_dataset_loader.py      (pytest collects the same tests)
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
import pickle
import shutil
import struct
import sys
import tempfile
import traceback
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer

# The loader from this checkout, installed or not.
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "python"))

from bodyscan_dataset import SAMPLE_PERIOD_NS, DatasetError, open_dataset  # noqa: E402
from bodyscan_dataset.__main__ import main as check_main  # noqa: E402
from bodyscan_dataset.protobuf import decode_point_cloud, decode_raw_image  # noqa: E402

# --- a tiny proto3 encoder: like prost and protobuf, it leaves out fields at their default value ---------


def varint(n: int) -> bytes:
    n &= (1 << 64) - 1  # negative int64 is ten bytes of two's complement
    out = bytearray()
    while True:
        byte = n & 0x7F
        n >>= 7
        if n:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def f_varint(number: int, value: int) -> bytes:
    return varint(number << 3) + varint(value) if value else b""


def f_fixed32(number: int, value: int) -> bytes:
    return varint(number << 3 | 5) + struct.pack("<I", value) if value else b""


def f_double(number: int, value: float) -> bytes:
    return varint(number << 3 | 1) + struct.pack("<d", value) if value else b""


def f_bytes(number: int, value: bytes) -> bytes:
    return varint(number << 3 | 2) + varint(len(value)) + value if value else b""


def f_message(number: int, value: bytes) -> bytes:
    return varint(number << 3 | 2) + varint(len(value)) + value  # a set sub-message is written even if empty


def timestamp(ns: int) -> bytes:
    seconds, nanos = divmod(ns, 1_000_000_000)
    return f_varint(1, seconds) + f_varint(2, nanos)


# foxglove.Pose: 1 position (Vector3 x, y, z doubles), 2 orientation (Quaternion x, y, z, w doubles).
IDENTITY_POSE = f_message(1, b"") + f_message(2, f_double(4, 1.0))


def encode_point_cloud(log_time_ns: int, frame_id: str, fields, stride: int, data: bytes) -> bytes:
    """foxglove.PointCloud; `fields` is [(name, offset, NumericType)]."""
    packed = b"".join(f_message(5, f_bytes(1, n.encode()) + f_fixed32(2, o) + f_varint(3, t)) for n, o, t in fields)
    return (f_message(1, timestamp(log_time_ns)) + f_bytes(2, frame_id.encode()) + f_message(3, IDENTITY_POSE)
            + f_fixed32(4, stride) + packed + f_bytes(6, data))


def encode_raw_image(log_time_ns: int, frame_id: str, image: np.ndarray) -> bytes:
    """foxglove.RawImage of a float32 image, frame_id (field 7) second as the Rust writer orders it."""
    height, width = image.shape
    return (f_message(1, timestamp(log_time_ns)) + f_bytes(7, frame_id.encode()) + f_fixed32(2, width)
            + f_fixed32(3, height) + f_bytes(4, b"32FC1") + f_fixed32(5, width * 4)
            + f_bytes(6, image.astype("<f4").tobytes()))


# --- a synthetic dataset by the format contract -----------------------------------------------------------

POINT_FIELDS = [("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("intensity", 12, 7), ("time", 16, 7),
                ("instance", 20, 5), ("ring", 24, 3), ("part", 26, 3)]
POINT_DTYPE = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"), ("time", "<f4"),
                        ("instance", "<u4"), ("ring", "<u2"), ("part", "<u2")])
SPLIT_IDENTITIES = {"train": [0, 1, 2, 3, 4, 5], "val": [6, 7], "test": [8, 9]}
SPLIT_OF = {i: name for name, ids in SPLIT_IDENTITIES.items() for i in ids}
TOPICS = {"points": "/sample/points", "labels": "/sample/labels", "depth_image": "/sample/depth_image"}
DEPTH_SHAPE = (15, 30)
POSTURES = ["standing", "walking", "sitting"]


def make_samples(count: int, seed: int = 5):
    """`count` samples as (labels, points, depth image); identities cycle so the splits interleave."""
    rng = np.random.default_rng(seed)
    samples = []
    for i in range(count):
        identity = (i * 7) % 10
        # Sample 3 has no points at all: an empty cloud leaves the data field out of the wire bytes.
        n_person, n_background, n_occluder = (0, 0, 0) if i == 3 else rng.integers([0, 0, 0], [40, 30, 10])
        instance = np.array([1] * n_person + [0] * n_background + [2] * n_occluder, dtype="<u4")
        rng.shuffle(instance)
        points = np.zeros(len(instance), POINT_DTYPE)
        for name in ("x", "y", "z"):
            points[name] = rng.normal(0, 3, len(points))
        points["intensity"] = rng.uniform(0, 1, len(points))
        points["time"] = np.sort(rng.uniform(0, 0.1, len(points)))
        points["instance"] = instance
        points["ring"] = rng.integers(0, 16, len(points))
        points["part"] = np.where(instance > 0, rng.integers(1, 22, len(points)), 0)
        position = [float(v) for v in rng.uniform([1, -2, 0], [6, 2, 0.1])]
        walking = POSTURES[i % 3] == "walking"
        labels = {
            "sample": i, "split": SPLIT_OF[identity], "identity": identity,
            "sex": "female" if identity % 2 else "male", "age_years": 20 + identity,
            "stature_m": 1.5 + 0.03 * identity, "mass_kg": 55.0 + identity, "body_source": "makehuman",
            "population": "synthetic", "body_angle_rad": float(rng.uniform(-math.pi, math.pi)),
            "yaw_rad": float(rng.uniform(-math.pi, math.pi)), "position_m": position,
            "distance_m": math.hypot(*position), "ground_distance_m": math.hypot(position[0], position[1]),
            "bearing_rad": math.atan2(position[1], position[0]), "posture": POSTURES[i % 3],
            "gait_phase": float(rng.uniform(0, 1)) if walking else None, "speed_mps": 1.2 if walking else 0.0,
            "joints": rng.normal(0, 1, (21, 3)).round(4).tolist(),
            "keypoints_coco17": rng.normal(0, 1, (17, 3)).round(4).tolist(),
            "num_points": int(n_person), "num_background_points": int(n_background),
            "visible_fraction": float(rng.uniform(0, 1)),
            "occluders": [{"id": 2, "points": int(n_occluder)}] if n_occluder else [],
            "sensor_profile": "vlp16", "mount_height_m": 1.1, "noise": {"range_sigma_m": 0.01},
            "future_key": "passes through",
        }
        depth = (np.arange(DEPTH_SHAPE[0] * DEPTH_SHAPE[1], dtype="<f4").reshape(DEPTH_SHAPE) + 1000 * i) / 100
        samples.append((labels, points, depth))
    return samples


def write_shard(path: Path, samples, first: int, depth: bool) -> None:
    """One shard, written as `.partial` and renamed when finished, as the generator does."""
    partial = path.with_name(path.name + ".partial")
    with open(partial, "wb") as f:
        # Small chunks, so a shard has many and random access must pick the right one by time.
        writer = Writer(f, chunk_size=4096, compression=CompressionType.ZSTD)
        writer.start(profile="", library="bodyscan test")
        # The loader never reads schema bytes; a real shard holds the FileDescriptorSet here.
        cloud_schema = writer.register_schema("foxglove.PointCloud", "protobuf", b"")
        image_schema = writer.register_schema("foxglove.RawImage", "protobuf", b"")
        label_schema = writer.register_schema("bodyscan.SampleLabel", "jsonschema", json.dumps(
            {"type": "object", "joint_names": [f"j{k}" for k in range(21)]}).encode())
        points_ch = writer.register_channel(TOPICS["points"], "protobuf", cloud_schema)
        labels_ch = writer.register_channel(TOPICS["labels"], "json", label_schema)
        depth_ch = writer.register_channel(TOPICS["depth_image"], "protobuf", image_schema)
        for i, (labels, points, image) in enumerate(samples, start=first):
            t = i * SAMPLE_PERIOD_NS
            writer.add_message(points_ch, t, encode_point_cloud(t, "lidar", POINT_FIELDS, 28, points.tobytes()), t, i)
            writer.add_message(labels_ch, t, json.dumps(labels).encode(), t, i)
            if depth:
                writer.add_message(depth_ch, t, encode_raw_image(t, "lidar", image), t, i)
        writer.finish()
    partial.rename(path)


def make_dataset(directory: Path, samples=13, per_shard=7, depth=True, edit_labels=None):
    """A dataset directory by the contract; returns its samples. `edit_labels(i, labels)` spoils a
    label after the manifest's counts are taken from the true ones."""
    directory.mkdir(parents=True, exist_ok=True)
    truth = make_samples(samples)
    written = [(dict(l), p, d) for l, p, d in truth]
    if edit_labels:
        for i, (labels, _, _) in enumerate(written):
            edit_labels(i, labels)
    shards = []
    for index, first in enumerate(range(0, samples, per_shard)):
        name = f"shard-{index:05d}.mcap"
        part = written[first:first + per_shard]
        write_shard(directory / name, part, first, depth)
        data = (directory / name).read_bytes()
        entry = {"index": index, "file": name, "first_sample": first, "samples": len(part),
                 "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
        (directory / name.replace(".mcap", ".json")).write_text(json.dumps(entry))
        shards.append(entry)
    counts = {"split": {s: 0 for s in SPLIT_IDENTITIES}, "sex": {}, "posture": {}, "distance_m": {}}
    for labels, _, _ in truth:
        counts["split"][labels["split"]] += 1
        counts["sex"][labels["sex"]] = counts["sex"].get(labels["sex"], 0) + 1
        counts["posture"][labels["posture"]] = counts["posture"].get(labels["posture"], 0) + 1
        k = math.floor(labels["ground_distance_m"])
        counts["distance_m"][f"{k}-{k + 1}"] = counts["distance_m"].get(f"{k}-{k + 1}", 0) + 1
    manifest = {
        "format": "bodyscan-dataset", "format_version": 1, "spec_file": "scenes/test.toml",
        "spec_sha256": "0" * 64, "seed": 5, "samples": samples, "samples_per_shard": per_shard,
        "topics": dict(TOPICS, depth_image=TOPICS["depth_image"] if depth else None),
        "splits": {s: {"identities": ids, "samples": counts["split"][s]} for s, ids in SPLIT_IDENTITIES.items()},
        "shards": shards, "counts": counts,
    }
    (directory / "manifest.json").write_text(json.dumps(manifest, indent=2))
    (directory / "spec.toml").write_text("# the spec as run\n")
    return truth


def assert_sample_equals(sample, index, truth):
    labels, points, depth = truth[index]
    assert sample.index == index, (sample.index, index)
    assert sample.labels == labels, f"sample {index}: labels differ"
    assert sample.points.dtype.names == POINT_DTYPE.names and len(sample.points) == len(points)
    for name in POINT_DTYPE.names:
        assert np.array_equal(sample.points[name], points[name]), f"sample {index}: {name} differs"
    assert sample.depth_image is not None and sample.depth_image.dtype == np.float32
    assert sample.depth_image.shape == DEPTH_SHAPE and np.array_equal(sample.depth_image, depth)


# --- tests (each takes a fresh temporary directory, `tmp_path` as pytest names it) ---------------------------


def test_len_and_iteration_order(tmp_path):
    truth = make_dataset(tmp_path / "set")
    ds = open_dataset(tmp_path / "set")
    assert len(ds) == 13 and len(ds.manifest["shards"]) == 2
    seen = list(ds)
    assert [s.index for s in seen] == list(range(13))
    for s in seen:
        assert_sample_equals(s, s.index, truth)
    assert open_dataset(tmp_path / "set" / "manifest.json").directory == ds.directory


def test_random_access_equals_iteration(tmp_path):
    make_dataset(tmp_path / "set")
    ds = open_dataset(tmp_path / "set")
    streamed = {s.index: s for s in ds}
    # Jumps back and forth across the shard boundary, so the cached reader is swapped and reused.
    for k in [12, 0, 6, 7, 3, 11, 1, 8, 8, 5, 2, 10, 4, 9]:
        a, b = ds[k], streamed[k]
        assert a.index == k and a.labels == b.labels and a.points.tobytes() == b.points.tobytes()
        assert np.array_equal(a.depth_image, b.depth_image)
    assert ds[-1].index == 12 and ds[np.int64(2)].index == 2
    for bad in (13, -14):
        try:
            ds[bad]
        except IndexError:
            pass
        else:
            raise AssertionError(f"ds[{bad}] did not raise IndexError")
    ds.close()


def test_split_filtering(tmp_path):
    truth = make_dataset(tmp_path / "set")
    for split, identities in SPLIT_IDENTITIES.items():
        expected = [i for i, (labels, _, _) in enumerate(truth) if labels["split"] == split]
        ds = open_dataset(tmp_path / "set", split=split)
        assert len(ds) == len(expected) > 0, (split, len(ds), expected)
        assert [s.index for s in ds] == expected
        assert [ds[k].index for k in range(len(ds))] == expected
        assert ds.identities() == identities and ds.identities("val") == [6, 7]
        table = ds.labels_table()
        assert table["sample"].tolist() == expected and set(table["split"]) == {split}
    assert open_dataset(tmp_path / "set").identities() == list(range(10))
    try:
        open_dataset(tmp_path / "set", split="holdout")
    except ValueError as e:
        assert "holdout" in str(e)
    else:
        raise AssertionError("an unknown split was accepted")


def test_point_decoding(tmp_path):
    truth = make_dataset(tmp_path / "set")
    ds = open_dataset(tmp_path / "set")
    for k in (0, 3, 9):
        sample, (labels, points, _) = ds[k], truth[k]
        xyz = sample.xyz
        assert xyz.shape == (len(points), 3) and xyz.dtype == np.float32
        assert np.array_equal(xyz[:, 2], points["z"])
        person = sample.person_points
        assert len(person) == labels["num_points"] and (person["instance"] == 1).all()
        assert (person["part"] >= 1).all() and (sample.points["part"][sample.points["instance"] == 0] == 0).all()
    assert len(ds[3].points) == 0 and ds[3].xyz.shape == (0, 3)  # the empty cloud
    assert ds[0].points.base is not None  # a view of the message bytes, not a copy


def test_decoding_follows_the_fields_list():
    # Fields out of order, a float64, padding, a 40-byte stride: the layout comes from the message.
    dtype = np.dtype({"names": ["instance", "z", "x", "range"], "formats": ["<u4", "<f4", "<f4", "<f8"],
                      "offsets": [36, 4, 0, 16], "itemsize": 40})
    points = np.zeros(5, dtype)
    points["x"], points["z"], points["instance"], points["range"] = [1, 2, 3, 4, 5], -1.5, 7, 1e9 + 0.5
    fields = [("instance", 36, 5), ("z", 4, 7), ("x", 0, 7), ("range", 16, 8)]
    cloud = decode_point_cloud(encode_point_cloud(123_456_789_000, "mount", fields, 40, points.tobytes()))
    assert cloud.frame_id == "mount" and cloud.timestamp_ns == 123_456_789_000 and cloud.point_stride == 40
    decoded = cloud.to_numpy()
    assert decoded["x"].tolist() == [1, 2, 3, 4, 5] and (decoded["z"] == -1.5).all()
    assert (decoded["instance"] == 7).all() and (decoded["range"] == 1e9 + 0.5).all()
    image = decode_raw_image(encode_raw_image(5, "cam", np.full((2, 3), 4.25, np.float32)))
    assert (image.width, image.height, image.step, image.encoding, image.frame_id) == (3, 2, 12, "32FC1", "cam")
    assert image.to_numpy().shape == (2, 3) and (image.to_numpy() == 4.25).all()


def test_against_the_foxglove_schema():
    """Our reader on bytes the official protobuf classes wrote (skipped when those are not installed)."""
    try:
        from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
        from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
        from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
    except ImportError:
        print("  skip: pip install foxglove-schemas-protobuf to check against the official classes")
        return
    points = make_samples(2)[1][1]
    msg = PointCloud(frame_id="lidar", point_stride=28, data=points.tobytes(),
                     fields=[PackedElementField(name=n, offset=o, type=t) for n, o, t in POINT_FIELDS])
    msg.timestamp.seconds, msg.timestamp.nanos = 3, 400_000_000
    msg.pose.position.SetInParent()
    msg.pose.orientation.w = 1.0
    cloud = decode_point_cloud(msg.SerializeToString())
    assert cloud.timestamp_ns == 3_400_000_000 and cloud.frame_id == "lidar"
    assert cloud.to_numpy().tobytes() == points.tobytes()
    depth = np.arange(450, dtype="<f4").reshape(DEPTH_SHAPE)
    img = RawImage(frame_id="lidar", width=30, height=15, encoding="32FC1", step=120, data=depth.tobytes())
    img.timestamp.SetInParent()
    assert np.array_equal(decode_raw_image(img.SerializeToString()).to_numpy(), depth)
    # And our test encoder writes what the official classes read.
    parsed = PointCloud.FromString(encode_point_cloud(3_400_000_000, "lidar", POINT_FIELDS, 28, points.tobytes()))
    assert parsed == msg, parsed
    parsed_image = RawImage.FromString(encode_raw_image(0, "lidar", depth))
    assert parsed_image == img, parsed_image


def test_depth_image_and_no_depth_topic(tmp_path):
    truth = make_dataset(tmp_path / "set")
    image = open_dataset(tmp_path / "set")[4].depth_image
    assert image.shape == (15, 30) and image.dtype == np.float32
    assert image[0, 0] == truth[4][2][0, 0] == 40.0 and image[0, 1] == np.float32(40.01)
    assert image[1, 0] == np.float32(40.30)  # row-major, top row first
    make_dataset(tmp_path / "nodepth", depth=False)
    ds = open_dataset(tmp_path / "nodepth")
    assert ds[0].depth_image is None and all(s.depth_image is None for s in ds)


def test_partial_shards_ignored(tmp_path):
    make_dataset(tmp_path / "set")
    (tmp_path / "set" / "shard-00002.mcap.partial").write_bytes(b"\x89MCAP0\r\n half a shard")
    ds = open_dataset(tmp_path / "set")
    assert len(list(ds)) == 13 and ds[12].index == 12
    # A listed shard that is still only a .partial is named as such.
    (tmp_path / "set" / "shard-00001.mcap").rename(tmp_path / "set" / "shard-00001.mcap.partial")
    try:
        open_dataset(tmp_path / "set")[10]
    except DatasetError as e:
        assert "shard-00001.mcap" in str(e) and "still being written" in str(e), e
    else:
        raise AssertionError("a missing shard was not reported")


def test_missing_manifest(tmp_path):
    make_dataset(tmp_path / "set")
    (tmp_path / "set" / "manifest.json").unlink()
    try:
        open_dataset(tmp_path / "set")
    except DatasetError as e:
        assert "manifest.json" in str(e) and "run `bodyscan dataset verify" in str(e), e
    else:
        raise AssertionError("a directory without manifest.json was opened")


def test_verify_catches_a_corrupted_shard(tmp_path):
    make_dataset(tmp_path / "set")
    open_dataset(tmp_path / "set", verify=True)
    shard = tmp_path / "set" / "shard-00001.mcap"
    data = bytearray(shard.read_bytes())
    data[len(data) // 2] ^= 0xFF
    shard.write_bytes(bytes(data))
    open_dataset(tmp_path / "set")  # verifies nothing by default
    try:
        open_dataset(tmp_path / "set", verify=True)
    except DatasetError as e:
        assert "shard-00001.mcap" in str(e) and "SHA-256" in str(e) and "shard-00000" not in str(e), e
    else:
        raise AssertionError("verify=True missed a corrupted shard")


def test_labels_table(tmp_path):
    truth = make_dataset(tmp_path / "set")
    table = open_dataset(tmp_path / "set").labels_table()
    assert table["sample"].dtype == np.int64 and table["sample"].tolist() == list(range(13))
    assert table["stature_m"].dtype == np.float64 and table["identity"].tolist() == [l["identity"] for l, _, _ in truth]
    assert table["sex"].tolist() == [l["sex"] for l, _, _ in truth] and table["future_key"][0] == "passes through"
    gait = table["gait_phase"]  # null where not walking
    assert gait.dtype == np.float64 and np.isnan(gait[0]) and not np.isnan(gait[1])
    assert "joints" not in table and "position_m" not in table and "noise" not in table


def test_transform_batches_and_pickle(tmp_path):
    make_dataset(tmp_path / "set")
    ds = open_dataset(tmp_path / "set", split="train", transform=lambda s: (s.index, len(s.person_points)))
    expected = [(s.index, s.labels["num_points"]) for s in open_dataset(tmp_path / "set", split="train")]
    assert [ds[k] for k in range(len(ds))] == expected and list(ds) == expected
    batches = list(open_dataset(tmp_path / "set").iter_batches(5))
    assert [len(b) for b in batches] == [5, 5, 3] and batches[2][2].index == 12
    # What a DataLoader worker started by spawn receives: a pickled dataset with a shard open.
    plain = open_dataset(tmp_path / "set", split="val")
    plain[0]
    copy = pickle.loads(pickle.dumps(plain))
    assert copy[1].index == plain[1].index and len(copy) == len(plain)


def _read_in_child(ds, k, out):
    out.put((ds[k].index, ds[k].points.tobytes()))


def test_forked_workers_open_their_own_shard(tmp_path):
    """A forked DataLoader worker must not seek the parent's open shard: they share its offset."""
    import multiprocessing
    if "fork" not in multiprocessing.get_all_start_methods():
        print("  skip: no fork on this platform")
        return
    make_dataset(tmp_path / "set")
    ds = open_dataset(tmp_path / "set")
    ds[0]  # the parent holds shard 0 open when the worker forks, as before a DataLoader starts
    fd = ds._reader_cache.file.fileno()
    offset = os.lseek(fd, 0, os.SEEK_CUR)
    context = multiprocessing.get_context("fork")
    out = context.Queue()
    child = context.Process(target=_read_in_child, args=(ds, 6, out))
    child.start()
    got = out.get(timeout=60)
    child.join()
    assert os.lseek(fd, 0, os.SEEK_CUR) == offset, "the child moved the parent's file offset"
    assert got == (6, ds[6].points.tobytes())


def run_cli(*args) -> tuple:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = check_main([str(a) for a in args])
    return status, out.getvalue()


def test_cli_check(tmp_path):
    make_dataset(tmp_path / "set")
    status, out = run_cli(tmp_path / "set", "--verify")
    assert status == 0, out
    assert "13 samples in 2 shards" in out and "split      train 8  val 3  test 2" in out, out

    make_dataset(tmp_path / "count", edit_labels=lambda i, l: l.update(num_points=l["num_points"] + 1) if i == 5 else None)
    status, out = run_cli(tmp_path / "count")
    assert status == 1 and "sample 5: num_points" in out, out

    make_dataset(tmp_path / "index", edit_labels=lambda i, l: l.update(sample=99) if i == 8 else None)
    status, out = run_cli(tmp_path / "index")
    assert status == 1 and "sample 8: the label says sample 99" in out, out

    # An identity in two splits: the manifest lists it twice, and a label puts it in the other split.
    make_dataset(tmp_path / "leak", edit_labels=lambda i, l: l.update(split="val") if i == 0 else None)
    manifest = json.loads((tmp_path / "leak" / "manifest.json").read_text())
    manifest["splits"]["val"]["identities"].append(0)
    (tmp_path / "leak" / "manifest.json").write_text(json.dumps(manifest))
    status, out = run_cli(tmp_path / "leak")
    assert status == 1 and "manifest: splits train and val share identities [0]" in out, out
    assert "labels: splits train and val share identities [0]" in out, out

    shard = tmp_path / "set" / "shard-00000.mcap"
    shard.write_bytes(shard.read_bytes()[:-1] + b"\0")
    status, out = run_cli(tmp_path / "set", "--verify")
    assert status == 1 and "shard-00000.mcap: SHA-256" in out, out
    (tmp_path / "set" / "manifest.json").unlink()
    status, out = run_cli(tmp_path / "set")
    assert status == 1 and "bodyscan dataset verify" in out, out


def main() -> int:
    tests = [(name, fn) for name, fn in globals().items() if name.startswith("test_") and callable(fn)]
    failed = 0
    for name, fn in tests:
        with tempfile.TemporaryDirectory() as tmp:
            try:
                fn(Path(tmp)) if fn.__code__.co_argcount else fn()
                print(f"ok: {name}")
            except Exception:
                failed += 1
                print(f"FAIL: {name}")
                traceback.print_exc()
    print(f"{len(tests) - failed} of {len(tests)} tests passed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
