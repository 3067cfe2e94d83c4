"""How well a trajectory explores its world: figures computed from the resampled samples.

- ``visited_per_third``: distinct location points labelled in each third of the samples
  (``location`` >= 0), and ``visited`` over the whole run, of ``n_locations``;
- ``loitering``: the share of samples that lie in a window of ``LOITER_STEPS`` control steps
  (20 samples at the paper's resampling by 100; 8 m of travel at 0.2 m/s) whose positions all
  stay within ``LOITER_RADIUS`` of the window's mean position;
- ``touches``: the share of samples in whose block any touch sensor fired;
- ``effective_locations``: exp of the entropy of the location occupancy (the number of
  equally visited locations with the same entropy; ``n_locations`` at uniform occupancy);
- ``first_visits``: the location ids in the order of their first visit (the tour).

How different several trajectories are: :func:`tour_agreement`, the mean over pairs of the
Kendall rank correlation of their first-visit orders (1: the same tour, e.g. every seed from
the paper's start in a loop-free maze; about 0: unrelated orders, e.g. random starts).

Written into each store's attrs when it is finished (``sim.store.StoreWriter.finish``) and
printed by ``rcnav explore``.
"""

from __future__ import annotations

import numpy as np

LOITER_STEPS = 2000       # control steps: 20 samples at the paper's resampling factor of 100
LOITER_WINDOW = 20        # resampled samples at factor 100
LOITER_RADIUS = 1.0       # m
_WINDOWS_AT_ONCE = 65_536


def loitering(xy: np.ndarray, window: int = LOITER_WINDOW, radius: float = LOITER_RADIUS) -> np.ndarray:
    """(T,) bool: the samples that lie in at least one loitering window of ``xy`` (T, 2)."""
    xy = np.asarray(xy, np.float64)
    n = len(xy)
    out = np.zeros(n, bool)
    if n < window:
        return out
    starts = []
    for a in range(0, n - window + 1, _WINDOWS_AT_ONCE):       # bounded memory on long runs
        b = min(a + _WINDOWS_AT_ONCE, n - window + 1)
        w = np.lib.stride_tricks.sliding_window_view(xy[a:b + window - 1], window, axis=0)  # (m, 2, W)
        centre = w.mean(axis=-1, keepdims=True)
        inside = (np.sqrt(((w - centre) ** 2).sum(axis=1)) <= radius).all(axis=-1)
        starts.append(a + np.flatnonzero(inside))
    starts = np.concatenate(starts)
    if len(starts):               # mark every sample of every loitering window
        cover = np.zeros(n + 1, np.int64)
        np.add.at(cover, starts, 1)
        np.add.at(cover, starts + window, -1)
        out = np.cumsum(cover)[:n] > 0
    return out


def exploration_figures(location: np.ndarray, pose: np.ndarray, contact: np.ndarray,
                        n_locations: int, factor: int = 100) -> dict:
    """The figures of the module docstring for one trajectory (arrays resampled by ``factor``)."""
    location = np.asarray(location, np.int64)
    n = len(location)
    thirds = [location[i * n // 3:(i + 1) * n // 3] for i in range(3)]
    known = location[location >= 0]
    occupancy = np.bincount(known, minlength=max(n_locations, 1)) / max(len(known), 1)
    p = occupancy[occupancy > 0]
    touched = np.asarray(contact).reshape(n, -1).max(axis=1) > 0 if n else np.zeros(0, bool)
    return {
        "n_locations": int(n_locations),
        "visited": int(len(np.unique(known))),
        "visited_per_third": [int(len(np.unique(t[t >= 0]))) for t in thirds],
        "loitering": float(loitering(np.asarray(pose)[:, :2], max(2, round(LOITER_STEPS / factor))).mean())
        if n else 0.0,
        "touches": float(touched.mean()) if n else 0.0,
        "effective_locations": float(np.exp(-(p * np.log(p)).sum())) if len(p) else 0.0,
        "first_visits": first_visits(location),
    }


def first_visits(location: np.ndarray) -> list[int]:
    """The location ids (>= 0) in the order in which the trajectory first reaches them."""
    location = np.asarray(location, np.int64)
    ids, first = np.unique(location[location >= 0], return_index=True)
    known = np.flatnonzero(location >= 0)
    return ids[np.argsort(known[first], kind="stable")].tolist()


def tour_agreement(tours: list[list[int]]) -> float | None:
    """Mean over pairs of trajectories of the Kendall tau of their first-visit ranks, over the
    locations both visited; None for fewer than two tours (or no pair sharing two locations)."""
    from scipy.stats import kendalltau

    taus = []
    for i in range(len(tours)):
        for j in range(i + 1, len(tours)):
            rank_i = {loc: k for k, loc in enumerate(tours[i])}
            rank_j = {loc: k for k, loc in enumerate(tours[j])}
            common = [loc for loc in tours[i] if loc in rank_j]
            if len(common) >= 2:
                taus.append(kendalltau([rank_i[c] for c in common], [rank_j[c] for c in common]).statistic)
    return float(np.mean(taus)) if taus else None


def format_figures(f: dict) -> str:
    """One line for a report or a terminal."""
    thirds = "/".join(str(v) for v in f["visited_per_third"])
    return (f"{f['visited']} of {f['n_locations']} locations visited ({thirds} per third), "
            f"loitering {100 * f['loitering']:.1f} %, touches {100 * f['touches']:.1f} %, "
            f"effective locations {f['effective_locations']:.1f}")


def store_figures(data) -> dict:
    """The figures written with a store (``sim.dataset.Dataset``), measured now for a store
    finished before they were written."""
    if "exploration" in data.attrs and "first_visits" in data.attrs["exploration"]:
        return data.attrs["exploration"]
    missing = [k for k in ("location", "pose", "contact") if k not in data.arrays]
    if missing:
        raise KeyError(f"store {str(data.path)!r}: has no {missing[0]!r} array, so its exploration cannot be measured")
    return exploration_figures(data["location"], data["pose"], data["contact"], int(data.attrs.get("n_locations", 0)),
                               factor=int(data.attrs.get("resample_factor", 100)))
