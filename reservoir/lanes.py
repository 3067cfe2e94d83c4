"""Trajectories harvested side by side: the lanes of a concatenated sequence.

A sequence of several trajectories (``resets`` true where one starts) harvested as one scan
runs one matrix-vector product per sample: a GPU then runs at one step's latency per
sample, whatever the number of trajectories. Packed into lanes, every step of the scan
advances all lanes at once, a matrix-matrix product (``network.harvest`` with a ``Lanes``).

The packing, in NumPy (the arrays go into the compiled program as arguments): the sequence
is cut at its trajectory starts into segments; the first segment begins lane 0 (it may
continue the previous chunk's last trajectory, from the carried state); every other
segment starts with a reset, so it may follow another segment in a lane. Segments go
longest first into the first lane with room (first-fit decreasing) for lanes as long as
the longest segment of any chunk (one shape for all chunks). A batch dataset's equal
trajectories get one lane each (those a chunk edge cuts share lanes with others); a chunk
that lies inside a trajectory longer than itself makes every lane a chunk long, so such
data gains nothing from lanes (a trajectory per chunk keeps the one-scan harvest).

Every lane holds whole segments, so the states are each trajectory's own from the zero
state, as in one scan with resets; they round differently in float32 (a matrix-matrix
product accumulates in another order than a matrix-vector one), so a sequence of one
segment per chunk keeps the one-scan harvest (``plan`` gives None) and its bits.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Lanes(NamedTuple):
    """Where each sample of a sequence of ``n`` samples sits in ``L`` lanes of ``W`` steps."""
    take: np.ndarray    # (W, L) int32: the sample each lane reads at each step (n: none, a zero input)
    reset: np.ndarray   # (W, L) bool: the lane's state is dropped before this step
    put: np.ndarray     # (n,) int32: each sample's (step * L + lane) (W * L: none, a zero state)


def segments(resets: np.ndarray | None, length: int) -> list[tuple[int, int]]:
    """(start, stop) of the runs of the first ``length`` samples between trajectory starts."""
    cuts = [0] if resets is None else sorted({0, *np.flatnonzero(np.asarray(resets)[:length]).tolist()})
    return list(zip(cuts, cuts[1:] + [length]))


def _fill(segs: list[tuple[int, int]], width: int) -> list[list[tuple[int, int]]]:
    """The segments in lanes of ``width`` steps: the first one first in lane 0, the others
    first-fit decreasing (stable: equal lengths keep their order)."""
    lanes, room = [[segs[0]]], [width - (segs[0][1] - segs[0][0])]
    for seg in sorted(segs[1:], key=lambda s: s[0] - s[1]):
        m = seg[1] - seg[0]
        lane = next((i for i, r in enumerate(room) if r >= m), None)
        if lane is None:
            lanes.append([])
            room.append(width)
            lane = len(lanes) - 1
        lanes[lane].append(seg)
        room[lane] -= m
    return lanes


def pack(segs: list[tuple[int, int]], n: int, n_lanes: int, width: int, carried: bool = False) -> Lanes:
    """``Lanes`` of a sequence of ``n`` samples (those outside ``segs`` are padding: a zero
    state) in exactly ``n_lanes`` lanes of ``width`` steps (from ``plan``). ``carried``: the
    first segment continues a trajectory from the state passed in (its first sample is no
    trajectory start); every other segment starts one."""
    take = np.full((width, n_lanes), n, np.int32)
    reset = np.ones((width, n_lanes), bool)
    put = np.full((n,), width * n_lanes, np.int32)
    filled = _fill(segs, width)
    if len(filled) > n_lanes:
        raise ValueError(f"{len(filled)} lanes needed, {n_lanes} planned")
    for lane, row in enumerate(filled):
        step = 0
        for a, b in row:
            t = np.arange(step, step + b - a)
            take[t, lane] = np.arange(a, b)
            reset[t[1:], lane] = False
            put[a:b] = t * n_lanes + lane
            step += b - a
    reset[0, 0] = not carried            # lane 0 starts with the first segment
    return Lanes(take, reset, put)


def plan(resets: np.ndarray | None, spans: list[tuple[int, int]], size: int) -> list[Lanes] | None:
    """The lanes of each chunk ``resets[a:b]`` of a sequence (each chunk padded to ``size``
    samples), all of one shape so that one compiled program takes every chunk; None when no
    chunk holds more than one segment (the one-scan harvest)."""
    per_chunk = [segments(None if resets is None else np.asarray(resets)[a:b], b - a) for a, b in spans]
    if all(len(s) == 1 for s in per_chunk):
        return None
    width = max(b - a for segs in per_chunk for a, b in segs)
    n_lanes = max(len(_fill(segs, width)) for segs in per_chunk)
    flags = np.asarray(resets)
    return [pack(segs, size, n_lanes, width, carried=not flags[a]) for segs, (a, _) in zip(per_chunk, spans)]


def for_chunks(resets: np.ndarray | None, spans: list[tuple[int, int]], size: int) -> list:
    """Per chunk, what ``network.harvest`` takes as its ``resets``: the chunk's lanes, or its
    (size,) reset flags padded with false (one segment per chunk), or None (one trajectory)."""
    lanes = plan(resets, spans, size)
    if lanes is not None:
        return lanes
    if resets is None:
        return [None] * len(spans)
    flags = np.asarray(resets)
    return [np.pad(flags[a:b], (0, size - (b - a))) for a, b in spans]
