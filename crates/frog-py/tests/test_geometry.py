import math

import numpy as np
import pytest

import frog_py
import reference


def test_known_sensors_and_overrides():
    g = frog_py.ScanGeometry()
    assert (g.num_beams, g.near, g.far, g.person_radius) == (720, 0.2, 10.0, 0.4)
    assert g.fov == pytest.approx(math.pi)
    d = frog_py.ScanGeometry(450)
    assert (d.far, d.person_radius) == (15.0, 0.35)
    assert frog_py.ScanGeometry(720, far=8.0).far == 8.0
    with pytest.raises(ValueError, match="no known sensor has 600 beams"):
        frog_py.ScanGeometry(600)
    custom = frog_py.ScanGeometry(600, fov=3.0, near=0.1, far=5.0, person_radius=0.3)
    assert custom.angle_increment == pytest.approx(3.0 / 600)


def test_laser_scan_fov_is_count_times_increment():
    g = frog_py.ScanGeometry.from_laser_scan(-1.5, 0.01, 300, 0.1, 12.0)
    assert g.fov == pytest.approx(300 * np.float32(0.01), rel=1e-9)
    assert g.angle_min == pytest.approx(np.float32(-1.5))


def test_beam_angles_and_points():
    g = frog_py.ScanGeometry()
    np.testing.assert_allclose(g.beam_angles(), reference.beam_angles(), rtol=0, atol=1e-15)
    ranges = np.full(720, 2.0, np.float32)
    ranges[5] = np.nan
    pts = g.to_points(ranges)
    assert pts.shape == (720, 2) and pts.dtype == np.float32
    assert np.isnan(pts[5]).all()
    np.testing.assert_allclose(np.hypot(pts[:5, 0], pts[:5, 1]), 2.0, rtol=1e-6)


def test_normalize_matches_numpy_including_nan_and_inf():
    rng = np.random.default_rng(1)
    scans = rng.uniform(-1, 30, size=(8, 720)).astype(np.float32)
    scans[0, :4] = [np.nan, np.inf, -np.inf, 0.0]
    out = frog_py.normalize(scans)
    assert out.dtype == np.float32 and out.shape == scans.shape
    np.testing.assert_array_equal(out, reference.normalize(scans))
    assert out[0, 0] == out[0, 2] == pytest.approx(1 - 0.2 / 10)  # NaN, -inf -> near
    assert out[0, 1] == 0.0  # +inf -> far
    # One scan, DROW width, strided input.
    drow = rng.uniform(0, 20, size=(2, 900)).astype(np.float32)[:, ::2]
    np.testing.assert_array_equal(frog_py.normalize(drow), reference.normalize(drow, 0.2, 15.0))
    np.testing.assert_array_equal(frog_py.normalize(scans[3]), reference.normalize(scans[3]))


def test_custom_geometry_drives_grid_and_peaks():
    g = frog_py.ScanGeometry(360, fov=math.pi, near=0.1, far=6.0, person_radius=0.3)
    grid = frog_py.AnchorGrid(g)
    ref = reference.Grid(num_beams=360, fov=math.pi, near=0.1, far=6.0, radius=0.3)
    assert grid.shape == (60, ref.A, 3) and grid.geometry == g
    people = np.array([[2.0, 0.5]], np.float32)
    np.testing.assert_array_equal(grid.encode([people])[0, ..., 0], ref.encode(people)[..., 0])
    ranges = np.full(360, 5.0, np.float32)
    ranges[170:176] = 2.0
    conf = np.zeros(360, np.float32)
    conf[170:176] = [0.2, 0.6, 0.9, 0.9, 0.6, 0.2]
    det, _, _ = frog_py.peaks(ranges, conf, g)
    expected = reference.lfe_peaks(ranges, conf, num_beams=360, fov=math.pi, near=0.1, far=6.0, radius=0.3)
    np.testing.assert_allclose(det, expected, atol=1e-6)
    assert len(det) == 1
