"""frog-ros's rosbag2 (MCAP) tools against two independent
implementations: ``rosbags`` and ``mcap`` + ``mcap-ros2-support``."""

from __future__ import annotations

import math

import h5py
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_typestore

from frog_ros_helpers import npz_per_scan, run

STORE = get_typestore(Stores.ROS2_JAZZY)

LASER_SCAN_SCHEMA = (
    "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n"
    "float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n"
    "float32[] ranges\nfloat32[] intensities\n"
    + "=" * 80 + "\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
    + "=" * 80 + "\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
)


def read_h5(path):
    with h5py.File(path, "r") as f:
        return np.asarray(f["scans"]), np.asarray(f["timestamps"])


def same_ranges(a, b):
    """Bit-for-bit equality, NaN included."""
    assert a.shape == b.shape
    np.testing.assert_array_equal(a.view(np.uint32), b.view(np.uint32))


@pytest.mark.parametrize("out_name", ["bag.mcap", "bagdir"])
def test_h52bag_then_bag2h5_gives_back_scans_and_timestamps(tmp_path, frog_ros, sim_dataset, out_name):
    bag = tmp_path / out_name
    run(frog_ros, "h52bag", sim_dataset, "--out", bag, "--topic", "/front/scan", "--frame", "front", "-q")
    back = tmp_path / "back.h5"
    run(frog_ros, "bag2h5", bag, "--out", back, "-q")
    s0, t0 = read_h5(sim_dataset)
    s1, t1 = read_h5(back)
    same_ranges(s0, s1)
    np.testing.assert_array_equal(t0, t1)
    with h5py.File(back, "r") as f:
        assert f["circles"].shape == (0, 6)
        assert int(np.asarray(f["circle_num"]).sum()) == 0


@pytest.mark.parametrize("out_name", ["bag.mcap", "bagdir"])
def test_rosbags_and_mcap_read_h52bag_output(tmp_path, frog_ros, sim_dataset, out_name):
    bag = tmp_path / out_name
    run(frog_ros, "h52bag", sim_dataset, "--out", bag, "-q")
    s0, t0 = read_h5(sim_dataset)
    with AnyReader([bag], default_typestore=STORE) as reader:
        conns = [c for c in reader.connections if c.topic == "/scan"]
        assert conns and conns[0].msgtype == "sensor_msgs/msg/LaserScan"
        got = []
        for conn, timestamp, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            got.append(msg)
            assert timestamp == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
    assert len(got) == len(s0)
    for i, msg in enumerate(got):
        same_ranges(np.asarray(msg.ranges, dtype=np.float32), s0[i])
        assert msg.header.frame_id == "laser"
        assert msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 == t0[i]
        assert math.isclose(msg.angle_min, -math.pi / 2, abs_tol=1e-6)
    mcap_file = bag if bag.suffix == ".mcap" else next(bag.glob("*.mcap"))
    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        n = 0
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema.name == "sensor_msgs/msg/LaserScan" and channel.message_encoding == "cdr"
            same_ranges(np.asarray(decoded.ranges, dtype=np.float32), s0[n])
            n += 1
    assert n == len(s0)


