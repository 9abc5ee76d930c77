"""Straightforward numpy implementations of SPEC sections 1, 4 and 6 and of
LFE-Peaks on top of ``scipy.signal.find_peaks``.

They are written from the specification, not from the Rust code, and serve
as test oracles for ``frog_py`` and as the baselines of ``bench.py``. Clarity
over speed, except ``frog_curve_numpy``, which is the vectorised numpy
version of the FROG protocol a Python user would write.
"""

from __future__ import annotations

import math

import numpy as np

FROG = dict(num_beams=720, fov=math.pi, near=0.2, far=10.0, radius=0.4)
DROW = dict(num_beams=450, fov=math.radians(225.0), near=0.2, far=15.0, radius=0.35)


# ---------------------------------------------------------------- SPEC 1


def normalize(scans, near=0.2, far=10.0):
    """``1 - clip(r', near, far) / far``; +inf -> 100, NaN and -inf -> 0."""
    r = np.asarray(scans, dtype=np.float64).copy()
    r[np.isposinf(r)] = 100.0
    r[np.isnan(r) | np.isneginf(r)] = 0.0
    return (1.0 - np.clip(r, near, far) / far).astype(np.float32)


def beam_angles(num_beams=720, fov=math.pi):
    return -fov / 2.0 + np.arange(num_beams) * (fov / num_beams)


# ---------------------------------------------------------------- SPEC 6


class Grid:
    """The anchor grid of SPEC section 6, float64 throughout."""

    def __init__(self, num_beams=720, fov=math.pi, near=0.2, far=10.0, radius=0.4, angle_min=None):
        angle_min = -fov / 2.0 if angle_min is None else angle_min
        self.S = num_beams // 6
        self.A = int(math.floor((far - near) / (0.8 * radius)))
        self.radius = radius
        self.depth = (far - near) / self.A
        self.sector_angle = angle_min + (np.arange(self.S) + 0.5) * (fov / self.S)
        self.anchor_dist = near + (np.arange(self.A) + 0.5) * self.depth
        self.cx = self.anchor_dist[None, :] * np.cos(self.sector_angle[:, None])
        self.cy = self.anchor_dist[None, :] * np.sin(self.sector_angle[:, None])

    def encode(self, gt, positive_overlap=0.25):
        """Targets ``(S, A, 3)`` float32 of one scan's ground truth ``(n, 2)``."""
        out = np.zeros((self.S, self.A, 3), dtype=np.float32)
        gt = np.asarray(gt, dtype=np.float32).reshape(-1, 2)
        if len(gt) == 0:
            return out
        gx, gy = gt[:, 0].astype(np.float64), gt[:, 1].astype(np.float64)
        dx = self.cx[..., None] - gx
        dy = self.cy[..., None] - gy
        overlap = np.maximum(0.0, 1.0 - np.sqrt(dx * dx + dy * dy) / (2.0 * self.radius))
        best = overlap.max(axis=-1)
        best_gt = overlap.argmax(axis=-1)  # first maximum: lower index wins ties
        positive = best >= positive_overlap
        for g in range(len(gt)):
            top = overlap[..., g].max()
            if top > 0:
                positive |= overlap[..., g] == top
        dist = np.hypot(gx, gy)[best_gt]
        angle = np.arctan2(gy, gx)[best_gt]
        dd = (dist - self.anchor_dist[None, :]) / self.depth
        dl = wrap(angle - self.sector_angle[:, None]) * self.anchor_dist[None, :] / self.depth
        out[..., 0] = positive
        out[..., 1] = np.where(positive, dd, 0.0)
        out[..., 2] = np.where(positive, dl, 0.0)
        return out

    def decode(self, grid, threshold=0.01, nms_distance=None, vote_radius=0.0):
        """Rows ``score, x, y`` (float32) of one scan's output ``(S, A, 3)``;
        ``vote_radius`` > 0: each kept row moved to the score-weighted mean
        of the candidates (score >= min(threshold, 0.01), above 0) strictly closer."""
        nms_distance = 2.0 * self.radius if nms_distance is None else nms_distance
        grid = np.asarray(grid, dtype=np.float32)
        score = grid[..., 0].ravel()
        dist = self.anchor_dist[None, :] + grid[..., 1].astype(np.float64) * self.depth
        angle = self.sector_angle[:, None] + grid[..., 2].astype(np.float64) * self.depth / self.anchor_dist[None, :]
        x = (dist * np.cos(angle)).astype(np.float32).ravel()
        y = (dist * np.sin(angle)).astype(np.float32).ravel()
        cand = np.flatnonzero(score >= threshold)
        cand = cand[np.lexsort((cand, -score[cand].astype(np.float64)))]
        rows = np.stack([score[cand], x[cand], y[cand]], axis=1)
        kept = nms(rows, nms_distance)
        if vote_radius > 0:
            voters = np.flatnonzero((score >= max(min(threshold, 0.01), 0.0)) & (score > 0))
            vx, vy = x[voters].astype(np.float64), y[voters].astype(np.float64)
            w = score[voters].astype(np.float64)
            for row in kept:
                near = np.hypot(vx - float(row[1]), vy - float(row[2])) < vote_radius
                if w[near].sum() > 0:
                    row[1] = np.float32((w[near] * vx[near]).sum() / w[near].sum())
                    row[2] = np.float32((w[near] * vy[near]).sum() / w[near].sum())
        return kept


