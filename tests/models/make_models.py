"""Makes the small ONNX fixtures the inference tests use (needs torch and
onnx: `pip install -e training[torch]`). Random weights, fixed seed: the
tests compare runtimes with each other, not with people.

    python tests/models/make_models.py
"""

import os
import sys
from pathlib import Path

import numpy as np
import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1] / "training"))

import frog_py  # noqa: E402
from frog_train.model import LfePeaks, LfePpn  # noqa: E402


def export(model, out: Path, output: str, meta: dict[str, str]) -> None:
    import onnx

    model.eval()
    model.probabilities = True
    batch = torch.export.Dim("batch", min=1, max=4096)
    sectors = torch.export.Dim("sectors", min=2, max=100_000)
    tmp = out.with_suffix(".tmp.onnx")
    torch.onnx.export(model, (torch.zeros(2, 720, 1),), str(tmp), input_names=["scan"], output_names=[output],
                      dynamic_shapes={"scan": {0: batch, 1: 6 * sectors}}, dynamo=True, external_data=False)
    proto = onnx.load(str(tmp))
    del proto.metadata_props[:]
    for k, v in meta.items():
        e = proto.metadata_props.add()
        e.key, e.value = k, v
    onnx.save(proto, str(out))
    os.remove(tmp)


def export_logits(model, out: Path, meta: dict[str, str]) -> None:
    """Like `export` but keeps the objectness a logit (a broken export)."""
    import onnx

    model.eval()
    model.probabilities = False
    tmp = out.with_suffix(".tmp.onnx")
    torch.onnx.export(model, (torch.zeros(2, 720, 1),), str(tmp), input_names=["scan"], output_names=["grid"],
                      dynamic_shapes={"scan": {0: torch.export.Dim("batch", min=1, max=4096)}}, dynamo=True,
                      external_data=False)
    proto = onnx.load(str(tmp))
    for k, v in meta.items():
        e = proto.metadata_props.add()
        e.key, e.value = k, v
    onnx.save(proto, str(out))
    os.remove(tmp)


def nan_copy(source: Path, out: Path) -> None:
    """``source`` with the head's pointwise bias NaN: a damaged file whose
    every output is NaN (the detector must refuse it, not find no one)."""
    import onnx
    from onnx import numpy_helper

    proto = onnx.load(str(source))
    for t in proto.graph.initializer:
        if t.name == "head.1.bias":
            t.CopyFrom(numpy_helper.from_array(np.full(numpy_helper.to_array(t).shape, np.nan, np.float32), t.name))
    onnx.save(proto, str(out))


def fixed_batch_copy(source: Path, out: Path, batch: int) -> None:
    """``source`` with its batch dimension fixed to ``batch`` (input and
    output), as a static-shape export would declare it."""
    import onnx

    proto = onnx.load(str(source))
    for value in list(proto.graph.input) + list(proto.graph.output):
        dim = value.type.tensor_type.shape.dim[0]
        dim.ClearField("dim_param")
        dim.dim_value = batch
    onnx.save(proto, str(out))


def main() -> None:
    torch.manual_seed(0)
    g = frog_py.ScanGeometry(720)
    grid = frog_py.AnchorGrid(g)
    geometry = {"num_beams": "720", "angle_min": repr(g.angle_min), "angle_increment": repr(g.angle_increment),
                "near": "0.2", "far": "10.0", "person_radius": "0.4"}
    ppn = LfePpn(grid.anchors, (4, 8, 8), head_channels=8, near=g.near, far=g.far, depth=grid.depth,
                 angle_increment=g.angle_increment)
    # Non-zero residual weights so every output channel varies.
    torch.nn.init.normal_(ppn.out.weight, std=0.3)
    export(ppn, HERE / "tiny-ppn.onnx", "grid", {"kind": "lfe-ppn", "score_threshold": "0.3", **geometry})
    nan_copy(HERE / "tiny-ppn.onnx", HERE / "nan-ppn.onnx")
    fixed_batch_copy(HERE / "tiny-ppn.onnx", HERE / "fixed4-ppn.onnx", 4)
    fixed_batch_copy(HERE / "tiny-ppn.onnx", HERE / "fixed300-ppn.onnx", 300)
    # The same network exported without its sigmoid: scores above 1.
    ppn_logits = LfePpn(grid.anchors, (4, 8, 8), head_channels=8, near=g.near, far=g.far, depth=grid.depth,
                        angle_increment=g.angle_increment)
    ppn_logits.load_state_dict(ppn.state_dict())
    ppn_logits.forward_probabilities = False
    export_logits(ppn_logits, HERE / "logit-ppn.onnx", {"kind": "lfe-ppn", **geometry})
    peaks = LfePeaks((4, 8, 8))
    export(peaks, HERE / "tiny-peaks.onnx", "confidence", {"kind": "lfe-peaks", "score_threshold": "0.2", **geometry})
    # Contract violations.
    import onnx
    from onnx import TensorProto, helper

    def bad(name: str, inputs, outputs, nodes) -> None:
        graph = helper.make_graph(nodes, name, inputs, outputs)
        model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
        model.ir_version = 9
        onnx.save(model, str(HERE / f"{name}.onnx"))

    scan = helper.make_tensor_value_info("scan", TensorProto.FLOAT, ["B", 720, 1])
    # Output named `logits`.
    bad("bad-output-name", [scan], [helper.make_tensor_value_info("logits", TensorProto.FLOAT, ["B", 720])],
        [helper.make_node("Constant", [], ["axes"], value=helper.make_tensor("a", TensorProto.INT64, [1], [2])),
         helper.make_node("Squeeze", ["scan", "axes"], ["logits"])])
    # A grid with 29 anchors where the FROG geometry needs 30 (declared).
    weight = np.linspace(-1, 1, 6 * 87, dtype=np.float32)
    bad("bad-anchors", [scan], [helper.make_tensor_value_info("grid", TensorProto.FLOAT, ["B", 120, 29, 3])], [
        helper.make_node("Constant", [], ["s1"], value=helper.make_tensor("s1", TensorProto.INT64, [3], [-1, 120, 6])),
        helper.make_node("Reshape", ["scan", "s1"], ["sectors"]),
        helper.make_node("Constant", [], ["w"], value=helper.make_tensor("w", TensorProto.FLOAT, [6, 87], weight)),
        helper.make_node("MatMul", ["sectors", "w"], ["flat"]),
        helper.make_node("Constant", [], ["s2"], value=helper.make_tensor("s2", TensorProto.INT64, [4], [-1, 120, 29, 3])),
        helper.make_node("Reshape", ["flat", "s2"], ["grid"])])
    # Declares 30 anchors but computes 2: only the run shows it.
    bad("bad-grid-at-run", [scan], [helper.make_tensor_value_info("grid", TensorProto.FLOAT, ["B", 120, 30, 3])], [
        helper.make_node("Constant", [], ["shape"], value=helper.make_tensor("s", TensorProto.INT64, [4], [-1, 120, 2, 3])),
        helper.make_node("Reshape", ["scan", "shape"], ["grid"])])
    # Input of rank 2.
    bad("bad-input-rank", [helper.make_tensor_value_info("scan", TensorProto.FLOAT, ["B", 720])],
        [helper.make_tensor_value_info("confidence", TensorProto.FLOAT, ["B", 720])],
        [helper.make_node("Identity", ["scan"], ["confidence"])])
    print("wrote", sorted(p.name for p in HERE.glob("*.onnx")))


if __name__ == "__main__":
    main()
