"""Training data: FROG-format files or scenes drawn on the fly, batched, with
augmentations that keep the annotations exact. numpy only (no torch), so
the test command checks it without torch installed.

A data set is the dict ``frog_py.read_dataset`` and ``frog_py.simulate``
return: ``scans`` (N, W) float32, ``circles`` (M, 6), ``circle_idx``,
``circle_num`` (N,), ``split`` (N,) or None.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

import frog_py

TRAIN, VALIDATION = 0, 1


@dataclass
class Batch:
    """Raw ranges ``(B, W)`` and each scan's annotation rows ``(n_i, 6)``."""

    scans: np.ndarray
    circles: list[np.ndarray]

    def flat_circles(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``circles`` in the FROG layout: rows ``(M, 6)``, ``idx``, ``num``."""
        num = np.array([len(c) for c in self.circles], dtype=np.int64)
        idx = np.concatenate([[0], np.cumsum(num)[:-1]]).astype(np.int64)
        rows = np.concatenate(self.circles) if len(self.circles) else np.zeros((0, 6), np.float32)
        return rows.astype(np.float32).reshape(-1, 6), idx, num


def per_scan_circles(data: dict) -> list[np.ndarray]:
    circles, idx, num = data["circles"], data["circle_idx"], data["circle_num"]
    return [circles[int(i) : int(i) + int(n)] for i, n in zip(idx, num)]


def select(data: dict, split: int | None) -> tuple[np.ndarray, list[np.ndarray]]:
    """The scans (and their circles) of one ``split`` (None: every scan; a
    file without ``split`` counts as all training)."""
    scans = data["scans"]
    circles = per_scan_circles(data)
    if split is None:
        return scans, circles
    labels = data.get("split")
    if labels is None:
        keep = np.full(len(scans), split == TRAIN)
    else:
        keep = np.asarray(labels) == split
    rows = np.flatnonzero(keep)
    return scans[rows], [circles[i] for i in rows]


def simulated(
    geometry: "frog_py.ScanGeometry", scans: int, seed: int, scene_length: int = 10, touching_legs: float = 0.0,
    blob_people: float = 0.0,
) -> dict:
    """``scans`` fresh simulated scans; short scenes for variety per batch;
    ``touching_legs`` of the people with their legs together, ``blob_people``
    seen as one wide blob."""
    return frog_py.simulate(
        scans, seed=seed, geometry=geometry, scene_length=scene_length, val_fraction=0.0, touching_legs=touching_legs,
        blob_people=blob_people,
    )


def is_symmetric(geometry: "frog_py.ScanGeometry") -> bool:
    """Whether the field of view is centred on the X axis (a dataset's
    ``angle_min = -fov/2``, up to a LaserScan's float32 rounding), so a
    mirrored scan looks like one of the same robot."""
    centre = geometry.angle_min + (geometry.num_beams - 1) / 2 * geometry.angle_increment
    return abs(centre + geometry.angle_increment / 2) < 1e-6


def mirror(scans: np.ndarray, circles: list[np.ndarray], geometry) -> tuple[np.ndarray, list[np.ndarray]]:
    """Left-right mirror, exact: reversing the beams reflects every point
    about the axis at ``c = angle_min + (W - 1) / 2 * inc`` (``-inc / 2`` for
    a dataset's geometry), so each circle's angle ``a`` becomes ``2c - a``;
    distance, radius and half-angle stay."""
    c = geometry.angle_min + (geometry.num_beams - 1) / 2 * geometry.angle_increment
    out = []
    for rows in circles:
        rows = rows.astype(np.float64).copy()
        angle = 2 * c - np.arctan2(rows[:, 1], rows[:, 0])
        dist = np.hypot(rows[:, 0], rows[:, 1])
        rows[:, 0], rows[:, 1] = dist * np.cos(angle), dist * np.sin(angle)
        rows[:, 4] = np.arctan2(np.sin(angle), np.cos(angle))
        out.append(rows.astype(np.float32))
    return np.ascontiguousarray(scans[:, ::-1]), out


def drop_ranges(scans: np.ndarray, rng: np.random.Generator, max_fraction: float) -> np.ndarray:
    """Range dropout: a random share (up to ``max_fraction``) of each scan's
    beams become ``+inf`` (no return). People stay where they are, so the
    annotations stay exact."""
    if max_fraction <= 0:
        return scans
    share = rng.uniform(0, max_fraction, size=(len(scans), 1))
    out = scans.copy()
    out[rng.uniform(size=scans.shape) < share] = np.inf
    return out


def batches(
    scans: np.ndarray,
    circles: list[np.ndarray],
    batch_size: int,
    rng: np.random.Generator | None,
    geometry=None,
    augment: bool = False,
    dropout: float = 0.02,
) -> Iterator[Batch]:
    """Batches in a shuffled order (``rng``; None keeps file order), with
    mirror (half the batches, when the field of view is symmetric) and range
    dropout when ``augment``."""
    order = np.arange(len(scans)) if rng is None else rng.permutation(len(scans))
    symmetric = geometry is not None and is_symmetric(geometry)
    for start in range(0, len(order), batch_size):
        rows = order[start : start + batch_size]
        batch_scans = scans[rows]
        batch_circles = [circles[i] for i in rows]
        if augment and rng is not None:
            if symmetric and rng.uniform() < 0.5:
                batch_scans, batch_circles = mirror(batch_scans, batch_circles, geometry)
            batch_scans = drop_ranges(batch_scans, rng, dropout)
        yield Batch(np.ascontiguousarray(batch_scans, dtype=np.float32), batch_circles)
