"""The node against a real ROS 2 middleware: Cyclone DDS (PyPI
``cyclonedds``) publishes LaserScans and subscribes to every output, inside
a private network namespace that has only loopback (no DDS traffic ever
leaves this machine). Skipped, with a message, where ``unshare --net``
does not work."""

from __future__ import annotations

import json
import math
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest

from frog_ros_helpers import npz_per_scan, run

HERE = pathlib.Path(__file__).resolve().parent
NETNS = "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo && "
CYCLONE = (
    '<CycloneDDS><Domain id="any"><General><Interfaces><NetworkInterface name="lo" multicast="true"/>'
    "</Interfaces><AllowMulticast>true</AllowMulticast></General></Domain></CycloneDDS>"
)


def _netns_works() -> bool:
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return False
    p = subprocess.run(["unshare", "--net", "sh", "-c", NETNS + "true"], capture_output=True)
    return p.returncode == 0


pytestmark = pytest.mark.skipif(
    not _netns_works(),
    reason="needs `unshare --net` (a private loopback-only network namespace) so DDS stays off the network",
)


def in_netns(args: list, timeout: float, extra_env: dict | None = None) -> subprocess.CompletedProcess:
    """Runs `args` inside a fresh loopback-only network namespace."""
    cmd = NETNS + " ".join(_quote(a) for a in args) + " && ip -br addr"
    env = {"CYCLONEDDS_URI": CYCLONE, "PATH": "/usr/sbin:/usr/bin:/sbin:/bin", "ROS_DISTRO": "jazzy"}
    import os

    env.update({k: v for k, v in os.environ.items() if k in ("ORT_DYLIB_PATH", "VIRTUAL_ENV", "FROG_MODELS", "HOME")})
    env.update(extra_env or {})
    p = subprocess.run(["unshare", "--net", "sh", "-c", cmd], capture_output=True, text=True, env=env, timeout=timeout)
    if p.returncode != 0:
        pytest.fail(f"netns run exited {p.returncode}:\n{p.stdout}\n{p.stderr}")
    # The namespace had loopback only.
    interfaces = [l.split()[0] for l in p.stdout.strip().splitlines() if l.strip()]
    assert interfaces[-1:] == ["lo"], p.stdout
    return p


def _quote(a) -> str:
    import shlex

    return shlex.quote(str(a))


def _geometry(dataset):
    import h5py

    with h5py.File(dataset, "r") as f:
        w = f["scans"].shape[1]
    assert w == 720
    fov = math.pi
    return -fov / 2, fov / w


def test_cyclone_peer_gets_the_detections_of_detect(tmp_path, frog_ros, sim_dataset):
    scans = 40
    angle_min, inc = _geometry(sim_dataset)
    out = tmp_path / "peer.json"
    in_netns(
        [sys.executable, HERE / "dds_peer.py", "--node-exe", frog_ros, "--dataset", sim_dataset,
         "--out", out, "--scans", scans, "--angle-min", angle_min, "--angle-increment", inc],
        timeout=300,
    )
    got = json.loads(out.read_text())
    run(frog_ros, "detect", "--dataset", sim_dataset, "--out", tmp_path / "d.npz", "--score-threshold", "0.01", "--batch", "1", "-q")
    want = npz_per_scan(tmp_path / "d.npz")[:scans]
    assert got["node_exit"] == 0, "the node must shut down cleanly on SIGINT"
    total = 0
    for i, (people, markers, poses) in enumerate(zip(got["people"], got["markers"], got["poses"])):
        assert people["stamp"] == got["stamps"][i] == poses["stamp"]
        assert people["frame"] == "laser_front" == poses["frame"] == markers["frame"]
        d = np.array(people["detections"], dtype=np.float64).reshape(-1, 5)
        w = want[i]
        assert len(d) == len(w), f"scan {i}: {len(d)} detections over DDS, {len(w)} from detect"
        total += len(d)
        assert np.all(d[:, 0] == 0) and np.all(d[:, 4] == 0)
        # Same bits: float32 scores and positions carried as float32/float64.
        np.testing.assert_array_equal(d[:, 1].astype(np.float32), w[:, 0])
        np.testing.assert_array_equal(d[:, 2].astype(np.float32), w[:, 1])
        np.testing.assert_array_equal(d[:, 3].astype(np.float32), w[:, 2])
        assert markers["actions"][0] == 3 and all(a == 0 for a in markers["actions"][1:])
        assert all(t == 3 for t in markers["types"][1:])
        assert len(markers["xy"]) == len(w) == len(poses["xy"])
        np.testing.assert_array_equal(np.array(poses["xy"]).reshape(-1, 2).astype(np.float32), w[:, 1:])
        assert all(abs(dm - 0.8) < 1e-9 for dm in markers["diameter"])
    import h5py

    with h5py.File(sim_dataset, "r") as f:
        people = int(np.asarray(f["circle_num"][:scans]).sum())
    assert people > 20 and total > 20, f"the scans should hold people: {people} annotated, {total} detections"


