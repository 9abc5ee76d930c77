"""A second scene generator, written apart from ``frog_core::sim`` (none of
its code or settings), to see how models trained on that simulator do on
scenes drawn by other assumptions: ``python -m frog_train.second_sim
--scans 2000 MODEL.onnx ... legs``.

What differs on purpose: every scan is its own scene (no motion: the
timestamps are 0.1 s apart only to be increasing); rooms are rectangles
with doorways; clutter is boxes, poles and four-legged chairs, none
around the sensor and none touching a person; people are two legs that
touch in a quarter of them (one blob, as legs in trousers often read) or
stand up to 0.44 m apart, or, for one in eight, a single wide blob (a
coat or a dress at knee height: ``frog_core::sim`` has none of these, and
a blob that size is also what a bin looks like); range noise is Gaussian
with a per-scan sigma; no mixed pixels. A person is annotated, at the
midpoint of its legs, when at least ``min_beams`` returned beams end on
it and it stands within ``far``.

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


def _array(name: str, value, ndim: int, columns: int | None = None) -> np.ndarray:
    """``value`` as float64 of ``ndim`` dimensions (and ``columns`` columns)."""
    a = np.asarray(value, dtype=np.float64)
    if a.ndim != ndim or (columns is not None and a.shape[1] != columns):
        want = f"(N, {columns})" if columns is not None else "(N,)"
        raise ValueError(f"{name}: expected an array of shape {want}, got {a.shape}")
    return a


def _corners(width: float, depth: float) -> list[tuple[float, float]]:
    """The corners of a ``width`` x ``depth`` rectangle centred on the origin, in order."""
    return [(-width / 2, -depth / 2), (width / 2, -depth / 2), (width / 2, depth / 2), (-width / 2, depth / 2)]


def _rotate(points, centre, turn):
    co, si = np.cos(turn), np.sin(turn)
    return [(centre[0] + co * x - si * y, centre[1] + si * x + co * y) for x, y in points]


def _scene(rng: np.random.Generator, lo: float, hi: float, far: float):
    """Walls and boxes (segments), round things (circles, with the person
    each belongs to or -1) and the people's centres, for beams in ``[lo, hi]``."""
    segments, circles, owners, people = [], [], [], []
    # Rooms up to 24 m or 2.4 far across, so people can stand out to far.
    big = max(24.0, 2.4 * far)
    w, h = rng.uniform(4.0, big), rng.uniform(3.0, big)
    x0, y0 = -rng.uniform(0.4, w - 0.4), -rng.uniform(0.4, h - 0.4)
    corners = [(x0, y0), (x0 + w, y0), (x0 + w, y0 + h), (x0, y0 + h)]
    for k in range(4):
        (ax, ay), (bx, by) = corners[k], corners[(k + 1) % 4]
        # Doorways: a wall of up to three pieces with gaps between them.
        cuts = np.concatenate([[0.0], np.sort(rng.uniform(0, 1, 2 * rng.integers(0, 3))), [1.0]])
        for p, q in zip(cuts[::2], cuts[1::2]):
            segments.append((ax + p * (bx - ax), ay + p * (by - ay), ax + q * (bx - ax), ay + q * (by - ay)))

    clutter = []  # (centre, reach): what people keep clear of

    def inside(reach):
        # In the room, and not around or against the sensor.
        for _ in range(50):
            p = rng.uniform(x0 + 0.3, x0 + w - 0.3), rng.uniform(y0 + 0.3, y0 + h - 0.3)
            if np.hypot(*p) > reach + 0.3:
                clutter.append((p, reach))
                return p
        return None

    for _ in range(rng.integers(0, 5)):  # boxes: cabinets, bins, crates
        bw, bd = rng.uniform(0.2, 1.6), rng.uniform(0.2, 0.8)
        if (centre := inside(np.hypot(bw, bd) / 2)) is None:
            continue
        pts = _rotate(_corners(bw, bd), centre, rng.uniform(0, np.pi))
        segments.extend((*pts[k], *pts[(k + 1) % 4]) for k in range(4))
    for _ in range(rng.integers(0, 8)):
        if rng.random() < 0.5:  # a pole, a bin, a pillar
            r = rng.uniform(0.02, 0.3)
            if (centre := inside(r)) is None:
                continue
            circles.append((*centre, r))
            owners.append(-1)
        else:  # a chair: four thin legs
            side, r = rng.uniform(0.3, 0.6), rng.uniform(0.01, 0.035)
            if (centre := inside(side / np.sqrt(2) + r)) is None:
                continue
            for p in _rotate(_corners(side, side), centre, rng.uniform(0, np.pi)):
                circles.append((*p, r))
                owners.append(-1)
    for _ in range(rng.integers(0, 9)):
        for _ in range(20):
            dist, angle = rng.uniform(min(0.6, far / 2), 1.05 * far), rng.uniform(lo, hi)
            px, py = dist * np.cos(angle), dist * np.sin(angle)
            free = all(np.hypot(px - q[0], py - q[1]) > 0.7 for q in people)
            free = free and all(np.hypot(px - c[0], py - c[1]) > reach + 0.35 for c, reach in clutter)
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
        # Half the stance: the legs touch at `leg`.
        half = leg if rng.random() < 0.25 else rng.uniform(leg, 0.22)
        for p in _rotate([(-half, 0.0), (half, 0.0)], (px, py), rng.uniform(0, np.pi)):
            circles.append((*p, leg))
            owners.append(k)
    return (np.array(segments, dtype=np.float64).reshape(-1, 4), np.array(circles, dtype=np.float64).reshape(-1, 3),
            np.array(owners, dtype=np.int64), np.array(people, dtype=np.float64).reshape(-1, 2))


