import numpy as np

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
    assert 0.0 < out["mean"]["ap"] <= 1.0
