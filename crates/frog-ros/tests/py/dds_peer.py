"""A Cyclone DDS peer for the frog-ros node, run inside a loopback-only
network namespace by test_dds.py (never on a real network).

It starts the node, publishes the LaserScans of a dataset one at a time
(waiting for each answer), records every output message, then sends
malformed scans and checks that the node is still alive and answering.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ros_types import Header, LaserScan, MarkerArray, PersonDetectionList, PoseArray, Time  # noqa: E402

NAMESPACE = "/robot1"
FRAME = "laser_front"


def qos(reliable: bool) -> Qos:
    reliability = (
        Policy.Reliability.Reliable(duration(seconds=1)) if reliable else Policy.Reliability.BestEffort
    )
    return Qos(
        reliability,
        Policy.History.KeepLast(200),
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )


def wait_for(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise SystemExit(f"dds_peer: timed out waiting for {what}")
        time.sleep(0.02)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--node-exe", required=True)
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--domain", type=int, default=17)
    ap.add_argument("--scans", type=int, default=40)
    ap.add_argument("--angle-min", type=float, required=True)
    ap.add_argument("--angle-increment", type=float, required=True)
    ap.add_argument("--malformed", action="store_true")
    ap.add_argument("--node-param", action="append", default=[])
    args = ap.parse_args()

    with h5py.File(args.dataset, "r") as f:
        scans = np.asarray(f["scans"][: args.scans], dtype=np.float32)
        stamps = np.asarray(f["timestamps"][: args.scans], dtype=np.float64)

    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain), RUST_LOG="warn,rustdds=error")
    cmd = [
        args.node_exe, "node", "--ros-args",
        "-p", "laser_topic:=/scan",
        "-p", "score_threshold:=0.01",
        "-r", f"__ns:={NAMESPACE}",
        "-r", "__node:=people",
    ]
    for p in args.node_param:
        cmd += ["-p", p]
    node = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL)
    try:
        return run_peer(args, node)
    finally:
        # Never leave the node behind (the namespace would not end).
        if node.poll() is None:
            node.kill()
            node.wait()


def run_peer(args, node) -> int:
    with h5py.File(args.dataset, "r") as f:
        scans = np.asarray(f["scans"][: args.scans], dtype=np.float32)
        stamps = np.asarray(f["timestamps"][: args.scans], dtype=np.float64)

    dp = DomainParticipant(args.domain)
    scan_writer = DataWriter(dp, Topic(dp, "rt/scan", LaserScan), qos=qos(False))
    readers = {
        "people": DataReader(dp, Topic(dp, f"rt{NAMESPACE}/detected_people", PersonDetectionList), qos=qos(True)),
        "markers": DataReader(dp, Topic(dp, f"rt{NAMESPACE}/detected_people_markers", MarkerArray), qos=qos(True)),
        "poses": DataReader(dp, Topic(dp, f"rt{NAMESPACE}/detected_people_poses", PoseArray), qos=qos(True)),
    }
    received: dict[str, dict[tuple[int, int], object]] = {k: {} for k in readers}

    def drain() -> None:
        for name, reader in readers.items():
            for sample in reader.take(N=1000):
                header = sample.markers[0].header if name == "markers" else sample.header
                s = header.stamp
                received[name][(s.sec, s.nanosec)] = sample

    wait_for(lambda: node.poll() is not None or len(scan_writer.get_matched_subscriptions()) > 0, 60, "the node's subscription")
    wait_for(
        lambda: node.poll() is not None or all(len(r.get_matched_publications()) > 0 for r in readers.values()),
        60,
        "the node's publishers",
    )
    if node.poll() is not None:
        raise SystemExit(f"dds_peer: the node exited with {node.returncode}")
    # The node looks up who listens to its markers and poses at most every
    # 0.5 s (and learns of these readers through its own discovery, which
    # may trail ours): past that, every scan's markers and poses go out.
    time.sleep(1.2)

    w = scans.shape[1]

    def scan_msg(ranges, stamp, angle_min=args.angle_min, angle_increment=args.angle_increment, angle_max=None, frame=FRAME):
        n = len(ranges)
        if angle_max is None:
            angle_max = angle_min + (n - 1) * angle_increment
        return LaserScan(
            header=Header(stamp=stamp, frame_id=frame),
            angle_min=angle_min,
            angle_max=angle_max,
            angle_increment=angle_increment,
            range_min=0.0,
            range_max=100.0,
            ranges=[float(r) for r in ranges],
            intensities=[],
        )

    def send_and_wait(msg, timeout: float) -> bool:
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        deadline = time.monotonic() + timeout
        next_send = 0.0
        while time.monotonic() < deadline:
            # Best effort: resend until answered (the first may precede matching).
            if time.monotonic() >= next_send:
                scan_writer.write(msg)
                next_send = time.monotonic() + 1.0
            drain()
            if all(key in received[k] for k in readers):
                return True
            time.sleep(0.005)
        return False

    stamp_keys = []
    for i in range(len(scans)):
        t = float(stamps[i])
        sec = int(math.floor(t))
        nsec = int(round((t - sec) * 1e9))
        if nsec >= 1_000_000_000:
            sec, nsec = sec + 1, 0
        stamp = Time(sec=sec, nanosec=nsec)
        stamp_keys.append((sec, nsec))
        if not send_and_wait(scan_msg(scans[i], stamp), 10.0):
            raise SystemExit(f"dds_peer: no answer to scan {i}")

    result = {"people": [], "markers": [], "poses": [], "stamps": stamp_keys}
    for key in stamp_keys:
        p = received["people"][key]
        result["people"].append({
            "stamp": [p.header.stamp.sec, p.header.stamp.nanosec],
            "frame": p.header.frame_id,
            "detections": [[d.type, d.score, d.position.x, d.position.y, d.position.z] for d in p.detections],
        })
        m = received["markers"][key]
        result["markers"].append({
            "frame": m.markers[0].header.frame_id if m.markers else None,
            "actions": [mk.action for mk in m.markers],
            "types": [mk.type for mk in m.markers],
            "xy": [[mk.pose.position.x, mk.pose.position.y] for mk in m.markers[1:]],
            "diameter": [mk.scale.x for mk in m.markers[1:]],
        })
        q = received["poses"][key]
        result["poses"].append({
            "stamp": [q.header.stamp.sec, q.header.stamp.nanosec],
            "frame": q.header.frame_id,
            "xy": [[pose.position.x, pose.position.y] for pose in q.poses],
        })

    if args.malformed:
        good = scans[0]
        bad = {
            "shorter_than_claimed": scan_msg(good[:100], Time(sec=5, nanosec=1), angle_max=args.angle_min + (w - 1) * args.angle_increment),
            "nan_angle_min": scan_msg(good, Time(sec=5, nanosec=2), angle_min=float("nan")),
            "nan_increment": scan_msg(good, Time(sec=5, nanosec=3), angle_increment=float("nan")),
            "zero_increment": scan_msg(good, Time(sec=5, nanosec=4), angle_increment=0.0, angle_max=args.angle_min),
            "empty": scan_msg([], Time(sec=5, nanosec=5), angle_max=args.angle_min),
            "inf_angle_max": scan_msg(good, Time(sec=5, nanosec=6), angle_max=float("inf")),
            "more_than_a_turn": scan_msg(good, Time(sec=5, nanosec=7), angle_increment=0.1),
        }
        answered = {}
        for name, msg in bad.items():
            scan_writer.write(msg)
            time.sleep(0.2)
            drain()
            key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
            answered[name] = key in received["people"]
        # A million beams over a full turn: a valid (huge) scan.
        million = np.full(1_000_000, 5.0, dtype=np.float32)
        big = scan_msg(million, Time(sec=6, nanosec=1), angle_min=-math.pi, angle_increment=2 * math.pi / 1_000_000)
        scan_writer.write(big)
        time.sleep(2.0)
        drain()
        answered["million_beams"] = (6, 1) in received["people"]
        alive = node.poll() is None
        after = send_and_wait(scan_msg(good, Time(sec=7, nanosec=1)), 20.0)
        result["malformed_answered"] = answered
        result["alive_after_malformed"] = alive and node.poll() is None
        result["answers_after_malformed"] = after

    node.send_signal(signal.SIGINT)
    try:
        result["node_exit"] = node.wait(timeout=15)
    except subprocess.TimeoutExpired:
        node.kill()
        result["node_exit"] = "killed after 15 s"
    with open(args.out, "w") as f:
        json.dump(result, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
