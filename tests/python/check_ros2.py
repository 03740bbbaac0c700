#!/usr/bin/env python3
"""Checks a bodyscan recording in the ros2 profile against the Foxglove-profile recording of the same run.

1. Every message of the ROS 2 file is read and decoded by `rosbags` (AnyReader, definitions from the file)
   and by `mcap-ros2-support`; each is also decoded with rosbags' own ROS 2 Humble and Jazzy message
   definitions, so the file's definitions are those of the real distributions.
2. Every PointCloud2 equals the Foxglove PointCloud of the same topic and time: the same fields (names,
   offsets, types), stride and points in the same order, float-equal (NaN where NaN).
3. Composed through `/tf` and `/tf_static`, every frame of every Foxglove `/tf` message (world → platform →
   sensor → …) is at the same pose.
4. Camera images, camera info, laser scans, IMU samples, the scene's markers and the JSON labels
   (std_msgs/String) match the Foxglove file's.

Set-up once:  python3 -m pip install rosbags mcap-ros2-support mcap-protobuf-support numpy
Run:          python3 tests/python/check_ros2.py ROS2.mcap FOXGLOVE.mcap
Exit status 0 when every check holds; otherwise it prints what failed.
"""
import json
import sys
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

# Foxglove PackedElementField.NumericType → ROS sensor_msgs/PointField datatype (by name: the codes differ).
FOXGLOVE_TO_ROS = {1: 2, 2: 1, 3: 4, 4: 3, 5: 6, 6: 5, 7: 7, 8: 8}
# std_msgs/String topics and their Foxglove-profile counterparts (same JSON, the IMU's moved beside it).
JSON_TOPIC_SUFFIXES = ("/labels", "/scan_labels", "/imu_labels")
# Types written without a Foxglove counterpart in the same message (Imu: the Foxglove profile has JSON).
TOLERANCE = 1e-12


def fail(msg):
    print(f"FAIL: {msg}")
    sys.exit(1)


class JsonDecoderFactory(McapDecoderFactory):
    def decoder_for(self, message_encoding, schema):
        if message_encoding == "json":
            return json.loads
        return None


def read_rosbags(path):
    """Every message with rosbags: (topic, msgtype, log time, raw CDR, decoded message), in file order.

    Each message is also decoded with the Humble and Jazzy type stores' own definitions."""
    stores = {name: get_typestore(getattr(Stores, name)) for name in ("ROS2_HUMBLE", "ROS2_JAZZY")}
    out = []
    with AnyReader([Path(path)], default_typestore=stores["ROS2_HUMBLE"]) as reader:
        if not reader.connections:
            fail(f"rosbags sees no connection in {path}")
        for connection, timestamp, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            for name, store in stores.items():
                try:
                    store.deserialize_cdr(raw, connection.msgtype)
                except Exception as e:  # noqa: BLE001 - any decoding error is the finding
                    fail(f"{connection.topic}: {connection.msgtype} does not decode with {name}'s definition: {e}")
            out.append((connection.topic, connection.msgtype, timestamp, raw, msg))
    return out


def read_mcap_ros2(path):
    """Every message decoded by mcap-ros2-support: (topic, schema name, log time, decoded)."""
    out = []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[Ros2DecoderFactory()])
        header = reader.get_header()
        if header.profile != "ros2":
            fail(f"MCAP header profile is {header.profile!r}, not 'ros2'")
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            if channel.message_encoding != "cdr" or schema.encoding != "ros2msg":
                fail(f"{channel.topic}: encodings {channel.message_encoding}/{schema.encoding}")
            if message.publish_time != message.log_time:
                fail(f"{channel.topic}: publish time {message.publish_time} != log time {message.log_time}")
            out.append((channel.topic, schema.name, message.log_time, decoded))
    return out


