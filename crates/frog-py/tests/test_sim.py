"""frog_py.simulate and frog_py.segmentation_labels: the same arrays as a
file, deterministic, annotations that evaluate perfectly against
themselves, labels equal to a numpy version of the rule."""

import math
import os
from pathlib import Path

import numpy as np
import pytest

import frog_py


def frog_eval_binary():
    """The CLI: scripts/test.sh points FROG_EVAL at the binary it built;
    by hand, the repository's debug build."""
    binary = os.environ.get("FROG_EVAL") or str(Path(__file__).resolve().parents[3] / "target" / "debug" / "frog-eval")
    if not os.path.exists(binary):
        pytest.skip("no frog-eval binary (scripts/test.sh builds it and sets FROG_EVAL)")
    return binary


def labels_numpy(scans, circles, idx, num, num_beams, fov):
    """A beam is a person beam when its point lies inside one of its scan's circles."""
    angles = -fov / 2 + np.arange(num_beams) * (fov / num_beams)
    out = np.zeros(scans.shape, np.uint8)
    for s in range(len(scans)):
        r = scans[s].astype(np.float64)
        with np.errstate(invalid="ignore"):
            px = (r * np.cos(angles)).astype(np.float32).astype(np.float64)
            py = (r * np.sin(angles)).astype(np.float32).astype(np.float64)
        for c in circles[int(idx[s]) : int(idx[s]) + int(num[s])]:
            x, y, rad = (float(v) for v in c[:3])
            inside = (px - x) ** 2 + (py - y) ** 2 <= rad * rad
            out[s] |= (np.isfinite(r) & inside).astype(np.uint8)
    return out


def test_simulate_matches_the_file_layout_and_is_deterministic():
    a = frog_py.simulate(300, seed=4)
    assert set(a) == {"scans", "timestamps", "circles", "circle_idx", "circle_num", "split", "geometry", "settings"}
    assert a["geometry"].num_beams == 720 and a["settings"] is None
    assert a["scans"].shape == (300, 720) and a["scans"].dtype == np.float32
    assert a["circles"].shape[1] == 6 and a["circles"].dtype == np.float32
    assert a["circle_idx"].dtype == a["circle_num"].dtype == np.uint32 and a["split"].dtype == np.uint8
    assert int(a["circle_num"].sum()) == len(a["circles"]) > 100
    assert np.all(np.diff(a["timestamps"]) > 0)
    b = frog_py.simulate(300, seed=4)
    for k in a:
        if k not in ("geometry", "settings"):
            np.testing.assert_array_equal(a[k], b[k])
    assert not np.array_equal(a["scans"], frog_py.simulate(300, seed=5)["scans"])
    # No scene of one seed is a scene of another (the reviewer's collision).
    c = frog_py.simulate(50, seed=8277579107298391813)
    assert not np.array_equal(frog_py.simulate(100, seed=0)["scans"][50:], c["scans"])


@pytest.mark.parametrize("geometry", [frog_py.ScanGeometry(450), frog_py.ScanGeometry.from_laser_scan(0.0, 2 * math.pi / 360, 360, 0.15, 12.0)])
def test_any_geometry_end_to_end(geometry):
    d = frog_py.simulate(200, seed=1, geometry=geometry)
    assert d["scans"].shape == (200, geometry.num_beams)
    # The annotations as perfect detections: AP 1 under both protocols.
    det = np.concatenate([np.ones((len(d["circles"]), 1), np.float32), d["circles"][:, :2]], axis=1)
    for protocol in ["frog", "drow"]:
        out = frog_py.evaluate(d["circles"], d["circle_idx"], d["circle_num"], det, d["circle_idx"], d["circle_num"],
                               protocol=protocol, max_range=float("inf"))
        assert out["ap"][-1] == pytest.approx(1.0)
    # The grid encodes them.
    grid = frog_py.AnchorGrid(geometry)
    targets = grid.encode(d["circles"], d["circle_idx"], d["circle_num"])
    assert targets[..., 0].sum() >= len(d["circles"])