def cast(angles: np.ndarray, segments: np.ndarray, circles: np.ndarray, owners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free range of each beam (``inf``: nothing hit) and what it hit
    (the owner of the circle, ``-1`` for a segment, clutter or nothing).
    ``angles`` ``(W,)``, ``segments`` ``(K, 4)``, ``circles`` ``(L, 3)``
    (radius > 0), ``owners`` ``(L,)`` integers (-1: no person)."""
    angles = _array("angles", angles, 1)
    segments = _array("segments", segments, 2, 4)
    circles = _array("circles", circles, 2, 3)
    owners = np.asarray(owners)
    if owners.shape != (len(circles),) or (owners.size and not np.issubdtype(owners.dtype, np.integer)):
        raise ValueError(f"owners: expected {len(circles)} integers (one per circle), got {owners.dtype} {owners.shape}")
    owners = owners.astype(np.int64)
    if (circles[:, 2] <= 0).any():
        raise ValueError("circles: every radius (column 2) must be > 0")
    ranges = ray_segments(angles, segments).min(axis=1) if len(segments) else np.full(len(angles), np.inf)
    hit = np.full(len(angles), -1, dtype=np.int64)
    if len(circles):
        t = ray_circles(angles, circles)
        nearest = t.argmin(axis=1)
        best = t[np.arange(len(angles)), nearest]
        closer = best < ranges
        ranges = np.where(closer, best, ranges)
        hit = np.where(closer, owners[nearest], -1)
    return ranges, hit


def annotations(ranges: np.ndarray, hit: np.ndarray, people: np.ndarray, far: float, radius: float,
                min_beams: int) -> list[tuple]:
    """The ``circles`` rows (SPEC 2: x, y, radius, distance, angle,
    half-angle) of the people at most ``far`` away on whom at least
    ``min_beams`` beams with a return (a finite range) end. Column 2 is
    the geometry's person radius for everyone, as FROG's files have it
    (``frog_core::sim`` writes each person's own extent there instead; no
    metric reads it)."""
    ranges = _array("ranges", ranges, 1)
    people = _array("people", people, 2, 2)
    hit = np.asarray(hit)
    if hit.shape != ranges.shape:
        raise ValueError(f"hit: expected one owner per beam {ranges.shape}, got {hit.shape}")
    if min_beams < 1:
        raise ValueError(f"min_beams {min_beams}: expected >= 1 (0 would annotate people nobody can see)")
    returned = np.isfinite(ranges)
    rows = []
    for k, (px, py) in enumerate(people):
        dist = float(np.hypot(px, py))
        if dist <= far and int(np.count_nonzero(returned & (hit == k))) >= min_beams:
            rows.append((px, py, radius, dist, float(np.arctan2(py, px)), float(np.arctan2(radius, dist))))
    return rows


def simulate(n: int, seed: int = 0, geometry: "frog_py.ScanGeometry | None" = None, min_beams: int = 3) -> dict:
    """``n`` scans of independent scenes, with the keys of ``frog_py.simulate``
    (``scans``, ``timestamps``, ``circles`` (M, 6), ``circle_idx``,
    ``circle_num``, ``split`` all 0, ``geometry``, ``settings``: a line
    naming this generator). Deterministic for a seed (any integer >= 0).

    Raises ``ValueError`` for ``n`` outside 1..=1,000,000 or not an
    integer, a negative seed, ``min_beams`` below 1."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= 1_000_000:
        raise ValueError(f"n {n!r}: expected a whole number of scans, 1 to 1,000,000")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed {seed!r}: expected an integer >= 0")
    if isinstance(min_beams, bool) or not isinstance(min_beams, (int, np.integer)) or min_beams < 1:
        raise ValueError(f"min_beams {min_beams!r}: expected an integer >= 1 (0 would annotate people nobody can see)")
    if geometry is None:
        geometry = frog_py.AnchorGrid().geometry
    elif not isinstance(geometry, frog_py.ScanGeometry):
        raise TypeError(f"geometry: expected a frog_py.ScanGeometry or None, got {type(geometry).__name__}")
    angles = np.asarray(geometry.beam_angles(), dtype=np.float64)
    near, far, radius = geometry.near, geometry.far, geometry.person_radius
    rng = np.random.default_rng(seed)
    scans = np.empty((n, len(angles)), dtype=np.float32)
    rows, idx, num = [], np.zeros(n, dtype=np.uint32), np.zeros(n, dtype=np.uint32)
    for i in range(n):
        segments, circles, owners, people = _scene(rng, angles.min(), angles.max(), far)
        ranges, hit = cast(angles, segments, circles, owners)
        ranges = ranges + rng.normal(0.0, rng.uniform(0.005, 0.03), len(ranges))
        ranges[rng.random(len(ranges)) < rng.uniform(0.0, 0.03)] = np.inf
        ranges = np.where(ranges > far, np.inf, ranges)
        ranges = np.where(ranges < near, np.nan, ranges)
        scans[i] = ranges
        idx[i] = len(rows)
        rows.extend(annotations(ranges, hit, people, far, radius, min_beams))
        num[i] = len(rows) - idx[i]
    return {
        "scans": scans,
        "timestamps": np.arange(n, dtype=np.float64) * 0.1,
        "circles": np.array(rows, dtype=np.float32).reshape(-1, 6),
        "circle_idx": idx,
        "circle_num": num,
        "split": np.zeros(n, dtype=np.uint8),
        "geometry": geometry,
        "settings": f"frog_train.second_sim seed {seed}, min_beams {min_beams}",
    }


def main(argv: list[str] | None = None) -> int:
    from .geometry import geometry_from_text

    p = argparse.ArgumentParser(prog="python -m frog_train.second_sim", description=__doc__.split("\n\n")[0])
    p.add_argument("models", nargs="+", help="ONNX models, or 'legs' for the classical baseline")
    p.add_argument("--scans", type=int, default=2000)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--geometry", default=None,
                   help="frog, drow, 360 or W,FOV_DEG,NEAR,FAR (default: the first model's, from its metadata; FROG for legs)")
    args = p.parse_args(argv)
    if not 1 <= args.scans <= 1_000_000:
        p.error(f"--scans {args.scans}: expected 1 to 1,000,000")
    if args.seed < 0:
        p.error(f"--seed {args.seed}: expected an integer >= 0")
    try:
        detectors = {}
        if args.geometry is not None:
            geometry = geometry_from_text(args.geometry)
        elif args.models[0] != "legs":
            # The first model's own geometry: loaded once, used as it is.
            detectors[args.models[0]] = frog_py.Detector(args.models[0], score_threshold=0.01)
            geometry = detectors[args.models[0]].geometry
        else:
            geometry = frog_py.AnchorGrid().geometry
        for m in args.models:
            if m != "legs" and m not in detectors:
                detectors[m] = frog_py.Detector(m, geometry=geometry, score_threshold=0.01)
        d = simulate(args.scans, args.seed, geometry)
    except (ValueError, OSError, RuntimeError) as e:
        p.error(str(e))
    if d["circle_num"].sum() == 0:
        p.error(f"no person annotated in {args.scans} scans (fewer than 3 beams reach anyone with this geometry?): "
                "the metrics are undefined")
    print(f"{args.scans} scans of {geometry.num_beams} beams, {d['circle_num'].mean():.2f} people per scan, "
          f"{np.mean(d['circle_num'] == 0):.0%} without")
    gt = np.ascontiguousarray(d["circles"][:, :2])
    print("| model | mAP | AP@0.3 | AP@0.5 | mPeak-F1 |")
    print("|---|---|---|---|---|")
    for m in args.models:
        det = frog_py.legs(d["scans"], geometry) if m == "legs" else detectors[m].detect(d["scans"])
        # People stand out to far: count detections as far out.
        r = frog_py.evaluate(gt, d["circle_idx"], d["circle_num"], *det, max_range=max(10.0, geometry.far))
        print(f"| {m} | {r['mean']['ap']:.3f} | {r['ap'][0]:.3f} | {r['ap'][-1]:.3f} | {r['mean']['peak_f1']:.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
