#!/usr/bin/env bash
# Sets up the Python side: a virtual environment with the pinned test
# requirements, and frog_py built into it by maturin.
# Usage: bash scripts/python-env.sh [--release]
#   FROG_VENV   where the environment lives (default: .venv in the repository)
#   PYTHON      interpreter that creates it (default: python3, 3.9 or newer)
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${FROG_VENV:-$PWD/.venv}"
profile=()
if [[ "${1:-}" == "--release" ]]; then profile=(--release); fi
if [[ ! -x "$venv/bin/python" ]]; then
    "${PYTHON:-python3}" -m venv "$venv"
fi
"$venv/bin/python" -m pip install -q --disable-pip-version-check -r crates/frog-py/requirements-test.txt
VIRTUAL_ENV="$venv" PATH="$venv/bin:$PATH" \
    "$venv/bin/maturin" develop -q --locked -m crates/frog-py/Cargo.toml "${profile[@]}"
echo "frog_py built into $venv ($("$venv/bin/python" -c 'import frog_py; print(frog_py.__build__)'))"