def _write_with_rosbags(path, scans, stamps, compressed: bool, topic="/scan"):
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if compressed:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    LaserScan = STORE.types["sensor_msgs/msg/LaserScan"]
    Header = STORE.types["std_msgs/msg/Header"]
    Time = STORE.types["builtin_interfaces/msg/Time"]
    w = scans.shape[1]
    with writer:
        conn = writer.add_connection(topic, LaserScan.__msgtype__, typestore=STORE)
        other = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=STORE)
        String = STORE.types["std_msgs/msg/String"]
        for i, (ranges, t) in enumerate(zip(scans, stamps)):
            sec = int(math.floor(t))
            nsec = min(int(round((t - sec) * 1e9)), 999_999_999)
            msg = LaserScan(
                header=Header(stamp=Time(sec=sec, nanosec=nsec), frame_id="laser"),
                angle_min=np.float32(-math.pi / 2), angle_max=np.float32(-math.pi / 2 + (w - 1) * math.pi / w),
                angle_increment=np.float32(math.pi / w), time_increment=0.0, scan_time=0.0,
                range_min=0.2, range_max=10.0, ranges=ranges.astype(np.float32),
                intensities=np.zeros(0, dtype=np.float32),
            )
            ts = sec * 10**9 + nsec
            writer.write(conn, ts, STORE.serialize_cdr(msg, LaserScan.__msgtype__))
            if i % 10 == 0:
                writer.write(other, ts, STORE.serialize_cdr(String(data="hello"), "std_msgs/msg/String"))


@pytest.mark.parametrize("compressed", [False, True])
def test_bags_written_by_rosbags_are_read(tmp_path, frog_ros, sim_dataset, compressed):
    s0, t0 = read_h5(sim_dataset)
    bag = tmp_path / "rosbags_bag"
    _write_with_rosbags(bag, s0, t0, compressed)
    back = tmp_path / "back.h5"
    run(frog_ros, "bag2h5", bag, "--out", back, "-q")
    s1, _ = read_h5(back)
    same_ranges(s0, s1)
    # The bare .mcap inside the directory reads too.
    back2 = tmp_path / "back2.h5"
    run(frog_ros, "bag2h5", next(bag.glob("*.mcap")), "--out", back2, "-q")
    same_ranges(s0, read_h5(back2)[0])


def test_bare_zstd_mcap_from_mcap_ros2_is_read(tmp_path, frog_ros, sim_dataset):
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer as Ros2Writer

    s0, t0 = read_h5(sim_dataset)
    path = tmp_path / "m.mcap"
    schema_text = LASER_SCAN_SCHEMA
    with open(path, "wb") as f:
        writer = Ros2Writer(f, compression=CompressionType.ZSTD)
        schema = writer.register_msgdef("sensor_msgs/msg/LaserScan", schema_text)
        w = s0.shape[1]
        for ranges, t in zip(s0, t0):
            sec = int(math.floor(t))
            nsec = min(int(round((t - sec) * 1e9)), 999_999_999)
            writer.write_message(
                topic="/scan", schema=schema, log_time=sec * 10**9 + nsec,
                message={
                    "header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": "laser"},
                    "angle_min": -math.pi / 2, "angle_max": -math.pi / 2 + (w - 1) * math.pi / w,
                    "angle_increment": math.pi / w, "time_increment": 0.0, "scan_time": 0.0,
                    "range_min": 0.2, "range_max": 10.0, "ranges": ranges.tolist(), "intensities": [],
                },
            )
        writer.finish()
    back = tmp_path / "back.h5"
    run(frog_ros, "bag2h5", path, "--out", back, "-q")
    same_ranges(s0, read_h5(back)[0])