def read_foxglove(path):
    """Every message of the Foxglove-profile file: (topic, schema name, log time, decoded)."""
    out = []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[ProtobufDecoderFactory(), JsonDecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            out.append((channel.topic, schema.name if schema else "", message.log_time, decoded))
    return out


def stamp_ns(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def fox_stamp_ns(ts):
    return ts.seconds * 1_000_000_000 + ts.nanos


def check_cloud(topic, t, ros, fox):
    """A PointCloud2 against the Foxglove PointCloud of the same sweep."""
    if stamp_ns(ros.header) != t or fox_stamp_ns(fox.timestamp) != t:
        fail(f"{topic} at {t}: header stamp {stamp_ns(ros.header)}, Foxglove {fox_stamp_ns(fox.timestamp)}")
    if ros.header.frame_id != fox.frame_id:
        fail(f"{topic} at {t}: frame {ros.header.frame_id} != {fox.frame_id}")
    ros_fields = [(f.name, f.offset, f.datatype, f.count) for f in ros.fields]
    fox_fields = [(f.name, f.offset, FOXGLOVE_TO_ROS[f.type], 1) for f in fox.fields]
    if ros_fields != fox_fields:
        fail(f"{topic}: fields {ros_fields} != Foxglove {fox_fields}")
    if ros.point_step != fox.point_stride or ros.is_bigendian:
        fail(f"{topic}: point_step {ros.point_step}, Foxglove stride {fox.point_stride}")
    data = bytes(ros.data)
    if ros.row_step * ros.height != len(data) or ros.row_step != ros.width * ros.point_step:
        fail(f"{topic}: {ros.height} × {ros.width} points, row_step {ros.row_step}, {len(data)} bytes")
    ros_types = {2: "u1", 1: "i1", 4: "<u2", 3: "<i2", 6: "<u4", 5: "<i4", 7: "<f4", 8: "<f8"}
    dtype = np.dtype({
        "names": [f.name for f in ros.fields],
        "formats": [ros_types[f.datatype] for f in ros.fields],
        "offsets": [f.offset for f in ros.fields],
        "itemsize": ros.point_step,
    })
    a = np.frombuffer(data, dtype=dtype)
    b = np.frombuffer(bytes(fox.data), dtype=dtype)
    if a.shape != b.shape:
        fail(f"{topic} at {t}: {a.shape[0]} points, Foxglove {b.shape[0]}")
    for name in dtype.names:
        x, y = a[name], b[name]
        same = (x == y) | (np.isnan(x) & np.isnan(y)) if x.dtype.kind == "f" else x == y
        if not same.all():
            i = int(np.argmin(same))
            fail(f"{topic} at {t}: point {i} field {name}: {x[i]} != Foxglove {y[i]}")
    finite = np.isfinite(a["x"]) & np.isfinite(a["y"]) & np.isfinite(a["z"])
    if ros.is_dense != bool(finite.all()):
        fail(f"{topic} at {t}: is_dense {ros.is_dense} with {int((~finite).sum())} invalid points")
    return ros.height


def check_scene(topic, t, ft, ros, fox):
    """A MarkerArray against the Foxglove SceneUpdate: delete-all, then per person its bones and its box."""
    if ft != t:
        fail(f"{topic}: scene at {t}, Foxglove's at {ft}")
    first, rest = ros.markers[0], ros.markers[1:]
    if first.action != 3 or len(rest) != 2 * len(fox.entities):
        fail(f"{topic} at {t}: {len(ros.markers)} markers for {len(fox.entities)} people")
    f32 = lambda xs: np.float32(xs).tolist()  # noqa: E731 - both sides hold f32 values
    for entity, bones, box in zip(fox.entities, rest[0::2], rest[1::2]):
        pid = int(entity.id.split("/")[1])
        line, cube = entity.lines[0], entity.cubes[0]
        expected = [line.points[i] for i in line.indices]
        if (bones.ns, bones.id, bones.type, box.ns, box.id, box.type) != ("skeleton", pid, 5, "box", pid, 1):
            fail(f"{topic} at {t}: person {pid}'s markers are {bones.ns}/{bones.id}, {box.ns}/{box.id}")
        if f32([[p.x, p.y, p.z] for p in bones.points]) != f32([[p.x, p.y, p.z] for p in expected]):
            fail(f"{topic} at {t}: person {pid}'s bones differ")
        c, fc = box.color, cube.color
        pose, fpose = box.pose, cube.pose
        same = (f32([pose.position.x, pose.position.y, pose.position.z]) == f32([fpose.position.x, fpose.position.y, fpose.position.z])
                and f32([pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w])
                == f32([fpose.orientation.x, fpose.orientation.y, fpose.orientation.z, fpose.orientation.w])
                and f32([box.scale.x, box.scale.y, box.scale.z]) == f32([cube.size.x, cube.size.y, cube.size.z])
                and f32([c.r, c.g, c.b, c.a]) == f32([fc.r, fc.g, fc.b, fc.a])
                and bones.header.frame_id == box.header.frame_id == entity.frame_id == "world")
        if not same:
            fail(f"{topic} at {t}: person {pid}'s box differs")


def quat_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ])