def wrap(a):
    """Angle differences into [-pi, pi): the short way round (360-degree and
    rotated scanners put people on both sides of the +-pi seam)."""
    a = np.asarray(a, dtype=np.float64)
    return np.where((a >= -math.pi) & (a < math.pi), a, np.mod(a + math.pi, 2 * math.pi) - math.pi)


def nms(rows, min_distance):
    """Greedy NMS over rows already in priority order."""
    kept = []
    for row in rows:
        if all(math.hypot(float(row[1]) - float(k[1]), float(row[2]) - float(k[2])) >= min_distance for k in kept):
            kept.append(row)
    return np.array(kept, dtype=np.float32).reshape(-1, 3)


# ---------------------------------------------------------------- LFE-Peaks


def lfe_peaks(ranges, confidence, num_beams=720, fov=math.pi, near=0.2, far=10.0, radius=0.4, score="peak"):
    """LFE-Peaks of one scan with SciPy: peaks, closest-point centres, merge.
    ``score="mean"``: the mean confidence (NaN as 0) over all of a person's
    points, sorted by descending score (stable)."""
    from scipy.signal import find_peaks

    ranges = np.asarray(ranges, dtype=np.float32)
    conf = np.asarray(confidence, dtype=np.float32)
    peaks, props = find_peaks(conf.astype(np.float64), height=0.01, prominence=0.1, width=1, rel_height=0.5)
    angles = beam_angles(num_beams, fov)
    r64 = ranges.astype(np.float64)
    with np.errstate(invalid="ignore"):
        px = (r64 * np.cos(angles)).astype(np.float32).astype(np.float64)
        py = (r64 * np.sin(angles)).astype(np.float32).astype(np.float64)
    valid = np.isfinite(r64) & (r64 >= near) & (r64 <= far)
    candidates = []  # (score, x, y, points)
    for k, p in enumerate(peaks):
        lo = max(int(math.ceil(props["left_ips"][k])), 0)
        hi = min(int(math.floor(props["right_ips"][k])), len(ranges) - 1)
        beams = np.arange(lo, hi + 1)
        beams = beams[valid[beams]]
        if len(beams) == 0:
            continue
        anchor = beams[np.argmin(ranges[beams])]
        close = np.sqrt((px[beams] - px[anchor]) ** 2 + (py[beams] - py[anchor]) ** 2) <= radius
        members = beams[close]
        csum = float(np.nan_to_num(conf[members].astype(np.float64), nan=0.0).sum())
        candidates.append((float(conf[p]), px[members].mean(), py[members].mean(), len(members), csum))
    # Descending score, ties by peak order.
    order = sorted(range(len(candidates)), key=lambda i: (-candidates[i][0], i))
    groups = []  # [seed x, seed y, sum wx, sum wy, points, score]
    for i in order:
        s, x, y, n, csum = candidates[i]
        x32, y32 = float(np.float32(x)), float(np.float32(y))
        for g in groups:
            if math.hypot(x32 - g[0], y32 - g[1]) < 1.5 * radius:
                g[2] += n * x32
                g[3] += n * y32
                g[4] += n
                g[6] += csum
                break
        else:
            groups.append([x32, y32, n * x32, n * y32, n, s, csum])
    if score == "mean":
        rows = [[np.float32(g[6] / g[4]), g[2] / g[4], g[3] / g[4]] for g in groups]
        rows.sort(key=lambda r: -float(r[0]))
    else:
        rows = [[g[5], g[2] / g[4], g[3] / g[4]] for g in groups]
    return np.array(rows, dtype=np.float32).reshape(-1, 3)


# ---------------------------------------------------------------- SPEC 4


def split(items, idx, num):
    return [items[int(i) : int(i) + int(n)] for i, n in zip(idx, num)]


def filter_detections(det, idx, num, min_score=0.01, max_range=10.0):
    """SPEC 3: drop score < min_score or hypot(x, y) > max_range, per scan."""
    idx, num = np.asarray(idx, np.int64), np.asarray(num, np.int64)
    scan = np.repeat(np.arange(len(num)), num)
    rows = np.repeat(idx - (np.cumsum(num) - num), num) + np.arange(int(num.sum()))
    det = det[rows]
    keep = (det[:, 0] >= min_score) & (np.hypot(det[:, 1].astype(np.float64), det[:, 2].astype(np.float64)) <= float(np.float32(max_range)))
    kept_num = np.bincount(scan[keep], minlength=len(num)).astype(np.int64)
    return det[keep], np.cumsum(kept_num) - kept_num, kept_num


