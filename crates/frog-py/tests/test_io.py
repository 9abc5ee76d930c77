import numpy as np
import pytest

import frog_py


def test_read_dataset_matches_h5py(sample_dir, golden_dir):
    import h5py

    for path in [sample_dir / "dataset.h5", golden_dir / "basic" / "dataset.h5"]:
        arrays = frog_py.read_dataset(str(path))
        with h5py.File(path, "r") as f:
            for name in ["scans", "timestamps", "circles", "circle_idx", "circle_num"]:
                np.testing.assert_array_equal(arrays[name], f[name][()], err_msg=f"{path} {name}")
                assert arrays[name].dtype == f[name].dtype
            if "split" in f:
                np.testing.assert_array_equal(arrays["split"], f["split"][()])
            else:
                assert arrays["split"] is None


def test_sample_end_to_end(sample_dir):
    """read_dataset -> evaluate on the bundled sample, as the README shows."""
    data = frog_py.read_dataset(sample_dir / "dataset.h5")
    z = np.load(sample_dir / "synthetic.npz")
    out = frog_py.evaluate(data["circles"], data["circle_idx"], data["circle_num"], z["people"].reshape(-1, 3), z["idxs"], z["nums"])
    assert out["scans"] == len(data["circle_idx"])
    # The numbers themselves, against the numpy version of SPEC 3 and 4
    # (filter, curve, metrics) written from the text.
    import reference

    gt = data["circles"][:, :2].copy()
    det, di, dn = reference.filter_detections(z["people"].reshape(-1, 3), z["idxs"], z["nums"])
    distances = [0.30, 0.35, 0.40, 0.45, 0.50]
    curves = reference.frog_curve_numpy(gt, data["circle_idx"], data["circle_num"], det, di, dn, distances)
    for k, (r, p, t) in enumerate(curves):
        np.testing.assert_array_equal(out["curves"][k]["recall"], r)
        np.testing.assert_array_equal(out["curves"][k]["precision"], p)
        m = reference.metrics(r, p, t)
        assert out["ap"][k] == pytest.approx(m["ap"], abs=1e-9)
        assert out["peak_f1"][k] == pytest.approx(m["peak_f1"], abs=1e-9)
    assert out["kept_detections"] == len(det)
    assert out["mean"]["ap"] == pytest.approx(np.mean(out["ap"]), abs=1e-12)
