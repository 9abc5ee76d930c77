"""Helpers for the frog-ros tests against real ROS 2 peers (a module of
its own: crates/frog-py/tests has a conftest too, and both run in one
pytest session)."""

from __future__ import annotations

import pathlib
import subprocess

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[4]


def run(*cmd, **kw) -> subprocess.CompletedProcess:
    """Runs a command, failing the test with its output when it fails."""
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    if p.returncode != 0:
        pytest.fail(f"{' '.join(map(str, cmd))} exited {p.returncode}:\n{p.stdout}\n{p.stderr}")
    return p


def npz_per_scan(path) -> list[np.ndarray]:
    """Detections of a benchmark .npz, one (k, 3) array per scan."""
    z = np.load(path)
    people = z["people"].reshape(-1, 3)
    return [people[i:i + n] for i, n in zip(z["idxs"], z["nums"])]
