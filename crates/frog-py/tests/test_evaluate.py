import json

import numpy as np
import pytest

import frog_py
import reference
from conftest import GOLDEN_CASES


def load_case(d):
    import h5py

    with h5py.File(d / "dataset.h5", "r") as f:
        circles = f["circles"][()]
        gt_idx, gt_num = f["circle_idx"][()], f["circle_num"][()]
    z = np.load(d / "detections.npz")
    return circles, gt_idx, gt_num, z["people"].reshape(-1, 3), z["idxs"], z["nums"]


@pytest.mark.parametrize("case", GOLDEN_CASES)
@pytest.mark.parametrize("protocol", ["frog", "drow"])
def test_golden_curves_and_metrics(golden_dir, case, protocol):
    d = golden_dir / case
    expected = json.loads((d / "expected" / "expected.json").read_text())[protocol]
    distances = sorted(float(k) for k in expected)
    out = frog_py.evaluate(*load_case(d), protocol=protocol, distances=distances)
    assert out["protocol"] == protocol
    np.testing.assert_array_equal(out["distances"], distances)
    for k, dist in enumerate(distances):
        key = f"{dist:.2f}"
        ref = np.load(d / "expected" / f"{protocol}_d{key}.npz")
        curve = out["curves"][k]
        for ours, theirs in [("recall", "R"), ("precision", "P"), ("threshold", "T")]:
            assert curve[ours].dtype == np.float32
            if protocol == "frog":  # bit for bit
                np.testing.assert_array_equal(curve[ours].view(np.uint32), ref[theirs].view(np.uint32), err_msg=f"{key} {ours}")
            else:
                np.testing.assert_allclose(curve[ours], ref[theirs], rtol=0, atol=1e-6, err_msg=f"{key} {ours}")
        m = expected[key]
        for ours, theirs in [("ap", "ap101"), ("ap11", "ap11"), ("auc", "auc"), ("peak_f1", "peak_f1"), ("peak_f1_threshold", "peak_f1_threshold"), ("eer", "eer")]:
            assert out[ours][k] == pytest.approx(m[theirs], abs=1e-6), f"{key} {ours}"
    if protocol == "frog":
        mean = json.loads((d / "expected" / "expected.json").read_text())["frog_mean"]
        for ours, theirs in [("ap", "ap101"), ("peak_f1", "peak_f1"), ("eer", "eer")]:
            assert out["mean"][ours] == pytest.approx(mean[theirs], abs=1e-6)


@pytest.mark.parametrize("case", GOLDEN_CASES)
def test_numpy_references_reproduce_golden(golden_dir, case):
    """The oracles used by bench.py are themselves right."""
    d = golden_dir / case
    gt, gi, gn, det, di, dn = load_case(d)
    gt = gt[:, :2].copy()
    fast = reference.frog_curve_numpy(gt, gi, gn, det, di, dn, [0.3, 0.5])
    for curve, dist in zip(fast, ["0.30", "0.50"]):
        ref = np.load(d / "expected" / f"frog_d{dist}.npz")
        for got, key in zip(curve, "RPT"):
            np.testing.assert_array_equal(got, ref[key])
    if case == "crowded":  # the literal recomputation is slow: one case
        literal = reference.frog_curve_literal(gt, gi, gn, det, di, dn, 0.4)
        ref = np.load(d / "expected" / "frog_d0.40.npz")
        for got, key in zip(literal, "RPT"):
            np.testing.assert_array_equal(got, ref[key])
    exp = json.loads((d / "expected" / "expected.json").read_text())["frog"]["0.30"]
    m = reference.metrics(*fast[0])
    assert m["ap"] == pytest.approx(exp["ap101"], abs=1e-6)
    assert m["peak_f1"] == pytest.approx(exp["peak_f1"], abs=1e-6)
    assert m["eer"] == pytest.approx(exp["eer"], abs=1e-6)


def test_streaming_equals_batch(golden_dir):
    gt, gi, gn, det, di, dn = load_case(golden_dir / "ties_empty")
    batch = frog_py.evaluate(gt, gi, gn, det, di, dn)
    ev = frog_py.Evaluator()
    rng = np.random.default_rng(0)
    start = 0
    while start < len(gi):
        stop = min(start + int(rng.integers(1, 40)), len(gi))
        if rng.uniform() < 0.3:  # one scan at a time
            for s in range(start, stop):
                ev.add_scan(gt[gi[s] : gi[s] + gn[s], :2], det[di[s] : di[s] + dn[s]])
        else:  # a batch, re-based to its own rows
            g_rows = np.concatenate([np.arange(gi[s], gi[s] + gn[s]) for s in range(start, stop)]).astype(np.int64)
            d_rows = np.concatenate([np.arange(di[s], di[s] + dn[s]) for s in range(start, stop)]).astype(np.int64)
            g_num, d_num = gn[start:stop].astype(np.int64), dn[start:stop].astype(np.int64)
            g_idx = np.cumsum(g_num) - g_num
            d_idx = np.cumsum(d_num) - d_num
            ev.add(gt[g_rows], g_idx, g_num, det[d_rows], d_idx, d_num)
        start = stop
    assert ev.num_scans == len(gi)
    streamed = ev.compute()
    for key in ["ap", "ap11", "auc", "peak_f1", "peak_f1_threshold", "eer", "distances"]:
        np.testing.assert_array_equal(streamed[key], batch[key])
    for a, b in zip(streamed["curves"], batch["curves"]):
        for k in ["recall", "precision", "threshold"]:
            np.testing.assert_array_equal(a[k], b[k])
    ev.reset()
    assert ev.num_scans == 0


def test_decode_output_feeds_evaluate():
    grid = frog_py.AnchorGrid()
    people = [np.array([[2.0, 0.5], [5.0, -3.0]], np.float32), np.zeros((0, 2), np.float32), np.array([[1.0, 6.0]], np.float32)]
    det, idx, num = grid.decode(grid.encode(people), 0.5)
    gt = np.concatenate(people)
    out = frog_py.evaluate(gt, np.array([0, 2, 2]), np.array([2, 0, 1]), det, idx, num)
    assert out["ap"] == pytest.approx(np.ones(5))
    assert out["ground_truth"] == 3 and out["scans"] == 3
