"""The shipped models (models/*.onnx) load through the Rust contract check,
carry complete metadata, give the same numbers as Python onnxruntime, and
still find people on simulated scenes none of them was trained on (a floor
well under what models/README.md reports, so a broken export fails here)."""

from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest

import frog_py

MODELS = Path(__file__).resolve().parents[3] / "models"
SHIPPED = {"lfe-ppn.onnx": "lfe-ppn", "lfe-ppn-int8.onnx": "lfe-ppn", "lfe-peaks.onnx": "lfe-peaks"}
# Held-out scenes: a seed no training, validation or test split used.
SCENES = frog_py.simulate(400, seed=31337, scene_length=20)
# Measured by this test's own call (21 Dec, second session, with position
# voting): 0.705, 0.674, 0.698 (without it, vote_radius=0: 0.688, 0.655).
FLOOR = {"lfe-ppn.onnx": 0.55, "lfe-ppn-int8.onnx": 0.52, "lfe-peaks.onnx": 0.55}


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_model_contract_metadata_and_quality(name):
    det = frog_py.Detector(MODELS / name, score_threshold=0.01)
    assert det.kind == SHIPPED[name]
    meta = det.metadata
    for key in ["kind", "num_beams", "angle_min", "angle_increment", "near", "far", "person_radius", "score_threshold", "training_data"]:
        assert key in meta, key
    assert 0.0 < float(meta["score_threshold"]) < 1.0
    assert det.geometry.num_beams == 720
    x = SCENES["scans"][:16]
    got = det.infer(x)
    want = ort.InferenceSession(str(MODELS / name)).run(None, {"scan": frog_py.normalize(x)[:, :, None]})[0]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)
    rows, idx, num = det.detect(SCENES["scans"])
    result = frog_py.evaluate(SCENES["circles"], SCENES["circle_idx"], SCENES["circle_num"], rows, idx, num)
    assert result["mean"]["ap"] >= FLOOR[name], (name, result["mean"])


def test_the_model_card_names_every_shipped_model():
    card = (MODELS / "README.md").read_text()
    for name in SHIPPED:
        assert name in card
