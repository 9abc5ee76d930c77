"""Python-side benchmark of frog_py against straightforward numpy versions.

Prints, in one run, the time per scan of each and their ratio:

1. anchor targets for a batch of 32 FROG scans: ``AnchorGrid.encode`` vs the
   numpy version of SPEC section 6 (``tests/reference.py``);
2. decoding + NMS of 32 network outputs;
3. ``evaluate`` (FROG protocol, 5 distances, filter and metrics) on the
   generated 50k-scan set vs the vectorised numpy FROG protocol;
4. ``evaluate`` at one distance on 1,000 scans vs the protocol written
   literally in numpy (SPEC 4 step 1 as stated).

Usage (from the repository root, after ``bash scripts/python-env.sh --release``):

    .venv/bin/python crates/frog-py/bench.py [--scans 50088] [--repeat 5]

Without ``--dataset/--detections`` the set is generated with
``cargo run --release -p frog-eval -- synth`` into a temporary directory.
"""

from __future__ import annotations

import argparse
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "tests"))

import frog_py  # noqa: E402
import reference  # noqa: E402


def best_of(repeat, fn):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def row(name, ours, theirs, per):
    print(f"{name:<44} frog_py {ours / per * 1e6:10.1f} us  numpy {theirs / per * 1e6:10.1f} us  ratio {theirs / ours:7.1f}x")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scans", type=int, default=50088)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--dataset")
    ap.add_argument("--detections")
    args = ap.parse_args()
    if frog_py.__build__ != "release":
        sys.exit("frog_py is a debug build: run `bash scripts/python-env.sh --release` first")

    with tempfile.TemporaryDirectory() as tmp:
        dataset, detections = args.dataset, args.detections
        if dataset is None or detections is None:
            dataset, detections = f"{tmp}/bench.h5", f"{tmp}/bench.npz"
            subprocess.run(
                ["cargo", "run", "--release", "-q", "-p", "frog-eval", "--", "synth", "--with-ranges", "--scans", str(args.scans), "--dataset", dataset, "--detections", detections],
                check=True,
                cwd=HERE.parents[1],
            )
        data = frog_py.read_dataset(dataset)
        z = np.load(detections)
        gt, gi, gn = data["circles"][:, :2].copy(), data["circle_idx"], data["circle_num"]
        det, di, dn = z["people"].reshape(-1, 3), z["idxs"], z["nums"]

    print(f"frog_py {frog_py.__version__} ({frog_py.__build__}); {len(gi)} scans, {len(gt) / len(gi):.2f} people and {len(det) / len(gi):.1f} detections per scan")

    # 1. Targets for a batch of 32 scans with people.
    grid, ref = frog_py.AnchorGrid(), reference.Grid(**reference.FROG)
    with_people = np.flatnonzero(gn > 0)[:32]
    batch = [gt[gi[s] : gi[s] + gn[s]] for s in with_people]
    ours, targets = best_of(args.repeat * 4, lambda: grid.encode(batch))
    theirs, expected = best_of(args.repeat, lambda: [ref.encode(g) for g in batch])
    assert np.array_equal(targets[..., 0], np.stack(expected)[..., 0])
    row("encode 32 FROG scans (per scan)", ours, theirs, len(batch))

    # 2. Decode + NMS of 32 outputs: the targets blurred into probabilities
    #    over a log-uniform background below 10^-2.5 (a trained network: only
    #    anchors near people pass 0.01), then a dense worst case up to 0.1.
    rng = np.random.default_rng(0)
    for name, top in [("decode + NMS 32 outputs (per scan)", -2.5), ("  dense: ~22% of anchors >= 0.01", -1.0)]:
        outputs = targets.copy()
        background = 10.0 ** rng.uniform(-6.0, top, outputs.shape[:-1])
        outputs[..., 0] = np.maximum(outputs[..., 0] * rng.uniform(0.5, 1.0, outputs.shape[:-1]), background)
        ours, (_, _, num) = best_of(args.repeat * 4, lambda: grid.decode(outputs, 0.01))
        theirs, _ = best_of(args.repeat, lambda: [ref.decode(o, 0.01) for o in outputs])
        row(name, ours, theirs, len(outputs))
        candidates = int((outputs[..., 0] >= 0.01).sum()) / len(outputs)
        print(f"{'':<4}{candidates:.0f} candidates and {num.mean():.1f} kept per scan")

    # 3. The FROG protocol on the whole set.
    distances = [0.30, 0.35, 0.40, 0.45, 0.50]
    ours, result = best_of(args.repeat, lambda: frog_py.evaluate(gt, gi, gn, det, di, dn, distances=distances))

    def numpy_frog():
        kept = reference.filter_detections(det, di, dn)
        curves = reference.frog_curve_numpy(gt, gi, gn, *kept, distances)
        return [reference.metrics(*c) for c in curves]

    theirs, ms = best_of(max(1, args.repeat // 2), numpy_frog)
    assert abs(ms[0]["ap"] - result["ap"][0]) < 1e-6, (ms[0], result["ap"])
    row(f"evaluate FROG x5 on {len(gi)} scans (per scan)", ours, theirs, len(gi))
    print(f"  whole set: frog_py {ours * 1e3:.1f} ms, numpy {theirs * 1e3:.1f} ms; mAP {result['mean']['ap']:.4f}")

    # 4. Against SPEC 4 step 1 written literally (recompute TP after every
    #    admission), one distance, on the first 1,000 scans.
    n = min(1000, len(gi))
    # The generated layout is contiguous: the first n scans own the first rows.
    sub = (gt[: gi[n - 1] + gn[n - 1]], gi[:n], gn[:n], det[: di[n - 1] + dn[n - 1]], di[:n], dn[:n])
    ours, fast = best_of(args.repeat, lambda: frog_py.evaluate(*sub, distances=[0.5]))
    theirs, literal = best_of(1, lambda: reference.frog_curve_literal(*sub[:3], *reference.filter_detections(*sub[3:]), 0.5))
    assert np.array_equal(fast["curves"][0]["recall"], literal[0])
    row(f"evaluate FROG x1 on {n} scans, literal numpy", ours, theirs, n)


if __name__ == "__main__":
    main()
