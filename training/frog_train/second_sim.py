"""A second scene generator, written apart from ``frog_core::sim`` (none of
its code or settings), to see how models trained on that simulator do on
scenes drawn by other assumptions: ``python -m frog_train.second_sim
--scans 2000 MODEL.onnx ... legs``.

What differs on purpose: every scan is its own scene (no motion, no
scenes); rooms are rectangles with doorways; clutter is boxes, poles and
four-legged chairs; people are two legs that may touch (one blob, as legs
in trousers often read) or, for one in eight, a single wide blob (a coat
or a dress at knee height); range noise is Gaussian with a per-scan sigma;
no mixed pixels. A person is annotated, at the midpoint of its legs, when
at least three returned beams end on it within ``far``.

numpy only (no torch): tests and users without the training extra run it.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

import frog_py


def ray_circles(angles: np.ndarray, circles: np.ndarray) -> np.ndarray:
    """Distance along each beam from the origin to each circle ``(x, y, r)``
    (``(W, K)``, ``inf`` where the beam misses or the origin is inside)."""
    c, s = np.cos(angles)[:, None], np.sin(angles)[:, None]
    cx, cy, r = circles[:, 0][None], circles[:, 1][None], circles[:, 2][None]
    along = c * cx + s * cy
    h2 = r * r - (cx * cx + cy * cy - along * along)
    t = along - np.sqrt(np.maximum(h2, 0.0))
    outside = cx * cx + cy * cy > r * r
    return np.where((h2 > 0) & (t > 0) & outside, t, np.inf)


def ray_segments(angles: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Distance along each beam to each segment ``(ax, ay, bx, by)`` (``(W, K)``)."""
    c, s = np.cos(angles)[:, None], np.sin(angles)[:, None]
    ax, ay = segments[:, 0][None], segments[:, 1][None]
    ex, ey = (segments[:, 2] - segments[:, 0])[None], (segments[:, 3] - segments[:, 1])[None]
    den = c * ey - s * ex  # beam x segment direction
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ax * ey - ay * ex) / den
        u = (ax * s - ay * c) / den
    hit = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
    return np.where(hit, t, np.inf)


def _rotate(points, centre, turn):
    co, si = np.cos(turn), np.sin(turn)
    return [(centre[0] + co * x - si * y, centre[1] + si * x + co * y) for x, y in points]


def _scene(rng: np.random.Generator, lo: float, hi: float, far: float):
    """Walls and boxes (segments), round things (circles, with the person
    each belongs to or -1) and the people's centres, for beams in ``[lo, hi]``."""
    segments, circles, owners, people = [], [], [], []
    w, h = rng.uniform(4.0, 24.0), rng.uniform(3.0, 24.0)
    x0, y0 = -rng.uniform(0.4, w - 0.4), -rng.uniform(0.4, h - 0.4)
    corners = [(x0, y0), (x0 + w, y0), (x0 + w, y0 + h), (x0, y0 + h)]
    for k in range(4):
        (ax, ay), (bx, by) = corners[k], corners[(k + 1) % 4]
        # Doorways: a wall of up to three pieces with gaps between them.
        cuts = np.concatenate([[0.0], np.sort(rng.uniform(0, 1, 2 * rng.integers(0, 3))), [1.0]])
        for p, q in zip(cuts[::2], cuts[1::2]):
            segments.append((ax + p * (bx - ax), ay + p * (by - ay), ax + q * (bx - ax), ay + q * (by - ay)))

    def inside():
        return rng.uniform(x0 + 0.3, x0 + w - 0.3), rng.uniform(y0 + 0.3, y0 + h - 0.3)

    for _ in range(rng.integers(0, 5)):  # boxes: cabinets, bins, crates
        bw, bd = rng.uniform(0.2, 1.6), rng.uniform(0.2, 0.8)
        pts = _rotate([(-bw / 2, -bd / 2), (bw / 2, -bd / 2), (bw / 2, bd / 2), (-bw / 2, bd / 2)], inside(), rng.uniform(0, np.pi))
        segments.extend((*pts[k], *pts[(k + 1) % 4]) for k in range(4))
    for _ in range(rng.integers(0, 8)):
        centre = inside()
        if rng.random() < 0.5:  # a pole, a bin, a pillar
            circles.append((*centre, rng.uniform(0.02, 0.3)))
            owners.append(-1)
        else:  # a chair: four thin legs
            side, r = rng.uniform(0.3, 0.6), rng.uniform(0.01, 0.035)
            for p in _rotate([(-side / 2, -side / 2), (side / 2, -side / 2), (side / 2, side / 2), (-side / 2, side / 2)],
                             centre, rng.uniform(0, np.pi)):
                circles.append((*p, r))
                owners.append(-1)
    for _ in range(rng.integers(0, 9)):
        for _ in range(20):
            dist, angle = rng.uniform(0.6, 1.05 * far), rng.uniform(lo, hi)
            px, py = dist * np.cos(angle), dist * np.sin(angle)
            free = all(np.hypot(px - q[0], py - q[1]) > 0.7 for q in people)
            if x0 + 0.3 < px < x0 + w - 0.3 and y0 + 0.3 < py < y0 + h - 0.3 and free:
                break
        else:
            continue
        k = len(people)
        people.append((px, py))
        if rng.random() < 0.125:  # one wide blob
            circles.append((px, py, rng.uniform(0.12, 0.25)))
            owners.append(k)
            continue
        leg = rng.uniform(0.045, 0.08)
        half = rng.uniform(leg, 0.22)  # half the stance: legs touch at `leg`
        for p in _rotate([(-half, 0.0), (half, 0.0)], (px, py), rng.uniform(0, np.pi)):
            circles.append((*p, leg))
            owners.append(k)
    return (np.array(segments, dtype=np.float64).reshape(-1, 4), np.array(circles, dtype=np.float64).reshape(-1, 3),
            np.array(owners, dtype=np.int64), np.array(people, dtype=np.float64).reshape(-1, 2))