def test_malformed_scans_never_kill_the_node(tmp_path, frog_ros, sim_dataset):
    angle_min, inc = _geometry(sim_dataset)
    out = tmp_path / "peer.json"
    in_netns(
        [sys.executable, HERE / "dds_peer.py", "--node-exe", frog_ros, "--dataset", sim_dataset,
         "--out", out, "--scans", 3, "--angle-min", angle_min, "--angle-increment", inc, "--malformed"],
        timeout=300,
    )
    got = json.loads(out.read_text())
    answered = got["malformed_answered"]
    for cause in ("shorter_than_claimed", "nan_angle_min", "nan_increment", "zero_increment",
                  "empty", "inf_angle_max", "more_than_a_turn"):
        assert answered[cause] is False, f"{cause}: an unusable scan must be skipped, not answered"
    assert got["alive_after_malformed"], "the node died on malformed input"
    assert got["answers_after_malformed"], "the node stopped answering after malformed input"
    assert got["node_exit"] == 0


def test_latency_times_every_scan_through_a_running_node(frog_ros):
    """`frog-ros latency`: a node of its own gets scans through DDS at a
    fixed rate, every one answered or counted as dropped; the summary line
    reads as the issue asks, `--json` carries the same run, and
    `--node-param` reaches the node."""
    p = in_netns([frog_ros, "latency", "--scans", "300", "--rate", "100", "--json", "--node-param", "queue_size:=8"],
                 timeout=120, extra_env={"RUST_LOG": "info,rustdds=error"})
    report = json.loads([l for l in p.stdout.splitlines() if l.startswith("{")][-1])
    # The node's own counts (its shutdown line): every scan it received is
    # published, dropped or skipped; none lost on loopback.
    import re as _re

    (counts,) = _re.findall(r"shut down: (\d+) scans received, (\d+) published, (\d+) dropped, (\d+) skipped, (\d+) missed",
                            p.stderr)
    received, published, dropped, skipped, missed = map(int, counts)
    assert received == published + dropped + skipped and received >= 300, counts
    # Nobody subscribes to the markers or poses here: the node must not log
    # (ros2-client logged two errors per scan for a publisher no reader had
    # matched yet, when the node asked it for the subscription count).
    errors = [line for line in p.stderr.splitlines() if "ERROR" in line]
    assert not errors, errors[:3]
    assert missed == 0, counts
    (r,) = report["runs"]
    assert r["rate_hz"] == 100.0 and r["sent"] == 300 and r["received"] + r["dropped"] == 300
    assert r["received"] >= 290, r  # 100 Hz is far below what the node sustains
    assert 0.0 < r["median_ms"] <= r["p99_ms"] <= r["max_ms"] < 1000.0, r
    assert 90.0 <= r["achieved_hz"] <= 110.0, r
    assert report["max_rate_hz"] is None and report["node_exit_code"] == 0
    assert 0 < report["node_rss_start_kib"] <= report["node_rss_end_kib"] + 10_000
    import os
    import re

    p = in_netns([frog_ros, "latency", "--scans", "200", "--rate", "100"], timeout=120)
    line = r"median \d+\.\d\d ms, p99 \d+\.\d\d ms, max \d+\.\d\d ms, \d+ dropped of 200"
    assert re.search(line, p.stdout + p.stderr), p.stdout
    # A parameter the node refuses stops the run with the node's own message.
    refused = [frog_ros, "latency", "--scans", "10", "--node-param", "queue_size:=0"]
    env = {"PATH": "/usr/sbin:/usr/bin:/sbin:/bin", "ORT_DYLIB_PATH": os.environ.get("ORT_DYLIB_PATH", "")}
    bad = subprocess.run(["unshare", "--net", "sh", "-c", NETNS + " ".join(_quote(a) for a in refused)],
                         capture_output=True, text=True, timeout=120, env=env)
    assert bad.returncode != 0 and "queue_size" in bad.stdout + bad.stderr, (bad.stdout, bad.stderr)


