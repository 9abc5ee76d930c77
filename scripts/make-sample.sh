#!/usr/bin/env bash
# Regenerates the bundled sample (deterministic: same bytes for the same seed
# except for HDF5's timestamps).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo run -q -- synth --scans 200 --seed 7 --with-ranges --validation-fraction 0.3 \
  --dataset data/sample/dataset.h5 --detections data/sample/synthetic.npz