def frog_credits_literal(gt, dets, d):
    """SPEC 4 step 1 literally: recompute TP after every admission."""
    d = np.float32(d)
    order = sorted(range(len(dets)), key=lambda i: (-float(dets[i, 0]), i))
    if len(gt) == 0:
        return order, [0] * len(order)
    credits, previous = [], 0
    for k in range(1, len(order) + 1):
        admitted = dets[order[:k]]
        dx = admitted[:, None, 1] - gt[None, :, 0]
        dy = admitted[:, None, 2] - gt[None, :, 1]
        dist = np.sqrt(dx * dx + dy * dy)  # float32
        nearest = dist.argmin(axis=1)
        nd = dist[np.arange(k), nearest]
        visit = sorted(range(k), key=lambda j: (nd[j], j))
        taken, tp = set(), 0
        for j in visit:
            if nd[j] > d:
                break
            if nearest[j] in taken:
                continue
            taken.add(nearest[j])
            tp += 1
        credits.append(tp - previous)
        previous = tp
    return order, credits


def curve_from_credits(scores, credits, total_gt):
    """Points at the last detection of every run of equal scores (SPEC 4)."""
    scores = np.asarray(scores, dtype=np.float32)
    order = np.argsort(-scores.astype(np.float64), kind="stable")
    s = scores[order]
    cum = np.cumsum(np.asarray(credits, dtype=np.float64)[order])
    last = np.flatnonzero(np.append(s[1:] != s[:-1], True))
    precision = cum[last] / (last + 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        recall = cum[last] / float(total_gt)
    return recall.astype(np.float32), precision.astype(np.float32), s[last]


def frog_curve_literal(gt, gt_idx, gt_num, det, det_idx, det_num, d):
    """The FROG curve with the literal per-scan recomputation (slow)."""
    scores, credits = [], []
    for g, rows in zip(split(gt, gt_idx, gt_num), split(det, det_idx, det_num)):
        order, c = frog_credits_literal(g, rows, d)
        scores.extend(rows[order, 0])
        credits.extend(c)
    return curve_from_credits(scores, credits, int(np.sum(gt_num)))


def frog_curve_numpy(gt, gt_idx, gt_num, det, det_idx, det_num, distances):
    """The FROG curves at several distances, vectorised over all scans.

    Uses the closed form of SPEC 4 step 1: a detection is credited iff its
    nearest ground truth is within ``d`` and no earlier-admitted detection of
    its scan within ``d`` has the same nearest ground truth.
    """
    gt_idx, gt_num = np.asarray(gt_idx, np.int64), np.asarray(gt_num, np.int64)
    det_idx, det_num = np.asarray(det_idx, np.int64), np.asarray(det_num, np.int64)
    det_scan = np.repeat(np.arange(len(det_num)), det_num)
    rows = np.concatenate([np.arange(i, i + n) for i, n in zip(det_idx, det_num)]) if len(det_num) else np.zeros(0, np.int64)
    dets = det[rows]
    # Admission order: by scan, then descending score, then file order.
    adm = np.lexsort((np.arange(len(dets)), -dets[:, 0].astype(np.float64), det_scan))
    dets, det_scan = dets[adm], det_scan[adm]
    counts = gt_num[det_scan]
    pair_det = np.repeat(np.arange(len(dets)), counts)
    pair_local = np.arange(len(pair_det)) - np.repeat(np.cumsum(counts) - counts, counts)
    pair_gt = gt_idx[det_scan][pair_det] + pair_local
    dx = dets[pair_det, 1] - gt[pair_gt, 0]
    dy = dets[pair_det, 2] - gt[pair_gt, 1]
    dist = np.sqrt(dx * dx + dy * dy)
    first = np.lexsort((pair_local, dist, pair_det))
    first = first[np.append(True, pair_det[first][1:] != pair_det[first][:-1])] if len(first) else first
    has_gt = counts > 0
    nearest = np.full(len(dets), -1, np.int64)
    nearest_dist = np.full(len(dets), np.inf, np.float32)
    nearest[pair_det[first]] = pair_gt[first]
    nearest_dist[pair_det[first]] = dist[first]
    curves = []
    total = int(gt_num.sum())
    for d in distances:
        within = np.flatnonzero(has_gt & (nearest_dist <= np.float32(d)))
        credits = np.zeros(len(dets), np.int64)
        _, firsts = np.unique(nearest[within], return_index=True)
        credits[within[firsts]] = 1
        curves.append(curve_from_credits(dets[:, 0], credits, total))
    return curves


def metrics(recall, precision, threshold, ap_points=101):
    """AP (interpolated), Peak-F1 with its threshold, and the FROG EER."""
    r, p = recall.astype(np.float64), precision.astype(np.float64)
    ap = float(np.mean([p[r >= t].max() if np.any(r >= t) else 0.0 for t in np.linspace(0.0, 1.0, ap_points)]))
    rf, pf = recall.astype(np.float32), precision.astype(np.float32)
    f1 = 2 * pf * rf / np.clip(pf + rf, np.float32(1e-16), np.float32(2 + 1e-16))
    k = int(np.argmax(f1))
    q = max(int(np.argmax(p != 0)), int(np.argmax(r != 0)))
    e = q + int(np.argmin(np.abs(p[q:] - r[q:])))
    return dict(ap=ap, peak_f1=float(f1[k]), peak_f1_threshold=float(threshold[k]), eer=float((p[e] + r[e]) / 2))
