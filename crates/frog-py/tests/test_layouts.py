"""Every array argument gives the same numbers whatever its memory layout:
C order, Fortran order, transposed and strided views (read in logical order,
copied when they are not C-contiguous)."""

import math

import h5py
import numpy as np
import pytest

import frog_py


def layouts(a):
    """The same logical array in other memory layouts."""
    yield np.asfortranarray(a)
    yield np.ascontiguousarray(a.T).T  # a transposed view
    wide = np.zeros(a.shape[:-1] + (a.shape[-1] * 2,), a.dtype)
    wide[..., ::2] = a
    yield wide[..., ::2]  # strided
    if a.ndim >= 2:
        yield np.asfortranarray(a)[::1]


def test_layouts_are_what_they_claim():
    a = np.arange(12, dtype=np.float32).reshape(3, 4)
    for b in layouts(a):
        np.testing.assert_array_equal(b, a)
    assert not np.asfortranarray(a).flags.c_contiguous


def test_normalize_any_layout():
    rng = np.random.default_rng(0)
    scans = rng.uniform(0, 12, (3, 720)).astype(np.float32)
    want = frog_py.normalize(scans)
    for s in layouts(scans):
        np.testing.assert_array_equal(frog_py.normalize(s), want)


def test_peaks_any_layout():
    rng = np.random.default_rng(1)
    ranges = rng.uniform(1, 8, (4, 720)).astype(np.float32)
    conf = np.zeros((4, 720), np.float32)
    for b in range(4):
        for c in rng.integers(10, 700, 3):
            conf[b, c - 3 : c + 4] = [0.1, 0.4, 0.7, 0.9, 0.7, 0.4, 0.1]
    want = frog_py.peaks(ranges, conf)
    assert len(want[0]) > 0
    for r, c in zip(layouts(ranges), layouts(conf)):
        for got, w in zip(frog_py.peaks(r, c), want):
            np.testing.assert_array_equal(got, w)


def test_grid_any_layout():
    grid = frog_py.AnchorGrid()
    people = np.array([[2.0, 0.5], [5.0, -1.0], [7.0, 3.0]], np.float32)
    want = grid.encode([people])
    for p in layouts(people):
        np.testing.assert_array_equal(grid.encode([p]), want)
        np.testing.assert_array_equal(grid.encode(p, np.array([0]), np.array([3])), want)
    out = want.copy()
    out[..., 0] *= 0.9
    decoded = grid.decode(out)
    assert decoded[2][0] == 3
    for o in layouts(out):
        for got, w in zip(grid.decode(o), decoded):
            np.testing.assert_array_equal(got, w)


def test_evaluate_and_evaluator_any_layout():
    rng = np.random.default_rng(2)
    gt = rng.uniform(-5, 5, (40, 2)).astype(np.float32)
    det = np.concatenate([rng.uniform(0.01, 1, (60, 1)), rng.uniform(-5, 5, (60, 2))], axis=1).astype(np.float32)
    gi, gn = np.arange(0, 40, 4), np.full(10, 4)
    di, dn = np.arange(0, 60, 6), np.full(10, 6)
    want = frog_py.evaluate(gt, gi, gn, det, di, dn)
    assert want["ap"][-1] > 0
    for g, d in zip(layouts(gt), layouts(det)):
        got = frog_py.evaluate(g, gi, gn, d, di, dn)
        np.testing.assert_array_equal(got["ap"], want["ap"])
        ev = frog_py.Evaluator()
        ev.add(g, gi, gn, d, di, dn)
        np.testing.assert_array_equal(ev.compute()["ap"], want["ap"])
        ev = frog_py.Evaluator()
        for s in range(10):
            ev.add_scan(np.asfortranarray(gt[4 * s : 4 * s + 4]), np.asfortranarray(det[6 * s : 6 * s + 6]))
        np.testing.assert_array_equal(ev.compute()["ap"], want["ap"])
    # Fortran-ordered index arrays (1-D views with a stride) too.
    got = frog_py.evaluate(gt, np.stack([gi, gi], 1)[:, 0], gn, det, di, dn)
    np.testing.assert_array_equal(got["ap"], want["ap"])


def test_to_points_any_layout():
    g = frog_py.ScanGeometry()
    r = np.linspace(1, 5, 720).astype(np.float32)
    want = g.to_points(r)
    np.testing.assert_array_equal(g.to_points(np.stack([r, r], 1)[:, 1]), want)


def test_geometry_is_at_most_one_turn():
    with pytest.raises(ValueError, match="more than one turn"):
        frog_py.ScanGeometry(720, fov=7.0)
    with pytest.raises(ValueError, match="more than one turn"):
        frog_py.ScanGeometry(720, fov=1e300)
    with pytest.raises(ValueError, match="beyond"):
        frog_py.ScanGeometry.from_laser_scan(1e6, 0.01, 100, 0.1, 10.0)
    full = frog_py.ScanGeometry(360, fov=2 * math.pi, near=0.1, far=8.0, person_radius=0.4)
    assert full.fov == pytest.approx(2 * math.pi)
    # A driver that repeats the first beam's direction at the end.
    frog_py.ScanGeometry.from_laser_scan(-math.pi, 2 * math.pi / 359, 360, 0.1, 8.0)


def test_read_dataset_keeps_empty_rows(tmp_path):
    path = tmp_path / "empty_rows.h5"
    with h5py.File(path, "w") as f:
        f["scans"] = np.zeros((50, 0), np.float32)
        f["timestamps"] = np.arange(50, dtype=np.float64)
        f["circles"] = np.zeros((0, 6), np.float32)
        f["circle_idx"] = np.zeros(50, np.uint32)
        f["circle_num"] = np.zeros(50, np.uint32)
    data = frog_py.read_dataset(path)
    assert data["scans"].shape == (50, 0)
    assert data["circle_idx"].shape == (50,)
