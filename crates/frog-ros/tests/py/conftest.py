"""Fixtures for the frog-ros tests against real ROS 2 peers (Cyclone DDS,
rosbags, mcap-ros2-support)."""

from __future__ import annotations

import os
import pathlib
import sys

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from frog_ros_helpers import ROOT, run  # noqa: E402


def _binary(env: str, name: str) -> pathlib.Path:
    path = pathlib.Path(os.environ.get(env) or ROOT / "target" / "debug" / name)
    if not path.is_file():
        pytest.fail(f"{path} not found: build it (scripts/test.sh sets {env})")
    return path.resolve()


@pytest.fixture(scope="session")
def frog_ros() -> pathlib.Path:
    return _binary("FROG_ROS", "frog-ros")


@pytest.fixture(scope="session")
def frog_eval() -> pathlib.Path:
    return _binary("FROG_EVAL", "frog-eval")


@pytest.fixture(scope="session")
def sim_dataset(tmp_path_factory, frog_eval) -> pathlib.Path:
    """A small simulated FROG dataset with people in view (seed 2024's
    four scenes had none: the DDS test then compared false positives only)."""
    out = tmp_path_factory.mktemp("sim") / "sim.h5"
    run(frog_eval, "sim", "--scans", "120", "--seed", "2026", "--scene-length", "30", "--out", out, "-q")
    return out
