#!/usr/bin/env bash
# The full test suite: frog_py built into a virtual environment with the
# test requirements, ONNX Runtime among them (scripts/python-env.sh), every
# Rust test of the workspace (the inference tests load that ONNX Runtime),
# then the pytest suite.
# Usage: bash scripts/test.sh   (from anywhere inside the repository)
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${FROG_VENV:-$PWD/.venv}"
bash scripts/python-env.sh
# The ONNX Runtime of the `onnxruntime` wheel (a versioned file name only),
# for every Rust test and binary that runs a model: none is skipped.
ORT_DYLIB_PATH="$("$venv/bin/python" - <<'PY'
import glob, os, onnxruntime
found = sorted(glob.glob(os.path.join(os.path.dirname(onnxruntime.__file__), "capi", "libonnxruntime.so*")))
print(found[-1] if found else "")
PY
)"
if [[ -z "$ORT_DYLIB_PATH" ]]; then
    echo "scripts/test.sh: the onnxruntime wheel in $venv has no libonnxruntime.so" >&2
    exit 1
fi
export ORT_DYLIB_PATH
# frog-py is a Python extension: maturin builds it, pytest tests it.
cargo test --workspace --all-targets --locked --exclude frog-py
# The extension links the evaluator library only: no CLI, plot or log crates.
if cargo tree --locked -p frog-py -e normal --prefix none | grep -E '^(clap|indicatif|plotters|tracing-subscriber) v'; then
    echo "scripts/test.sh: frog-py depends on frog-eval's CLI crates (enable only its library)" >&2
    exit 1
fi
# The CLIs the tests above built, for the pytest cases that run them.
export FROG_EVAL="${CARGO_TARGET_DIR:-$PWD/target}/debug/frog-eval"
export FROG_ROS="${CARGO_TARGET_DIR:-$PWD/target}/debug/frog-ros"
"$venv/bin/python" -m pytest -q -p no:cacheprovider crates/frog-py/tests training/tests
# crates/frog-ros/tests/py: the node and bag tools against real ROS 2 peers
# (Cyclone DDS inside a loopback-only network namespace, rosbags, mcap).
# A session of its own: both suites have a conftest module.
"$venv/bin/python" -m pytest -q -p no:cacheprovider crates/frog-ros/tests/py
