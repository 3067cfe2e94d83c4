"""Where a readout's test errors lie: one-sample slips at label changes, and the rest.

A wrong sample is a *slip* when its labels are shifted by one sample there: the class it is
given is the true class of the sample just before or after it, and its own true class is
given to the sample just before or after it. A label change (an event's start or end, a move
from one location point to the next) predicted one sample early or late makes one slip; an
event missed as a whole makes none. A resampled label changes at the block (100 control
steps, ``sim.resample``) holding the majority of the steps after the crossing, so which
sample carries the change depends on where in its block the crossing fell; the readings show
that only through their block means and the sensor noise. The remaining errors are the ones
timing does not explain: missed events, false alarms away from any event, a wrong place. For
localisation the share of wrong samples that name a neighbouring point (the prediction one
point off) is given too.
"""

from __future__ import annotations

import numpy as np

NEIGHBOUR_SPACINGS = 1.25  # a neighbouring point lies within 1.25 x the points' median nearest spacing


def _neighbours(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The values of the sample before and after along the last axis (the ends repeat)."""
    return (np.concatenate([x[..., :1], x[..., :-1]], axis=-1),
            np.concatenate([x[..., 1:], x[..., -1:]], axis=-1))


def slips(truth: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """(S, T) bool: wrong samples whose labels are shifted by one sample (module docstring).

    ``truth`` (T,) holds the labels (< 0: no label; such samples are never slips);
    ``predicted`` (S, T) the classes given, one row per reservoir."""
    truth, predicted = np.asarray(truth), np.atleast_2d(predicted)
    true_before, true_after = _neighbours(truth)
    given_before, given_after = _neighbours(predicted)
    wrong = (predicted != truth) & (truth >= 0)
    takes_a_neighbours = (predicted == true_before) | (predicted == true_after)
    given_to_a_neighbour = (given_before == truth) | (given_after == truth)
    return wrong & takes_a_neighbours & given_to_a_neighbour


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
    out = {"out_of_fold_error": float(np.mean(wrong.sum(axis=1) / known.sum())),
           "slip_share": float(np.mean(slip.sum(axis=1) / n_wrong)),
           "error_without_slips": float(np.mean((wrong & ~slip).sum(axis=1) / known.sum()))}
    out["neighbour_share"] = None
    if points is not None:
        near = neighbour_points(points)
        named = near[np.where(known, truth, 0)[None, :], predicted] & wrong     # classes given are >= 0
        out["neighbour_share"] = float(np.mean(named.sum(axis=1) / n_wrong))
    return out


def mean_anatomy(per_trajectory: list[dict]) -> dict:
    """The mean of each figure over trajectories (None where a figure does not apply)."""
    if not per_trajectory:
        return {}
    return {k: None if per_trajectory[0][k] is None else float(np.mean([a[k] for a in per_trajectory]))
            for k in per_trajectory[0]}
