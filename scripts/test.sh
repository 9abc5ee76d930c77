#!/usr/bin/env bash
# The full test suite: every Rust test of the workspace, then frog_py built
# into a virtual environment (scripts/python-env.sh) and its pytest suite.
# Usage: bash scripts/test.sh   (from anywhere inside the repository)
set -euo pipefail
cd "$(dirname "$0")/.."
# frog-py is a Python extension: maturin builds it, pytest tests it.
cargo test --workspace --all-targets --locked --exclude frog-py
bash scripts/python-env.sh
"${FROG_VENV:-$PWD/.venv}/bin/python" -m pytest -q -p no:cacheprovider crates/frog-py/tests
