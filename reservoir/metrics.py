"""Error rates from confusion counts [..., true, predicted] (numpy, on the host).

The error is the fraction of samples whose predicted class differs from the true one
(sec. 4: "the number of mispredicted observations"). For event detection (class 0 =
no event) also: the error of always answering "no event", the hit rate (event samples
predicted as their own event) and the false-alarm rate (no-event samples predicted as
some event).
"""

from __future__ import annotations

import numpy as np


def _ratio(num, den):
    num, den = np.asarray(num, np.float64), np.asarray(den, np.float64)
    return np.divide(num, den, out=np.full(np.broadcast(num, den).shape, np.nan), where=den > 0)


def error_rate(confusion: np.ndarray) -> np.ndarray:
    total = confusion.sum(axis=(-2, -1))
    correct = np.trace(confusion, axis1=-2, axis2=-1)
    return _ratio(total - correct, total)


def no_event_error(confusion: np.ndarray) -> np.ndarray:
    return _ratio(confusion[..., 1:, :].sum(axis=(-2, -1)), confusion.sum(axis=(-2, -1)))


def hit_rate(confusion: np.ndarray) -> np.ndarray:
    hits = np.trace(confusion[..., 1:, 1:], axis1=-2, axis2=-1)
    return _ratio(hits, confusion[..., 1:, :].sum(axis=(-2, -1)))


def false_alarm_rate(confusion: np.ndarray) -> np.ndarray:
    return _ratio(confusion[..., 0, 1:].sum(axis=-1), confusion[..., 0, :].sum(axis=-1))


def rates(confusion: np.ndarray, detection: bool) -> dict[str, np.ndarray]:
    """Every rate of ``confusion`` (..., C, C), keyed by name."""
    out = {"error": error_rate(confusion)}
    if detection:
        out.update(no_event_error=no_event_error(confusion), hit_rate=hit_rate(confusion),
                   false_alarm_rate=false_alarm_rate(confusion))
    return out
