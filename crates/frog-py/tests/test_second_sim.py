"""The second scene generator (training/frog_train/second_sim.py, numpy
only): exact ray casting, annotations that follow its rule, any scanner,
and the shipped models still finding people in its scenes (floors well
under what models/README.md reports)."""

import sys
from pathlib import Path

import numpy as np
import pytest

import frog_py

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "training"))

from frog_train import second_sim  # noqa: E402


def test_rays_hit_circles_and_segments_where_geometry_says():
    angles = np.array([0.0, 0.3, -0.3, np.pi / 2, np.pi])
    t = second_sim.ray_circles(angles, np.array([[2.0, 0.0, 0.1], [0.0, 0.0, 0.5]]))
    assert t[0, 0] == pytest.approx(1.9)
    # 0.3 rad misses a 0.1 m circle at 2 m; the origin inside a circle sees nothing of it.
    assert np.isinf(t[1:, 0]).all() and np.isinf(t[:, 1]).all()
    off_axis = second_sim.ray_circles(np.array([np.arctan2(0.05, 2.0)]), np.array([[2.0, 0.0, 0.1]]))[0, 0]
    # Brute force: the first point of the beam inside the circle.
    s = np.linspace(1.8, 2.0, 200_001)
    inside = np.hypot(s * np.cos(np.arctan2(0.05, 2.0)) - 2.0, s * np.sin(np.arctan2(0.05, 2.0))) <= 0.1
    assert off_axis == pytest.approx(s[np.argmax(inside)], abs=2e-6)
    wall = second_sim.ray_segments(angles, np.array([[3.0, -5.0, 3.0, 5.0]]))[:, 0]
    np.testing.assert_allclose(wall[:3], 3.0 / np.cos(angles[:3]))
    assert np.isinf(wall[3:]).all()  # parallel, and behind the sensor
    short = second_sim.ray_segments(np.array([0.0, 0.5]), np.array([[3.0, -0.5, 3.0, 0.5]]))[:, 0]
    assert short[0] == pytest.approx(3.0) and np.isinf(short[1])  # past the segment's end


def test_scenes_are_deterministic_and_annotations_follow_the_rule():
    d = second_sim.simulate(120, seed=5)
    again = second_sim.simulate(120, seed=5)
    for key in d:
        np.testing.assert_array_equal(d[key], again[key])
    assert not np.array_equal(d["scans"], second_sim.simulate(120, seed=6)["scans"])
    geometry = frog_py.AnchorGrid().geometry
    assert d["scans"].shape == (120, 720) and d["scans"].dtype == np.float32
    finite = d["scans"][np.isfinite(d["scans"])]
    assert finite.min() >= geometry.near and finite.max() <= geometry.far
    assert np.isnan(d["scans"]).sum() + np.isinf(d["scans"]).sum() > 0
    c, idx, num = d["circles"], d["circle_idx"].astype(int), d["circle_num"].astype(int)
    assert c.shape == (int(num.sum()), 6) and np.array_equal(idx, np.concatenate([[0], np.cumsum(num)[:-1]]))
    assert num.sum() > 120 and (num == 0).any()
    np.testing.assert_allclose(c[:, 3], np.hypot(c[:, 0], c[:, 1]), rtol=1e-6)
    np.testing.assert_allclose(c[:, 4], np.arctan2(c[:, 1], c[:, 0]), atol=1e-6)
    assert (c[:, 3] <= geometry.far).all() and (c[:, 2] == np.float32(geometry.person_radius)).all()
    angles = geometry.beam_angles()
    for i in range(120):
        r = d["scans"][i].astype(np.float64)
        ok = np.isfinite(r)
        px, py = r[ok] * np.cos(angles[ok]), r[ok] * np.sin(angles[ok])
        for row in c[idx[i] : idx[i] + num[i]]:
            # Legs (or the blob) lie within 0.3 m of the centre, noise aside.
            assert np.count_nonzero(np.hypot(px - row[0], py - row[1]) < 0.4) >= 3, (i, row)


def test_other_scanners_get_their_own_beams():
    geometry = frog_py.ScanGeometry.from_laser_scan(-np.pi, 2 * np.pi / 360, 360, 0.15, 12.0)
    d = second_sim.simulate(20, seed=2, geometry=geometry)
    assert d["scans"].shape == (20, 360)
    behind = np.abs(d["circles"][:, 4]) > np.pi / 2
    assert behind.any() and (d["circles"][:, 3] <= 12.0).all()


def test_bad_requests_are_refused():
    with pytest.raises(ValueError, match="n 0"):
        second_sim.simulate(0)


@pytest.mark.parametrize("name,floor", [("lfe-ppn.onnx", 0.45), ("lfe-peaks.onnx", 0.6)])
def test_shipped_models_find_people_in_the_second_simulators_scenes(name, floor):
    d = second_sim.simulate(300, seed=77)
    det = frog_py.Detector(ROOT / "models" / name, score_threshold=0.01)
    result = frog_py.evaluate(np.ascontiguousarray(d["circles"][:, :2]), d["circle_idx"], d["circle_num"], *det.detect(d["scans"]))
    legs = frog_py.evaluate(np.ascontiguousarray(d["circles"][:, :2]), d["circle_idx"], d["circle_num"], *frog_py.legs(d["scans"]))
    assert result["mean"]["ap"] >= floor, (name, result["mean"], legs["mean"])
