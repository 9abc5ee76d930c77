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
    assert set(d) == set(frog_py.simulate(1))
    for key in ("scans", "timestamps", "circles", "circle_idx", "circle_num", "split"):
        np.testing.assert_array_equal(d[key], again[key])
    assert d["geometry"].num_beams == 720 and "second_sim" in d["settings"]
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


def test_annotations_follow_the_rule_in_both_directions():
    # A wall at x = 5, one person in front of it, one behind it, one
    # beyond far, one at the edge of the view with too few beams.
    angles = frog_py.AnchorGrid().geometry.beam_angles()
    segments = np.array([[5.0, -20.0, 5.0, 20.0]])
    people = np.array([[3.0, 0.0], [6.0, 1.0], [10.4, 0.5], [0.05, 3.0]])
    legs = [(3.0, 0.1, 0), (3.0, -0.1, 0), (6.0, 1.1, 1), (6.0, 0.9, 1), (10.4, 0.6, 2), (10.4, 0.4, 2), (0.02, 3.0, 3)]
    circles = np.array([(x, y, 0.06 if k < 3 else 0.008) for x, y, k in legs])
    owners = np.array([k for _, _, k in legs])
    ranges, hit = second_sim.cast(angles, segments, circles, owners)
    assert np.isfinite(ranges[np.abs(angles) < 1.3]).all()  # the wall, ahead
    assert (hit == 0).sum() >= 3 and (hit == 1).sum() == 0 and (hit == 2).sum() == 0
    front = hit == 0
    np.testing.assert_allclose(np.hypot(ranges[front] * np.cos(angles[front]) - 3.0,
                                        np.abs(ranges[front] * np.sin(angles[front])) - 0.1), 0.06, atol=1e-9)
    rows = second_sim.annotations(ranges, hit, people, 10.0, 0.4, 3)
    assert [r[:2] for r in rows] == [(3.0, 0.0)]
    assert rows[0][3] == pytest.approx(3.0) and rows[0][4] == pytest.approx(0.0)
    # Without the wall the one behind it is seen; the one beyond far never.
    ranges, hit = second_sim.cast(angles, segments[:0], circles, owners)
    got = {r[:2] for r in second_sim.annotations(ranges, hit, people, 10.0, 0.4, 3)}
    assert got == {(3.0, 0.0), (6.0, 1.0)}
    # The thin leg at the view's edge gets a beam or two: annotated only at min_beams 1.
    assert 1 <= (hit == 3).sum() < 3
    assert (0.05, 3.0) in {r[:2] for r in second_sim.annotations(ranges, hit, people, 10.0, 0.4, 1)}
    # Missed beams (no return) do not count.
    ranges[hit == 0] = np.inf
    assert (3.0, 0.0) not in {r[:2] for r in second_sim.annotations(ranges, hit, people, 10.0, 0.4, 1)}


def test_other_scanners_get_their_own_beams():
    geometry = frog_py.ScanGeometry.from_laser_scan(-np.pi, 2 * np.pi / 360, 360, 0.15, 12.0)
    d = second_sim.simulate(20, seed=2, geometry=geometry)
    assert d["scans"].shape == (20, 360)
    behind = np.abs(d["circles"][:, 4]) > np.pi / 2
    assert behind.any() and (d["circles"][:, 3] <= 12.0).all()