def test_segmentation_labels_follow_the_rule():
    d = frog_py.simulate(100, seed=9)
    labels = frog_py.segmentation_labels(d["scans"], d["circles"], d["circle_idx"], d["circle_num"])
    assert labels.shape == d["scans"].shape and labels.dtype == np.uint8
    want = labels_numpy(d["scans"], d["circles"], d["circle_idx"], d["circle_num"], 720, math.pi)
    np.testing.assert_array_equal(labels, want)
    assert labels.sum() >= 3 * len(d["circles"]) * 0.5


def test_touching_legs_make_people_narrower():
    """A share of 1: narrower people (circle radius = half the distance
    between the legs + leg radius, and touching legs have no gap). (That a
    share of 0 draws the scenes of earlier releases is pinned by the
    generator's hash in crates/frog-core/tests/sim_properties.rs.)"""
    base = frog_py.simulate(600, seed=11, scene_length=20)
    touching = frog_py.simulate(600, seed=11, scene_length=20, touching_legs=1.0)
    assert len(touching["circles"]) > 100
    assert np.median(touching["circles"][:, 2]) < np.median(base["circles"][:, 2]) - 0.03


def test_blob_people_are_one_circle_from_the_python_side_too():
    """A share of 1: every annotated person is a blob, whose circle is the
    blob (0.12-0.25 m) at its centre; frog_core's tests check the rest."""
    blobs = frog_py.simulate(600, seed=12, scene_length=20, blob_people=1.0)
    r = blobs["circles"][:, 2]
    assert len(r) > 100 and r.min() >= 0.12 - 1e-6 and r.max() <= 0.25 + 1e-6
    base = frog_py.simulate(600, seed=12, scene_length=20)
    assert not np.array_equal(base["scans"], blobs["scans"])


def test_simulate_and_labels_reject_bad_arguments():
    with pytest.raises(ValueError, match="expected 1 to 10000000 scans"):
        frog_py.simulate(0)
    with pytest.raises(ValueError, match="val_fraction"):
        frog_py.simulate(10, val_fraction=2.0)
    with pytest.raises(ValueError, match="scene_length"):
        frog_py.simulate(10, scene_length=0)
    for share in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match="touching_legs"):
            frog_py.simulate(10, touching_legs=share)
        with pytest.raises(ValueError, match="blob_people"):
            frog_py.simulate(10, blob_people=share)
    huge = frog_py.ScanGeometry(16_777_216, fov=2 * math.pi, near=0.1, far=10.0, person_radius=0.4)
    with pytest.raises(ValueError, match="exceed 1073741824 ranges"):
        frog_py.simulate(100_000, geometry=huge)
    d = frog_py.simulate(5)
    with pytest.raises(ValueError, match="describe 5 scans but `scans` has 4"):
        frog_py.segmentation_labels(d["scans"][:4], d["circles"], d["circle_idx"], d["circle_num"])


def test_frog_eval_sim_files_read_in_h5py_and_frog_py(tmp_path):
    """The CLI's files (scripts/test.sh points FROG_EVAL at the binary it built)."""
    import os
    import subprocess

    import h5py

    binary = frog_eval_binary()
    out = tmp_path / "sim.h5"
    subprocess.run([binary, "sim", "--scans", "150", "--out", str(out), "--seed", "3", "-q"], check=True)
    with h5py.File(out, "r") as f:
        assert f["scans"].shape == (150, 720) and f["scans"].compression == "gzip"
        assert f["circles"].shape[1] == 6 and f["split"].dtype == np.uint8
        settings = __import__("json").loads(f.attrs["settings"])
        assert settings["seed"] == 3 and settings["geometry"]["num_beams"] == 720
        h5 = {k: f[k][()] for k in ["scans", "circles", "circle_idx", "circle_num", "timestamps", "split"]}
    data = frog_py.read_dataset(out)
    for k, v in h5.items():
        np.testing.assert_array_equal(data[k], v)
    # A sensor record that is there but wrong is an error naming the field,
    # not "no geometry" (callers would then guess the sensor from the width).
    for change, needle in (({"near": "0.2"}, 'geometry.near is "0.2"'), ({"num_beams": 720.5}, "geometry.num_beams"),
                           ({"far": float("nan")}, "not valid JSON")):
        with h5py.File(out, "r+") as f:
            settings = __import__("json").loads(f.attrs["settings"])
            settings["geometry"].update(change)
            f.attrs["settings"] = __import__("json").dumps(settings)
        with pytest.raises(ValueError, match="sim.h5.*" + __import__("re").escape(needle)):
            frog_py.read_dataset(out)
    with h5py.File(out, "r+") as f:
        f.attrs["settings"] = __import__("json").dumps({"geometry": {**settings["geometry"], "near": 0.2, "far": 10.0, "num_beams": 360}})
    with pytest.raises(ValueError, match="sim.h5: its settings record a sensor of 360 beams but its scans have 720"):
        frog_py.read_dataset(out)


