"""Losses of the FROG paper: objectness and segmentation by BCE + Dice, box
regression by a correct smooth-L1 on positive anchors only (the released
Keras loss had its two branches swapped)."""

from __future__ import annotations

import math

import torch
from torch.nn import functional as F

SMOOTH_L1_BETA = 1.0 / 9.0


def dice_loss(logits: torch.Tensor, target: torch.Tensor, eps: float = 1.0) -> torch.Tensor:
    """``1 - (2 |p t| + eps) / (|p| + |t| + eps)`` over the whole batch."""
    p = torch.sigmoid(logits)
    return 1.0 - (2.0 * (p * target).sum() + eps) / (p.sum() + target.sum() + eps)


def hard_weighted_bce(logits: torch.Tensor, target: torch.Tensor, weight: torch.Tensor | None, gamma: float) -> torch.Tensor:
    """BCE with each element weighted by ``|target - p| ** gamma`` (the focal
    loss's modulation, in the form that also takes soft targets), as a
    weighted *mean*: ``sum(m w bce) / sum(m w)`` with the modulation ``m``
    held constant (not differentiated). ``gamma`` 0 is the plain (weighted)
    BCE, computed as before the option, bit for bit, gradients included.

    Divided by its own weights, the term is the BCE of the anchors the
    network gets wrong, whatever their number: the thousands of empty
    anchors it already scores near 0 no longer dilute the few hard ones
    (clutter scored like a person, people scored like clutter). So its
    scale is that of the hard anchors' BCE, not the plain mean's: on a
    mostly right grid at gamma 2 tens of times the plain mean (a review
    measured 1.05 against 0.029, the gradient about 100 times), which in
    effect weighs Dice and the regression less; and it keeps that scale as
    training improves (the divisor shrinks with the errors). Under
    ``torchrun`` each process normalises by its own batch's weights before
    the gradients are averaged. The shipped LFE-PPN of 20 Dec (fifth
    session) was fine-tuned with gamma 2 (models/README.md)."""
    if not (gamma >= 0 and math.isfinite(gamma)):
        raise ValueError(f"focal gamma {gamma}: expected a finite exponent >= 0")
    if gamma == 0:
        return F.binary_cross_entropy_with_logits(logits, target, weight=weight)
    bce = F.binary_cross_entropy_with_logits(logits, target, reduction="none")
    if weight is not None:
        bce = bce * weight
    with torch.no_grad():
        m = (target - torch.sigmoid(logits)).abs().pow(gamma)
        total = (m * weight).sum() if weight is not None else m.sum()
    return (m * bce).sum() / total.clamp_min(1e-12)


def bce_dice(logits: torch.Tensor, target: torch.Tensor, bce_weight: torch.Tensor | None = None,
             focal_gamma: float = 0.0) -> torch.Tensor:
    """BCE (each element weighted by ``bce_weight`` when given; hard cells
    weighted more with ``focal_gamma`` > 0, :func:`hard_weighted_bce`) + Dice."""
    return hard_weighted_bce(logits, target, bce_weight, focal_gamma) + dice_loss(logits, target)


def ppn_loss(grid: torch.Tensor, target: torch.Tensor, regression_weight: float = 1.0,
             positive_weight: torch.Tensor | None = None, soft_dice: bool = False, focal_gamma: float = 0.0):
    """``grid`` ``(B, S, A, 3)`` with an objectness logit, ``target`` from
    ``AnchorGrid.encode``, optionally with a fourth channel: a soft
    objectness to learn instead of channel 0's labels, by the BCE alone
    (whose optimum is the target itself; Dice's is not: it pushes every
    cell above about half its coefficient to 1 and the rest to 0, which
    would flatten the soft target back into a blob). Returns ``(total,
    objectness, regression)``. ``soft_dice``: BCE + Dice on the soft
    target all the same (``--objectness-target overlap-dice``): Dice then
    sharpens it, towards 1 above an overlap of about 0.4 (within about
    0.5 m of the person) and 0 below, the BCE keeping the order at the
    edge: in effect a tighter positive region than the labels'.

    ``positive_weight`` ``(A,)``: the BCE weight of a positive anchor at each
    anchor distance (negatives weigh 1). A person's positive anchors are the
    polar cells within 1.5 radii of it, and a cell's width grows with its
    distance: a person at 1.5 m has about 110 of them, one at 9.5 m about
    16. Weighting positives by their distance makes every person weigh about
    the same in the BCE, where the plain loss taught the network that far
    people hardly matter (it found 11% of those beyond 8 m, LFE-Peaks 48%).
    The Dice term stays unweighted (a set overlap: it already counts each
    positive cell once, whatever the range), and so does the regression.

    ``focal_gamma``: the objectness BCE weights each anchor by how wrong
    the network is on it (:func:`hard_weighted_bce`); 0, the default, is
    the plain BCE."""
    logits, labels = grid[..., 0], target[..., 0]
    if soft_dice and target.shape[-1] <= 3:
        raise ValueError("soft_dice: the target has no soft objectness channel (expected (B, S, A, 4))")
    weight = None
    if positive_weight is not None:
        weight = torch.where(labels > 0.5, positive_weight.to(logits.dtype), torch.ones_like(logits))
    if target.shape[-1] > 3 and soft_dice:
        objectness = bce_dice(logits, target[..., 3], weight, focal_gamma)
    elif target.shape[-1] > 3:
        # Soft objectness: BCE only (the labels of channel 0 still choose
        # the anchors the regression trains on).
        objectness = hard_weighted_bce(logits, target[..., 3], weight, focal_gamma)
    else:
        objectness = bce_dice(logits, labels, weight, focal_gamma)
    positive = labels > 0.5
    if positive.any():
        regression = F.smooth_l1_loss(grid[..., 1:][positive], target[..., 1:3][positive], beta=SMOOTH_L1_BETA)
    else:
        regression = grid[..., 1:].sum() * 0.0
    return objectness + regression_weight * regression, objectness, regression


def segmentation_loss(logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Per-beam BCE + Dice (LFE-Peaks)."""
    return bce_dice(logits, labels)
