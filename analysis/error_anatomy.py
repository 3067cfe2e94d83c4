"""Where a readout's test errors lie: one-sample slips at label changes, and the rest.

A wrong sample is a *slip* when the class it is given is the true class of the sample just
before or just after it: a label change (an event's start or end, a move from one location
point to the next) predicted one sample early or late. A resampled label changes at the
block (100 control steps, ``sim.resample``) holding the majority of the steps after the
crossing, so which sample carries the change depends on where in its block the crossing
fell; the readings show that only through their block means and the sensor noise. The
remaining errors are the ones timing cannot explain: missed events, false alarms away
from any event, a wrong place. For localisation the report also gives the share of wrong
samples that name a neighbouring point (the prediction one point off).
"""

from __future__ import annotations

import numpy as np

NEIGHBOUR_SPACINGS = 1.25  # a neighbouring point lies within 1.25 x the points' median nearest spacing


def slips(truth: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """(S, T) bool: wrong samples given the true class of the sample before or after.

    ``truth`` (T,) holds the labels (< 0: no label; such samples are never slips);
    ``predicted`` (S, T) the classes given, one row per reservoir."""
    truth, predicted = np.asarray(truth), np.atleast_2d(predicted)
    before = np.concatenate([truth[:1], truth[:-1]])
    after = np.concatenate([truth[1:], truth[-1:]])
    wrong = (predicted != truth) & (truth >= 0)
    return wrong & ((predicted == before) | (predicted == after))


def event_slips(truth: np.ndarray, predicted: np.ndarray, n_events: int) -> np.ndarray:
    """(n_events + 1,) slips summed over reservoirs by the event whose start or end they are at
    (index 0 unused: a slip is at an event's boundary, so one of its classes is an event)."""
    truth, predicted = np.asarray(truth), np.atleast_2d(predicted)
    at = np.maximum(truth[None, :], predicted)[slips(truth, predicted)]
    return np.bincount(at, minlength=n_events + 1)


def neighbour_points(points: np.ndarray) -> np.ndarray:
    """(P, P) bool: point pairs within ``NEIGHBOUR_SPACINGS`` x the median nearest spacing."""
    points = np.asarray(points, np.float64)
    d = np.linalg.norm(points[:, None] - points[None], axis=-1)
    nearest = np.where(np.eye(len(points), dtype=bool), np.inf, d).min(axis=1)
    near = d <= NEIGHBOUR_SPACINGS * np.median(nearest)
    np.fill_diagonal(near, False)
    return near


def anatomy(truth: np.ndarray, predicted: np.ndarray, points: np.ndarray | None = None) -> dict:
    """Means over reservoirs (rows of ``predicted``) of the error, the share of errors that are
    slips, the error left without them and the share of errors naming a neighbouring point
    (locations, given ``points``; None without). Samples without a label (< 0) are left out."""
    truth, predicted = np.asarray(truth), np.atleast_2d(predicted)
    known = truth >= 0
    wrong = (predicted != truth) & known
    slip = slips(truth, predicted)
    n_wrong = np.maximum(wrong.sum(axis=1), 1)
    out = {"error": float(np.mean(wrong.sum(axis=1) / known.sum())),
           "slip_share": float(np.mean(slip.sum(axis=1) / n_wrong)),
           "error_without_slips": float(np.mean((wrong & ~slip).sum(axis=1) / known.sum()))}
    out["neighbour_share"] = None
    if points is not None:
        near = neighbour_points(points)
        named = near[np.where(known, truth, 0)[None, :], np.maximum(predicted, 0)] & wrong & (predicted >= 0)
        out["neighbour_share"] = float(np.mean(named.sum(axis=1) / n_wrong))
    return out


def mean_anatomy(per_trajectory: list[dict]) -> dict:
    """The mean of each figure over trajectories (None where a figure does not apply)."""
    if not per_trajectory:
        return {}
    return {k: None if per_trajectory[0][k] is None else float(np.mean([a[k] for a in per_trajectory]))
            for k in per_trajectory[0]}