def test_segmentation_labels_refuse_bad_circles():
    d = frog_py.simulate(20, seed=1)
    for bad in [np.nan, np.inf, -1.0]:
        c = d["circles"].copy()
        if len(c) == 0:
            continue
        c[0, 2] = bad
        with pytest.raises(ValueError, match="row 0"):
            frog_py.segmentation_labels(d["scans"], c, d["circle_idx"], d["circle_num"])
    c = d["circles"].copy()
    c[0, 0] = np.nan
    with pytest.raises(ValueError, match="finite centre"):
        frog_py.segmentation_labels(d["scans"], c, d["circle_idx"], d["circle_num"])


def test_files_and_simulations_carry_their_sensor(tmp_path):
    import subprocess

    g = frog_py.ScanGeometry(720, fov=2 * np.pi, near=0.1, far=8.0, person_radius=0.4)
    d = frog_py.simulate(30, seed=2, geometry=g)
    assert d["geometry"].fov == pytest.approx(2 * np.pi) and d["settings"] is None
    out = tmp_path / "wide.h5"
    subprocess.run([frog_eval_binary(), "sim", "--scans", "30", "--geometry", "720,360,0.1,8", "-q", "--out", str(out)], check=True)
    r = frog_py.read_dataset(out)
    assert r["geometry"].fov == pytest.approx(2 * np.pi) and r["geometry"].far == 8.0
    assert '"generator_revision"' in r["settings"]
    import json

    assert json.loads(r["settings"])["touching_legs"] == 0.0
    touch = tmp_path / "touch.h5"
    subprocess.run([frog_eval_binary(), "sim", "--scans", "30", "--geometry", "720,360,0.1,8", "-q", "--touching-legs", "0.5", "--out", str(touch)], check=True)
    t = frog_py.read_dataset(touch)
    assert json.loads(t["settings"])["touching_legs"] == 0.5
    assert json.loads(r["settings"])["blob_people"] == 0.0
    blob = tmp_path / "blob.h5"
    subprocess.run([frog_eval_binary(), "sim", "--scans", "300", "--scene-length", "10", "-q", "--blob-people", "1", "--out", str(blob)], check=True)
    b = frog_py.read_dataset(blob)
    assert json.loads(b["settings"])["blob_people"] == 1.0 and len(b["circles"]) > 50 and b["circles"][:, 2].max() <= 0.25 + 1e-6
    bad = subprocess.run([frog_eval_binary(), "sim", "--scans", "3", "-q", "--blob-people", "-0.5", "--out", str(tmp_path / "x.h5")],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "--blob-people -0.5: expected a share of people in [0, 1]" in bad.stderr
    assert not np.array_equal(t["circles"], r["circles"])
    # With the recorded geometry the labels are right; guessing FROG's from
    # the width would not be.
    right = frog_py.segmentation_labels(r["scans"], r["circles"], r["circle_idx"], r["circle_num"], r["geometry"])
    guess = frog_py.segmentation_labels(r["scans"], r["circles"], r["circle_idx"], r["circle_num"])
    assert right.sum() > guess.sum()
