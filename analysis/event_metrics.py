"""Event-level figures of a detector, beside the per-sample error (exp. 1-2).

An *event* is a run of consecutive samples with the same event label (> 0). It is
detected when the detector predicts that event's class at least once within one sample
of the run (from one sample before its first to one after its last). A *false alarm* is a
run of consecutive samples predicted as one event class that overlaps no labelled run of
that class widened by one sample. A corridor traverse (one end to the other) crosses the
middle of the corridor once, so traverses are counted as the labelled runs of the
middle-line events (E2 and E4 in the shipped corridor worlds).
"""

from __future__ import annotations

import numpy as np


def runs(labels: np.ndarray) -> list[tuple[int, int, int]]:
    """(class, first, last) of every run of equal labels > 0 in a 1-D sequence."""
    labels = np.asarray(labels)
    edges = np.flatnonzero(np.diff(labels) != 0) + 1
    starts = np.concatenate([[0], edges])
    stops = np.concatenate([edges, [len(labels)]]) - 1
    return [(int(labels[a]), int(a), int(b)) for a, b in zip(starts, stops) if labels[a] > 0]


def event_figures(truth: np.ndarray, predicted: np.ndarray, traverse_classes: tuple[int, ...] = (2, 4)) -> dict:
    """Detected events, false alarms and traverses of one predicted sequence (1-D each)."""
    truth, predicted = np.asarray(truth), np.asarray(predicted)
    n = len(truth)
    true_runs, pred_runs = runs(truth), runs(predicted)
    detected = 0
    for cls, a, b in true_runs:
        lo, hi = max(0, a - 1), min(n, b + 2)
        detected += bool(np.any(predicted[lo:hi] == cls))
    widened = np.zeros((max(int(truth.max(initial=0)), int(predicted.max(initial=0))) + 1, n), bool)
    for cls, a, b in true_runs:
        widened[cls, max(0, a - 1):min(n, b + 2)] = True
    false_alarms = sum(not widened[cls, a:b + 1].any() for cls, a, b in pred_runs)
    traverses = sum(cls in traverse_classes for cls, _, _ in true_runs)
    return {"events": len(true_runs), "detected": detected, "false_alarms": false_alarms, "traverses": traverses}


def mean_event_figures(truth: np.ndarray, predicted: np.ndarray) -> dict:
    """Over reservoirs (predicted (S, T)): the mean fraction of events detected and the mean
    false alarms per traverse."""
    each = [event_figures(truth, p) for p in np.atleast_2d(predicted)]
    detected = np.mean([f["detected"] / max(f["events"], 1) for f in each])
    per_traverse = np.mean([f["false_alarms"] / max(f["traverses"], 1) for f in each])
    return {"events": each[0]["events"], "traverses": each[0]["traverses"],
            "detected_fraction": float(detected), "false_alarms_per_traverse": float(per_traverse)}