def quat_rotate(q, v):
    qv = np.array([v[0], v[1], v[2], 0.0])
    conj = np.array([-q[0], -q[1], -q[2], q[3]])
    return quat_mul(quat_mul(q, qv), conj)[:3]


def compose(edges, frame):
    """world_from_frame by walking parents: edges maps child → (parent, translation, rotation xyzw)."""
    t, q = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
    seen = 0
    while frame != "world":
        if frame not in edges or seen > 32:
            return None
        parent, pt, pq = edges[frame]
        # parent_from_frame ∘ (frame_from_x) : translate/rotate the accumulated pose into the parent.
        t = quat_rotate(pq, t) + pt
        q = quat_mul(pq, q)
        frame, seen = parent, seen + 1
    return t, q


def check_tf(ros_msgs, fox_msgs):
    """Every frame of every Foxglove /tf message, composed to the world, at the same pose from /tf + /tf_static."""
    statics = {}
    dynamic_by_time = defaultdict(list)
    for topic, _, t, msg in ros_msgs:
        if topic not in ("/tf", "/tf_static"):
            continue
        for tr in msg.transforms:
            if stamp_ns(tr.header) != t:
                fail(f"{topic}: transform {tr.header.frame_id} → {tr.child_frame_id} stamped {stamp_ns(tr.header)} at log time {t}")
            edge = (tr.header.frame_id, np.array([tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z]),
                    np.array([tr.transform.rotation.x, tr.transform.rotation.y, tr.transform.rotation.z, tr.transform.rotation.w]))
            if topic == "/tf_static":
                statics[tr.child_frame_id] = edge
            else:
                dynamic_by_time[t].append((tr.child_frame_id, edge))
    static_children = set(statics)
    compared = 0
    fox_index = Counter()
    for topic, _, t, msg in fox_msgs:
        if topic != "/tf":
            continue
        fox_edges = {}
        for tr in msg.transforms:
            fox_edges[tr.child_frame_id] = (tr.parent_frame_id, np.array([tr.translation.x, tr.translation.y, tr.translation.z]),
                                            np.array([tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w]))
        # The ros2 file's /tf message for the same capture: the k-th one at this time.
        k = fox_index[t]
        fox_index[t] += 1
        candidates = dynamic_by_time.get(t, [])
        # Group the ros2 /tf messages at t back into messages: each capture's starts with world → platform.
        groups, cur = [], None
        for child, edge in candidates:
            if edge[0] == "world":
                cur = {}
                groups.append(cur)
            if cur is None:
                fail(f"/tf at {t}: {child} before world → platform")
            cur[child] = edge
        if k >= len(groups):
            fail(f"/tf at {t}: the ros2 file has {len(groups)} /tf messages, the Foxglove one more")
        ros_edges = dict(statics)
        ros_edges.update(groups[k])
        for frame in fox_edges:
            if frame in static_children and frame in groups[k]:
                fail(f"{frame} is on /tf and /tf_static")
            a, b = compose(fox_edges, frame), compose(ros_edges, frame)
            if b is None:
                fail(f"tf at {t}: {frame} does not reach world through /tf and /tf_static")
            if np.abs(a[0] - b[0]).max() > TOLERANCE or min(np.abs(a[1] - b[1]).max(), np.abs(a[1] + b[1]).max()) > TOLERANCE:
                fail(f"tf at {t}: world_from_{frame} {b} != Foxglove {a}")
            compared += 1
    if compared == 0:
        fail("no /tf chain compared")
    return compared, sorted(static_children)


