"""Shared helpers for the frog-ros tests against real ROS 2 peers
(Cyclone DDS, rosbags, mcap-ros2-support)."""

from __future__ import annotations

import os
import pathlib
import subprocess

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[4]


def _binary(env: str, name: str) -> pathlib.Path:
    path = pathlib.Path(os.environ.get(env) or ROOT / "target" / "debug" / name)
    if not path.is_file():
        pytest.fail(f"{path} not found: build it (scripts/test.sh sets {env})")
    return path


@pytest.fixture(scope="session")
def frog_ros() -> pathlib.Path:
    return _binary("FROG_ROS", "frog-ros")


@pytest.fixture(scope="session")
def frog_eval() -> pathlib.Path:
    return _binary("FROG_EVAL", "frog-eval")


def run(*cmd, **kw) -> subprocess.CompletedProcess:
    """Runs a command, failing the test with its output when it fails."""
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    if p.returncode != 0:
        pytest.fail(f"{' '.join(map(str, cmd))} exited {p.returncode}:\n{p.stdout}\n{p.stderr}")
    return p


@pytest.fixture(scope="session")
def sim_dataset(tmp_path_factory, frog_eval) -> pathlib.Path:
    """A small simulated FROG dataset (people in view)."""
    out = tmp_path_factory.mktemp("sim") / "sim.h5"
    run(frog_eval, "sim", "--scans", "120", "--seed", "2024", "--scene-length", "30", "--out", out, "-q")
    return out


def npz_per_scan(path) -> list[np.ndarray]:
    """Detections of a benchmark .npz, one (k, 3) array per scan."""
    z = np.load(path)
    people = z["people"].reshape(-1, 3)
    return [people[i:i + n] for i, n in zip(z["idxs"], z["nums"])]
