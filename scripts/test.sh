#!/usr/bin/env bash
# The full test suite: every Rust test of the workspace, then frog_py built
# into a virtual environment (scripts/python-env.sh) and its pytest suite.
# Usage: bash scripts/test.sh   (from anywhere inside the repository)
set -euo pipefail
cd "$(dirname "$0")/.."
# frog-py is a Python extension: maturin builds it, pytest tests it.
cargo test --workspace --all-targets --locked --exclude frog-py
# The extension links the evaluator library only: no CLI, plot or log crates.
if cargo tree --locked -p frog-py -e normal --prefix none | grep -E '^(clap|indicatif|plotters|tracing-subscriber) v'; then
    echo "scripts/test.sh: frog-py depends on frog-eval's CLI crates (enable only its library)" >&2
    exit 1
fi
bash scripts/python-env.sh
# The CLI the tests above built, for the pytest cases that read its files.
export FROG_EVAL="${CARGO_TARGET_DIR:-$PWD/target}/debug/frog-eval"
"${FROG_VENV:-$PWD/.venv}/bin/python" -m pytest -q -p no:cacheprovider crates/frog-py/tests