class _PlayingLatency:
    """`frog-ros latency ARGS` in its own loopback-only namespace, started
    and read until it plays its measured run (`unshare` and `sh` exec it in
    place: its pid is the Popen's, and the node is its only child)."""

    def __init__(self, frog_ros, scans: int, rate: int, *extra: str):
        import os

        run = [frog_ros, "latency", "--scans", str(scans), "--rate", str(rate), *extra]
        env = {"PATH": "/usr/sbin:/usr/bin:/sbin:/bin", "RUST_LOG": "error"}
        env.update({k: v for k, v in os.environ.items() if k in ("ORT_DYLIB_PATH", "HOME")})
        self.p = subprocess.Popen(["unshare", "--net", "sh", "-c", NETNS + "exec " + " ".join(_quote(a) for a in run)],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        self.seen = []
        for line in self.p.stderr:
            self.seen.append(line)
            if f"playing {scans} scans" in line:
                break
        else:
            self.close()
            pytest.fail("latency never started playing:\n" + "".join(self.seen))

    def node(self) -> int:
        children = subprocess.run(["pgrep", "-P", str(self.p.pid)], capture_output=True, text=True).stdout.split()
        assert len(children) == 1, children
        return int(children[0])

    def finish(self, timeout: float) -> tuple[int, str, str]:
        """Exit code, stdout and all of stderr."""
        try:
            out, err = self.p.communicate(timeout=timeout)
        finally:
            self.close()
        return self.p.returncode, out, "".join(self.seen) + err

    def close(self):
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait()


def test_latency_fails_when_the_node_dies_mid_run(frog_ros):
    """A node that dies during the run is an error (exit 1, said so), not
    thousands of "dropped" scans with exit 0; the run stops early."""
    import os
    import signal
    import time

    run = _PlayingLatency(frog_ros, 20000, 800)
    time.sleep(2.0)  # well inside the 25 s run
    os.kill(run.node(), signal.SIGKILL)
    killed = time.monotonic()
    code, out, err = run.finish(timeout=60)
    took = time.monotonic() - killed
    assert code == 1, out + err
    assert "the node exited during the run" in err and "panicked" not in err, err
    # The rest of the 25 s run was not played to a dead node.
    assert took < 10.0, (took, err)


def test_the_node_answers_again_after_a_stop_and_resume(frog_ros):
    """SIGSTOP then SIGCONT (Ctrl-Z and fg) makes epoll_wait return EINTR,
    which ended rustdds 0.15.1's network loops for good: with the
    vendored patch (vendor/README.md) the node answers again within the
    run."""
    import json
    import os
    import signal
    import time

    run = _PlayingLatency(frog_ros, 3000, 100, "--json")
    time.sleep(3.0)  # the run takes 30 s
    node = run.node()
    os.kill(node, signal.SIGSTOP)
    time.sleep(0.3)
    os.kill(node, signal.SIGCONT)
    code, out, err = run.finish(timeout=120)
    assert code == 0, err
    (r,) = json.loads([l for l in out.splitlines() if l.startswith("{")][-1])["runs"]
    # Deaf after the resume, it would answer only the first ~3 s (~300).
    assert r["received"] >= 0.8 * r["sent"], r


def test_latency_interrupted_reports_the_runs_so_far_and_exits_130(frog_ros):
    """Ctrl-C mid-run: the run as far as it was sent (not 20,000 scans of
    which most "dropped"), said to be interrupted, exit 130; the node is
    stopped with it."""
    import os
    import re
    import signal
    import time

    run = _PlayingLatency(frog_ros, 20000, 800)
    time.sleep(3.0)
    node = run.node()
    os.kill(run.p.pid, signal.SIGINT)
    code, out, err = run.finish(timeout=60)
    assert code == 130, out + err
    assert "interrupted" in err, err
    (sent,) = re.findall(r"dropped of (\d+)", out)
    assert 0 < int(sent) < 20000, out
    # The node was stopped with the test (not left running).
    assert not os.path.exists(f"/proc/{node}") or open(f"/proc/{node}/stat").read().split()[2] == "Z"