def simulate(n: int, seed: int = 0, geometry: "frog_py.ScanGeometry | None" = None, min_beams: int = 3) -> dict:
    """``n`` scans of independent scenes, as the dict ``frog_py.simulate``
    returns (``scans``, ``timestamps``, ``circles`` (M, 6), ``circle_idx``,
    ``circle_num``, ``split`` all 0). Deterministic for a seed."""
    if n < 1:
        raise ValueError(f"n {n}: expected at least one scan")
    geometry = geometry or frog_py.AnchorGrid().geometry
    angles = np.asarray(geometry.beam_angles(), dtype=np.float64)
    near, far, radius = geometry.near, geometry.far, geometry.person_radius
    rng = np.random.default_rng(seed)
    scans = np.empty((n, len(angles)), dtype=np.float32)
    rows, idx, num = [], np.zeros(n, dtype=np.uint32), np.zeros(n, dtype=np.uint32)
    for i in range(n):
        segments, circles, owners, people = _scene(rng, angles.min(), angles.max(), far)
        ranges = ray_segments(angles, segments).min(axis=1) if len(segments) else np.full(len(angles), np.inf)
        hit = np.full(len(angles), -1)
        if len(circles):
            t = ray_circles(angles, circles)
            nearest = t.argmin(axis=1)
            best = t[np.arange(len(angles)), nearest]
            closer = best < ranges
            ranges = np.where(closer, best, ranges)
            hit = np.where(closer, owners[nearest], -1)
        ranges = ranges + rng.normal(0.0, rng.uniform(0.005, 0.03), len(ranges))
        ranges[rng.random(len(ranges)) < rng.uniform(0.0, 0.03)] = np.inf
        ranges = np.where(ranges > far, np.inf, ranges)
        ranges = np.where(ranges < near, np.nan, ranges)
        scans[i] = ranges
        returned = np.isfinite(ranges)
        idx[i] = len(rows)
        for k, (px, py) in enumerate(people):
            dist = float(np.hypot(px, py))
            if dist <= far and int(np.count_nonzero(returned & (hit == k))) >= min_beams:
                angle = float(np.arctan2(py, px))
                rows.append((px, py, radius, dist, angle, np.arctan2(radius, dist)))
        num[i] = len(rows) - idx[i]
    return {
        "scans": scans,
        "timestamps": np.arange(n, dtype=np.float64) * 0.1,
        "circles": np.array(rows, dtype=np.float32).reshape(-1, 6),
        "circle_idx": idx,
        "circle_num": num,
        "split": np.zeros(n, dtype=np.uint8),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m frog_train.second_sim", description=__doc__.split("\n\n")[0])
    p.add_argument("models", nargs="+", help="ONNX models, or 'legs' for the classical baseline")
    p.add_argument("--scans", type=int, default=2000)
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args(argv)
    d = simulate(args.scans, args.seed)
    print(f"{args.scans} scans, {d['circle_num'].mean():.2f} people per scan, {np.mean(d['circle_num'] == 0):.0%} without")
    gt = np.ascontiguousarray(d["circles"][:, :2])
    print("| model | mAP | AP@0.3 | AP@0.5 | mPeak-F1 |")
    print("|---|---|---|---|---|")
    for m in args.models:
        det = frog_py.legs(d["scans"]) if m == "legs" else frog_py.Detector(m, score_threshold=0.01).detect(d["scans"])
        r = frog_py.evaluate(gt, d["circle_idx"], d["circle_num"], *det)
        print(f"| {m} | {r['mean']['ap']:.3f} | {r['ap'][0]:.3f} | {r['ap'][-1]:.3f} | {r['mean']['peak_f1']:.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