def test_bad_requests_are_refused():
    for bad in (0, 2.5, True, 10**7):
        with pytest.raises(ValueError, match="expected a whole number of scans"):
            second_sim.simulate(bad)
    with pytest.raises(ValueError, match="seed -1"):
        second_sim.simulate(1, seed=-1)
    with pytest.raises(ValueError, match="min_beams 0"):
        second_sim.simulate(1, min_beams=0)
    with pytest.raises(TypeError, match="geometry: expected a frog_py.ScanGeometry"):
        second_sim.simulate(1, geometry=720)
    angles, none = np.zeros(3), np.zeros((0, 4))
    for args, message in [
        ((angles[:, None], none, np.zeros((0, 3)), []), "angles: expected an array of shape"),
        ((angles, none, np.ones((1, 4)), [0]), "circles: expected an array of shape"),
        ((angles, none, np.array([[1.0, 1.0, -0.1]]), [0]), "every radius"),
        ((angles, none, np.ones((2, 3)), [0]), "owners: expected 2 integers"),
        ((angles, none, np.ones((1, 3)), [0.5]), "owners: expected 1 integers"),
    ]:
        with pytest.raises(ValueError, match=message):
            second_sim.cast(*args)
    # Owners of any integer type; -1 stays "no person" (no unsigned wrap).
    _, hit = second_sim.cast(np.array([0.0, 1.0]), none, np.array([[2.0, 0.0, 0.1]]), np.array([200], np.uint8))
    assert hit.tolist() == [200, -1]
    with pytest.raises(ValueError, match="min_beams 0"):
        second_sim.annotations(angles, np.zeros(3, int), np.zeros((1, 2)), 10.0, 0.4, 0)
    # A scanner that reaches 0.5 m still gets people (nearer than 0.6 m).
    tiny = frog_py.ScanGeometry(720, near=0.05, far=0.5)
    assert second_sim.simulate(30, seed=1, geometry=tiny)["circle_num"].sum() > 0


SCENES = second_sim.simulate(300, seed=77)


def _map(detections) -> float:
    gt = np.ascontiguousarray(SCENES["circles"][:, :2])
    return frog_py.evaluate(gt, SCENES["circle_idx"], SCENES["circle_num"], *detections)["mean"]["ap"]


def test_the_classical_baseline_finds_people_in_the_second_simulators_scenes():
    assert _map(frog_py.legs(SCENES["scans"])) >= 0.55  # models/README.md: 0.647


# Floors well under models/README.md's numbers on these 300 scans (the
# prose under its "Second simulator" table), so a broken export or
# decoder fails here.
@pytest.mark.parametrize("name,floor", [("lfe-ppn.onnx", 0.45), ("lfe-ppn-int8.onnx", 0.35), ("lfe-peaks.onnx", 0.6)])
def test_shipped_models_find_people_in_the_second_simulators_scenes(name, floor):
    det = frog_py.Detector(ROOT / "models" / name, score_threshold=0.01)
    assert _map(det.detect(SCENES["scans"])) >= floor


def test_lfe_peaks_beats_the_classical_baseline_on_the_second_simulators_scenes():
    peaks = frog_py.Detector(ROOT / "models" / "lfe-peaks.onnx", score_threshold=0.01)
    assert _map(peaks.detect(SCENES["scans"])) >= _map(frog_py.legs(SCENES["scans"])) + 0.03


def test_the_command_line_prints_the_table_and_refuses_what_it_cannot_score(capsys):
    assert second_sim.main(["--scans", "40", "--seed", "3", str(ROOT / "models" / "lfe-ppn.onnx"), "legs"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("40 scans of 720 beams")
    rows = [l.split("|")[1:-1] for l in lines[3:]]
    assert [r[0].strip() for r in rows] == [str(ROOT / "models" / "lfe-ppn.onnx"), "legs"]
    # The columns are the FROG protocol's mAP, AP at 0.3 and 0.5 m, mPeak-F1.
    d = second_sim.simulate(40, 3)
    r = frog_py.evaluate(np.ascontiguousarray(d["circles"][:, :2]), d["circle_idx"], d["circle_num"], *frog_py.legs(d["scans"]))
    assert list(r["distances"][[0, -1]]) == pytest.approx([0.3, 0.5])
    want = [r["mean"]["ap"], r["ap"][0], r["ap"][-1], r["mean"]["peak_f1"]]
    assert [float(v) for v in rows[1][1:]] == pytest.approx(want, abs=5e-4)
    for args, message in [(["--scans", "0", "legs"], "--scans 0"), (["--seed", "-1", "legs"], "--seed -1"),
                          (["--scans", "5", "--geometry", "6,60,0.2,10", "legs"], "no person annotated"),
                          (["--scans", "5", "missing.onnx"], "missing.onnx")]:
        with pytest.raises(SystemExit) as stop:
            second_sim.main(args)
        assert stop.value.code == 2
        assert message in capsys.readouterr().err
