"""Options, files and arrays a hostile caller might pass: each is a clear
TypeError/ValueError naming the argument (the CLI's messages for options),
or works; nothing aborts, panics or allocates without bound."""

import math

import h5py
import numpy as np
import pytest

import frog_py

F32 = np.float32
GT = np.array([[1.0, 0.0], [2.0, 1.0]], F32)
DET = np.array([[0.9, 1.0, 0.0], [0.5, 2.0, 1.0]], F32)
IDX, NUM = np.array([0]), np.array([2])


def evaluate(**overrides):
    args = dict(gt=GT, gt_idx=IDX, gt_num=NUM, det=DET, det_idx=IDX, det_num=NUM)
    args.update(overrides)
    return frog_py.evaluate(**args)


@pytest.mark.parametrize("max_range", [1e9, 1e30, float("inf")])
def test_huge_max_range_does_not_allocate_per_metre(max_range):
    far_gt = np.array([[1.0, 0.0], [1e30, 0.0]], F32)
    out = evaluate(gt=far_gt, max_range=max_range)
    bins = out["range_bins"]
    assert 0 < len(bins) <= 10_000
    assert bins[0]["ground_truth"] == 1 and out["range_bins_distance"] == 0.5
    assert out["range_bins_threshold"] == pytest.approx(0.9)


def test_range_bins_and_kept_detections_are_returned():
    out = evaluate()
    assert out["kept_detections"] == out["detections"] == 2
    assert len(out["range_bins"]) == 5  # 2 m bins up to the 10 m filter
    assert sum(b["ground_truth"] for b in out["range_bins"]) == 2
    assert evaluate(protocol="drow")["range_bins"] == []


def test_no_ground_truth_gives_nan_not_zero():
    out = evaluate(gt=np.zeros((0, 2), F32), gt_num=np.array([0]))
    for key in ["ap", "ap11", "auc", "peak_f1", "eer"]:
        assert np.isnan(out[key]).all(), key
    assert math.isnan(out["mean"]["ap"])


def test_byte_order_and_shapes_are_named():
    with pytest.raises(TypeError, match=r"`gt` has dtype >f4 in big-endian byte order"):
        evaluate(gt=GT.astype(">f4"))
    with pytest.raises(TypeError, match=r"`gt_idx` has dtype >i8 in big-endian byte order"):
        evaluate(gt_idx=IDX.astype(">i8"))
    with pytest.raises(TypeError, match="big-endian"):
        frog_py.normalize(np.zeros(720, ">f4"))
    with pytest.raises(ValueError, match=r"`gt` must have shape \(N, 2\).*got \(2, 0\)"):
        evaluate(gt=np.zeros((2, 0), F32))
    with pytest.raises(ValueError, match=r"`det` must have shape \(N, 3\).*got \(2, 0\)"):
        evaluate(det=np.zeros((2, 0), F32))
    # Empty in the documented ways is no rows.
    assert evaluate(gt=np.zeros((0, 2), F32), gt_num=np.array([0]))["ground_truth"] == 0
    assert evaluate(det=np.array([], F32), det_num=np.array([0]))["detections"] == 0


def test_indices_are_bounded_like_the_file_readers():
    with pytest.raises(ValueError, match=r"`gt_idx\[0\]` = 4294967296: indices and counts must be <= 4294967295"):
        evaluate(gt_idx=np.array([2**32]))
    # Overlapping ranges that address more rows than exist.
    with pytest.raises(ValueError, match="address 4 rows in total but there are 2"):
        evaluate(det_idx=np.array([0, 0]), det_num=np.array([2, 2]), gt_idx=np.array([0, 0]), gt_num=np.array([1, 1]))


def test_tiny_person_radius_is_too_many_anchors():
    g = frog_py.ScanGeometry(720, fov=3.0, near=0.1, far=1000.0, person_radius=1e-9)
    with pytest.raises(ValueError, match="exceed the supported 16777216 anchors"):
        frog_py.AnchorGrid(g)


def test_oversized_drow_scan_is_an_error():
    gt = np.zeros((5000, 2), F32)
    det = np.tile(np.array([[0.5, 0.1, 0.0]], F32), (4000, 1))
    with pytest.raises(ValueError, match="scan 0 has 4000 detections and 5000 ground truths"):
        frog_py.evaluate(gt, np.array([0]), np.array([5000]), det, np.array([0]), np.array([4000]), protocol="drow")


def test_unwritten_huge_arrays_are_rejected(tmp_path):
    path = tmp_path / "huge.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("circles", shape=(2**31, 6), dtype="f4", chunks=(1024, 6))
        f["circle_idx"] = np.zeros(1, np.uint32)
        f["circle_num"] = np.zeros(1, np.uint32)
    assert path.stat().st_size < 1 << 20
    with pytest.raises(ValueError, match=r"huge.h5: array `circles`: shape \[2147483648, 6\] declares"):
        frog_py.read_dataset(path)
    path = tmp_path / "unwritten.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("circles", shape=(2**26, 6), dtype="f4", chunks=(1024, 6))
        f["circle_idx"] = np.zeros(1, np.uint32)
        f["circle_num"] = np.zeros(1, np.uint32)
    with pytest.raises(ValueError, match="never written"):
        frog_py.read_dataset(path)


def test_options_message_is_the_clis():
    # Word for word what `frog-eval --max-range -1` prints (crates/frog-eval/tests/cli.rs).
    with pytest.raises(ValueError) as e:
        evaluate(max_range=-1.0)
    assert str(e.value) == "max_range (--max-range) must be a positive number of metres or inf, got -1"