def test_replay_output_is_read_by_both_and_equals_detect(tmp_path, frog_ros, sim_dataset):
    bag = tmp_path / "in.mcap"
    run(frog_ros, "h52bag", sim_dataset, "--out", bag, "-q")
    out = tmp_path / "replay.mcap"
    run(frog_ros, "replay", bag, "--out", out, "--npz", tmp_path / "r.npz", "--score-threshold", "0.01", "-q")
    run(frog_ros, "detect", "--dataset", sim_dataset, "--out", tmp_path / "d.npz", "--score-threshold", "0.01", "--batch", "1", "-q")
    want = npz_per_scan(tmp_path / "d.npz")
    got_npz = npz_per_scan(tmp_path / "r.npz")
    assert len(got_npz) == len(want)
    for a, b in zip(got_npz, want):
        np.testing.assert_array_equal(a, b)
    s0, t0 = read_h5(sim_dataset)

    by_topic: dict[str, list] = {}
    with AnyReader([out], default_typestore=STORE) as reader:
        for conn, timestamp, raw in reader.messages():
            by_topic.setdefault(conn.topic, []).append((timestamp, reader.deserialize(raw, conn.msgtype)))
    assert set(by_topic) == {"/scan", "/detected_people", "/detected_people_markers", "/detected_people_poses"}
    people = by_topic["/detected_people"]
    assert len(people) == len(want) == len(by_topic["/scan"])
    total = 0
    for i, (ts, msg) in enumerate(people):
        scan = by_topic["/scan"][i][1]
        assert msg.header.stamp.sec == scan.header.stamp.sec and msg.header.stamp.nanosec == scan.header.stamp.nanosec
        assert msg.header.frame_id == scan.header.frame_id
        d = np.array([[p.score, p.position.x, p.position.y] for p in msg.detections]).reshape(-1, 3)
        np.testing.assert_array_equal(d.astype(np.float32), want[i])
        total += len(d)
        markers = by_topic["/detected_people_markers"][i][1].markers
        assert markers[0].action == 3 and len(markers) == len(d) + 1
        poses = by_topic["/detected_people_poses"][i][1].poses
        assert len(poses) == len(d)
    assert total > 20

    with open(out, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        counts: dict[str, int] = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/detected_people":
                i = counts[channel.topic] - 1
                d = np.array([[p.score, p.position.x, p.position.y] for p in decoded.detections]).reshape(-1, 3)
                np.testing.assert_array_equal(d.astype(np.float32), want[i])
    assert counts["/detected_people"] == len(want)
    assert counts["/detected_people_markers"] == len(want)

    # Our schemas and CDR layouts against rosbags' own Jazzy definitions
    # (not the bag's schema text): a field-order mistake would misdecode.
    with AnyReader([out], default_typestore=STORE) as reader:
        raw_by_topic: dict[str, list] = {}
        for conn, _, raw in reader.messages():
            raw_by_topic.setdefault(conn.topic, []).append(raw)
    for topic, msgtype in [("/scan", "sensor_msgs/msg/LaserScan"),
                           ("/detected_people_markers", "visualization_msgs/msg/MarkerArray"),
                           ("/detected_people_poses", "geometry_msgs/msg/PoseArray")]:
        for i, raw in enumerate(raw_by_topic[topic]):
            msg = STORE.deserialize_cdr(raw, msgtype)
            assert STORE.serialize_cdr(msg, msgtype) == raw, (topic, i)
            if topic == "/detected_people_markers":
                assert msg.markers[0].action == 3
                for m, d in zip(msg.markers[1:], want[i]):
                    assert m.type == 3 and m.ns == "people" and m.mesh_use_embedded_materials is False
                    assert np.float32(m.pose.position.x) == d[1] and np.float32(m.pose.position.y) == d[2]
                    assert m.scale.z == 1.5 and m.pose.orientation.w == 1.0
    scan_msgs = [STORE.deserialize_cdr(r, "sensor_msgs/msg/LaserScan") for r in raw_by_topic["/scan"]]
    same_ranges(np.stack([np.asarray(m.ranges, dtype=np.float32) for m in scan_msgs]), s0)


def test_bag_errors_are_clean(tmp_path, frog_ros, sim_dataset):
    import subprocess

    bag = tmp_path / "in.mcap"
    run(frog_ros, "h52bag", sim_dataset, "--out", bag, "-q")
    data = bag.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    p = subprocess.run([str(frog_ros), "bag2h5", str(cut), "--out", str(tmp_path / "x.h5"), "-q"], capture_output=True, text=True)
    assert p.returncode == 2, p.stderr
    assert "cut.mcap" in p.stderr and "damaged after" in p.stderr
    assert not (tmp_path / "x.h5").exists()
    # A directory that is not a bag is never replaced by a bag.
    victim = tmp_path / "victim"
    (victim / "sub").mkdir(parents=True)
    (victim / "keep.txt").write_text("precious")
    p = subprocess.run([str(frog_ros), "h52bag", str(sim_dataset), "--out", str(victim), "-q"], capture_output=True, text=True)
    assert p.returncode != 0 and "not a rosbag2" in p.stderr, p.stderr
    assert (victim / "keep.txt").read_text() == "precious" and (victim / "sub").is_dir()
    # An older bag directory is replaced.
    old = tmp_path / "oldbag"
    run(frog_ros, "h52bag", sim_dataset, "--out", old, "-q")
    run(frog_ros, "h52bag", sim_dataset, "--out", old, "--topic", "/again", "-q")
    assert "/again" in (old / "metadata.yaml").read_text()
    # Timestamps a ROS stamp cannot hold are refused, naming the row.
    bad = tmp_path / "badtime.h5"
    import shutil
    shutil.copy(sim_dataset, bad)
    with h5py.File(bad, "r+") as f:
        f["timestamps"][3] = float("nan")
    p = subprocess.run([str(frog_ros), "h52bag", str(bad), "--out", str(tmp_path / "t.mcap"), "-q"], capture_output=True, text=True)
    assert p.returncode == 2 and "timestamps[3]" in p.stderr, p.stderr
    for args, needle in [
        (["bag2h5", str(tmp_path / "nothing"), "--out", str(tmp_path / "y.h5")], "no such bag"),
        (["replay", str(bag)], "nothing to write"),
        (["bag2h5", str(bag), "--topic", "/other", "--out", str(tmp_path / "y.h5")], "no LaserScan messages on /other"),
        (["h52bag", str(sim_dataset), "--out", str(tmp_path / "z.mcap"), "--topic", "bad topic"], "--topic"),
        (["replay", str(bag), "--out", str(bag)], "that is the input"),
        (["bag2h5", str(bag), "--out", str(bag)], "that is the input"),
    ]:
        p = subprocess.run([str(frog_ros), *args, "-q"], capture_output=True, text=True)
        assert p.returncode == 2, (args, p.stderr)
        assert needle in p.stderr, (args, p.stderr)


def test_clockwise_scans_are_stored_counter_clockwise(tmp_path, frog_ros, sim_dataset):
    """A clockwise scanner (negative increment) must not come out mirrored."""
    s0, t0 = read_h5(sim_dataset)
    from mcap_ros2.writer import Writer as Ros2Writer

    schema_text = LASER_SCAN_SCHEMA
    path = tmp_path / "cw.mcap"
    w = s0.shape[1]
    inc = math.pi / w
    with open(path, "wb") as f:
        writer = Ros2Writer(f)
        schema = writer.register_msgdef("sensor_msgs/msg/LaserScan", schema_text)
        for k, (ranges, t) in enumerate(zip(s0[:20], t0[:20])):
            writer.write_message(
                topic="/scan", schema=schema, log_time=k + 1,
                message={
                    "header": {"stamp": {"sec": 100 + k, "nanosec": 0}, "frame_id": "laser"},
                    "angle_min": -math.pi / 2 + (w - 1) * inc, "angle_max": -math.pi / 2,
                    "angle_increment": -inc, "time_increment": 0.0, "scan_time": 0.0,
                    "range_min": 0.2, "range_max": 10.0, "ranges": ranges[::-1].tolist(), "intensities": [],
                },
            )
        writer.finish()
    back = tmp_path / "cw.h5"
    run(frog_ros, "bag2h5", path, "--out", back, "-q")
    same_ranges(s0[:20], read_h5(back)[0])
    import json
    with h5py.File(back, "r") as f:
        settings = json.loads(f.attrs["settings"])
    g = settings["geometry"]
    assert settings["reversed_clockwise_scans"] is True
    assert abs(g["angle_min"] + math.pi / 2) < 1e-6 and abs(g["angle_increment"] - inc) < 1e-9
