"""Options, files and arrays a hostile caller might pass: each is a clear
TypeError/ValueError naming the argument (the CLI's messages for options),
or works; nothing aborts, panics or allocates without bound."""

import math

import h5py
import numpy as np
import pytest

import frog_py

from test_bad_input import DET, F32, GT, IDX, NUM, evaluate  # the same small case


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
    with pytest.raises(ValueError, match="scans 0 and 1 share rows"):
        evaluate(det_idx=np.array([0, 0]), det_num=np.array([2, 2]), gt_idx=np.array([0, 0]), gt_num=np.array([1, 1]))


def test_tiny_person_radius_is_too_many_anchors():
    g = frog_py.ScanGeometry(720, fov=3.0, near=0.1, far=1000.0, person_radius=1e-3)
    with pytest.raises(ValueError, match="exceed the supported 16777216 anchors"):
        frog_py.AnchorGrid(g)


def test_geometry_scales_are_physical():
    # Subnormal lengths (the fuzzer's far = 1e-317 m) and sub-nanoradian beams.
    for kwargs in [dict(person_radius=1e-9), dict(near=0.0, far=1e-317), dict(far=1e7)]:
        with pytest.raises(ValueError, match="at least 0.001 m"):
            frog_py.ScanGeometry(720, **kwargs)
    with pytest.raises(ValueError, match="at least 1e-9 rad apart"):
        frog_py.ScanGeometry.from_laser_scan(0.0, 1e-12, 720, 0.1, 10.0)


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
    assert str(e.value) == "max_range (--max-range) must be a positive number of metres or inf, got -1.0"


def test_external_storage_and_wrong_shapes_are_rejected_before_reading(tmp_path):
    # Data in another file (here /dev/zero): its size is not this file's.
    path = tmp_path / "external.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("circles", shape=(2**26, 6), dtype="f4", external=[("/dev/zero", 0, h5py.h5f.UNLIMITED)])
        f["circle_idx"] = np.zeros(1, np.uint32)
        f["circle_num"] = np.zeros(1, np.uint32)
    with pytest.raises(ValueError, match="external.h5: array `circles`: its data live in other files"):
        frog_py.read_dataset(path)
    # A wrong shape is refused from the header: a 2^28 `split` for one scan
    # is never read (reading would take gigabytes once widened).
    path = tmp_path / "long_split.h5"
    with h5py.File(path, "w") as f:
        f["circles"] = np.zeros((0, 6), np.float32)
        f["circle_idx"] = np.zeros(1, np.uint32)
        f["circle_num"] = np.zeros(1, np.uint32)
        f.create_dataset("split", shape=(2**28,), dtype="u1", chunks=(2**16,), compression="gzip", fillvalue=0)
        f["split"][:2**16] = 0  # stored bytes, so only the shape is wrong
    with pytest.raises(ValueError, match=r"`split` has shape \[268435456\], expected \(1,\)"):
        frog_py.read_dataset(path)


def test_range_bins_include_the_filter_limit():
    # A ground truth and a detection exactly at 10 m: kept by the filter,
    # so counted in the last bin.
    gt = np.array([[6.0, 8.0]], F32)
    det = np.array([[0.9, 6.0, 8.0]], F32)
    out = frog_py.evaluate(gt, IDX, np.array([1]), det, IDX, np.array([1]))
    last = out["range_bins"][-1]
    assert (last["ground_truth"], last["detections"], last["detected"]) == (1, 1, 1)
    assert sum(b["detections"] for b in out["range_bins"]) == out["kept_detections"] == 1


@pytest.mark.parametrize("ap_points", [-1, 2**70, 1, 0])
def test_out_of_range_integers_are_value_errors(ap_points):
    with pytest.raises(ValueError, match=rf"ap_points \(--ap-points\) must be an integer in 2..=100000, got {ap_points}"):
        evaluate(ap_points=ap_points)
    with pytest.raises(ValueError, match="ap_points"):
        frog_py.Evaluator(ap_points=ap_points)


def test_beam_counts_and_tiny_ranges_are_value_errors():
    for n in [-1, 0, 2**70]:
        with pytest.raises(ValueError, match=rf"`num_beams` = {n}: expected 1 to 16777216 beams"):
            frog_py.ScanGeometry(n, fov=3.0, near=0.1, far=10.0, person_radius=0.4)
        with pytest.raises(ValueError, match=rf"`count` = {n}"):
            frog_py.ScanGeometry.from_laser_scan(0.0, 0.01, n, 0.1, 10.0)
    # A positive limit that float32 (the filter's precision) rounds to 0.
    with pytest.raises(ValueError, match=r"max_range \(--max-range\) must be a positive number of metres or inf, got 1e-300"):
        evaluate(max_range=1e-300)


def test_protocol_names_any_case_everywhere():
    assert evaluate(protocol="FROG")["protocol"] == "frog"
    assert frog_py.Evaluator("Drow").compute()["protocol"] == "drow"


def test_big_endian_hdf5_files_read_as_they_are(tmp_path):
    path = tmp_path / "big_endian.h5"
    circles = np.array([[1.0, 0.5, 0.3, 1.1, 0.4, 0.2]], ">f4")
    with h5py.File(path, "w") as f:
        f["circles"] = circles
        f["circle_idx"] = np.array([0], ">u4")
        f["circle_num"] = np.array([1], ">u4")
        f["split"] = np.array([1], "u1")
        f["scans"] = np.full((1, 720), 2.5, ">f4")
        f["timestamps"] = np.array([1.5], ">f8")
    data = frog_py.read_dataset(path)
    np.testing.assert_array_equal(data["circles"], circles.astype("<f4"))
    assert data["circle_num"].tolist() == [1] and data["scans"][0, 0] == 2.5 and data["timestamps"][0] == 1.5


def test_custom_float_layouts_are_refused_not_rounded(tmp_path):
    # A 4-byte float with a non-IEEE layout: HDF5 only has a lossy "soft"
    # conversion to float32 (1e-60 would become 0), so the array is refused.
    custom = h5py.h5t.IEEE_F32LE.copy()
    custom.set_fields(31, 20, 11, 0, 20)
    custom.set_ebias(1023)
    path = tmp_path / "custom_float.h5"
    with h5py.File(path, "w") as f:
        space = h5py.h5s.create_simple((1, 6))
        h5py.h5d.create(f.id, b"circles", custom, space)
        f["circle_idx"] = np.zeros(1, np.uint32)
        f["circle_num"] = np.ones(1, np.uint32)
    with pytest.raises(ValueError, match="non-standard layout"):
        frog_py.read_dataset(path)


def test_range_bins_stop_at_max_range():
    # max_range 9 with 2 m bins: the last bin is [8, 9]; a ground truth at
    # 9.5 m is beyond every bin, as the detection there is beyond the filter.
    gt = np.array([[9.5, 0.0], [1.0, 0.0]], F32)
    det = np.array([[0.9, 9.5, 0.0], [0.8, 1.0, 0.0]], F32)
    out = frog_py.evaluate(gt, IDX, np.array([2]), det, IDX, np.array([2]), max_range=9.0)
    bins = out["range_bins"]
    assert bins[-1]["max_range"] == 9.0
    assert sum(b["ground_truth"] for b in bins) == 1 and sum(b["detections"] for b in bins) == 1