def main(ros_path, fox_path):
    ros_rb = read_rosbags(ros_path)
    ros_mc = read_mcap_ros2(ros_path)
    fox = read_foxglove(fox_path)
    if len(ros_rb) != len(ros_mc):
        fail(f"rosbags read {len(ros_rb)} messages, mcap-ros2-support {len(ros_mc)}")
    types = {}
    for (topic, msgtype, t, _, _), (topic2, schema, t2, _) in zip(ros_rb, ros_mc):
        if (topic, msgtype, t) != (topic2, schema, t2):
            fail(f"readers disagree: {topic} {msgtype} {t} vs {topic2} {schema} {t2}")
        types[topic] = msgtype
    counts = Counter(topic for topic, *_ in ros_mc)
    print(f"{ros_path}: {len(ros_mc)} messages read by rosbags (Humble and Jazzy definitions too) and mcap-ros2-support")
    for topic in sorted(counts):
        print(f"  {topic:34} {types[topic]:36} {counts[topic]}")

    # Header stamps are the log times (sensor time).
    for topic, _, t, msg in ros_mc:
        header = getattr(msg, "header", None)
        if header is not None and stamp_ns(header) != t:
            fail(f"{topic}: header stamp {stamp_ns(header)} != log time {t}")

    fox_by_topic = defaultdict(list)
    for topic, schema, t, msg in fox:
        fox_by_topic[topic].append((schema, t, msg))
    ros_by_topic = defaultdict(list)
    for topic, schema, t, msg in ros_mc:
        ros_by_topic[topic].append((schema, t, msg))

    clouds = 0
    organised = Counter()
    for topic, msgs in ros_by_topic.items():
        schema = msgs[0][0]
        if schema == "sensor_msgs/msg/PointCloud2":
            theirs = fox_by_topic.get(topic, [])
            if len(theirs) != len(msgs):
                fail(f"{topic}: {len(msgs)} clouds, Foxglove {len(theirs)}")
            for (_, t, ros), (fschema, ft, f) in zip(msgs, theirs):
                if ft != t or fschema != "foxglove.PointCloud":
                    fail(f"{topic}: cloud at {t} vs Foxglove {fschema} at {ft}")
                organised[(topic, check_cloud(topic, t, ros, f))] += 1
                clouds += 1
        elif schema == "std_msgs/msg/String":
            fox_topic = topic.replace("/imu_labels", "/imu")
            theirs = fox_by_topic.get(fox_topic, [])
            if [json.loads(m.data) for _, _, m in msgs] != [m for _, _, m in theirs]:
                fail(f"{topic}: the JSON differs from Foxglove's {fox_topic}")
            if [t for _, t, _ in msgs] != [t for _, t, _ in theirs]:
                fail(f"{topic}: log times differ from Foxglove's {fox_topic}")
        elif schema == "sensor_msgs/msg/Image":
            theirs = fox_by_topic.get(topic, [])
            for (_, t, ros), (_, ft, f) in zip(msgs, theirs, strict=True):
                if (ft, ros.header.frame_id, ros.width, ros.height, ros.encoding, ros.step, bytes(ros.data)) != (
                        t, f.frame_id, f.width, f.height, f.encoding, f.step, bytes(f.data)):
                    fail(f"{topic} at {t}: image differs from Foxglove's")
        elif schema == "sensor_msgs/msg/CameraInfo":
            theirs = fox_by_topic.get(topic.replace("/camera_info", "/calibration"), [])
            for (_, t, ros), (_, ft, f) in zip(msgs, theirs, strict=True):
                same = (ft == t and ros.header.frame_id == f.frame_id and (ros.width, ros.height) == (f.width, f.height)
                        and ros.distortion_model == f.distortion_model == "plumb_bob"
                        and list(ros.d) == list(f.D) and list(ros.k) == list(f.K) and list(ros.r) == list(f.R)
                        and list(ros.p) == list(f.P))
                if not same:
                    fail(f"{topic} at {t}: camera info differs from Foxglove's calibration")
        elif schema == "sensor_msgs/msg/LaserScan":
            theirs = fox_by_topic.get(topic, [])
            for (_, t, ros), (_, ft, f) in zip(msgs, theirs, strict=True):
                r, fr = np.array(ros.ranges, dtype=np.float32), np.array(f.ranges, dtype=np.float32)
                # REP-117: no return is +inf in ROS (NaN in the Foxglove file).
                same = ft == t and ros.header.frame_id == f.frame_id and r.shape == fr.shape and bool(
                    ((r == fr) | (np.isinf(r) & np.isnan(fr))).all())
                same = same and np.float32(ros.angle_min) == np.float32(f.start_angle) and np.float32(ros.angle_max) == np.float32(f.end_angle)
                n = max(len(r) - 1, 1)
                same = same and abs(ros.angle_increment - (ros.angle_max - ros.angle_min) / n) < 1e-6
                same = same and 0 <= ros.range_min < ros.range_max and ros.scan_time > 0 and ros.time_increment >= 0
                if not same:
                    fail(f"{topic} at {t}: laser scan differs from Foxglove's")
        elif schema == "visualization_msgs/msg/MarkerArray":
            theirs = fox_by_topic.get(topic, [])
            for (_, t, ros), (_, ft, f) in zip(msgs, theirs, strict=True):
                check_scene(topic, t, ft, ros, f)
        elif schema == "sensor_msgs/msg/Imu":
            theirs = fox_by_topic.get(topic, [])
            for (_, t, ros), (_, ft, f) in zip(msgs, theirs, strict=True):
                q = [ros.orientation.x, ros.orientation.y, ros.orientation.z, ros.orientation.w]
                w = [ros.angular_velocity.x, ros.angular_velocity.y, ros.angular_velocity.z]
                a = [ros.linear_acceleration.x, ros.linear_acceleration.y, ros.linear_acceleration.z]
                if (ft, np.float32(q).tolist(), np.float32(w).tolist(), np.float32(a).tolist()) != (
                        t, np.float32(f["orientation_xyzw"]).tolist(), np.float32(f["angular_velocity"]).tolist(),
                        np.float32(f["linear_acceleration"]).tolist()):
                    fail(f"{topic} at {t}: IMU sample differs from Foxglove's JSON")
    fox_clouds = sum(1 for _, schema, _, _ in fox if schema == "foxglove.PointCloud")
    if clouds != fox_clouds:
        fail(f"{clouds} PointCloud2 compared, the Foxglove file has {fox_clouds} clouds")
    if clouds:
        shapes = ", ".join(f"{topic} height {h} ×{n}" for (topic, h), n in sorted(organised.items()))
        print(f"  {clouds} PointCloud2 equal to the Foxglove clouds point for point ({shapes})")
    checked = Counter(schema for msgs in ros_by_topic.values() for schema, _, _ in msgs
                      if schema not in ("sensor_msgs/msg/PointCloud2", "tf2_msgs/msg/TFMessage"))
    print("  equal to the Foxglove file's: " + ", ".join(f"{n} {s.split('/')[-1]}" for s, n in sorted(checked.items())))
    compared, statics = check_tf(ros_mc, fox)
    print(f"  {compared} tf chains compose to the Foxglove poses; /tf_static holds {', '.join(statics)}")
    # Every Foxglove topic has its ROS 2 counterpart, except those the ros2 profile leaves out.
    left_out = {t for t in fox_by_topic if t.endswith("/annotations")}
    renamed = {t.replace("/calibration", "/camera_info") for t in fox_by_topic if t.endswith("/calibration")}
    missing = set(fox_by_topic) - left_out - {t for t in fox_by_topic if t.endswith("/calibration")} - set(ros_by_topic)
    if missing or renamed - set(ros_by_topic):
        fail(f"topics of the Foxglove file missing from the ros2 one: {sorted(missing | (renamed - set(ros_by_topic)))}")
    print("ok")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        print(__doc__)
        sys.exit(2)
    main(sys.argv[1], sys.argv[2])
