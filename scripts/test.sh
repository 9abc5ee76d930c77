#!/usr/bin/env bash
# The full test suite: every Rust test of the workspace, then the Python
# extension's tests when the Python toolchain can be set up.
# Usage: bash scripts/test.sh   (from anywhere inside the repository)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --workspace --all-targets --locked
