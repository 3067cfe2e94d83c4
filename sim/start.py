"""Where a rollout starts: the world's start pose (the paper's) or a seeded random one.

``paper``: the world file's start point and heading (the model's keyframe ``start``), the
same for every seed. ``random``: a floor cell's centre drawn uniformly from those the robot
can start at (:func:`start_candidates`), and a heading uniform in [-pi, pi), from the
rollout's seed alone (a numpy generator of its own: the same start on both backends, for
any batch size or chunking). The pose is rounded to float32, so the float64 C backend and
the float32 MJX one start from the same numbers.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from rcnav.kinds import Start
from rcnav.mjcf.reach import reach
from rcnav.mjcf.spec import WALL, WorldSpec

START_STREAM = 0x53544152       # "STAR": the start's own random stream, apart from the noise's


@functools.lru_cache(maxsize=64)
def start_candidates(spec: WorldSpec) -> np.ndarray:
    """(n, 2) the points a random start may draw: the centres of the floor cells whose four
    neighbours are floor too (so the robot, no wider than a cell, touches no wall), that the
    floor connects with the world's start point (a walled-in room is never drawn), outside
    every obstacle's clearance at its initial place and every target's capture radius. Connected
    means on the robot's reachable floor (``mjcf.reach``: its body counted, so a passage no wider
    than the robot closes)."""
    free = np.array([[ch != WALL for ch in line] for line in spec.layout])
    floor = reach(spec)
    open_cell = np.zeros_like(free)
    open_cell[1:-1, 1:-1] = (free[1:-1, 1:-1] & free[:-2, 1:-1] & free[2:, 1:-1] & free[1:-1, :-2]
                             & free[1:-1, 2:])
    out = []
    for r, c in zip(*np.nonzero(open_cell)):
        x, y = spec.cell_centre(int(r), int(c))
        if not floor.home[floor.subcell(x, y)]:
            continue
        clear = all(_box_gap((x, y), o.p0, o.half_size) - spec.robot.radius >= o.clearance for o in spec.obstacles)
        if clear and all(math.dist((x, y), t) >= spec.targets.capture_radius for t in spec.target_points):
            out.append((x, y))
    points = np.array(out, np.float64).reshape(-1, 2)
    points.flags.writeable = False          # cached: shared by every call for this world
    return points


def _box_gap(xy, centre, half) -> float:
    q = np.abs(np.subtract(xy, centre)) - np.asarray(half)
    return float(np.linalg.norm(np.maximum(q, 0.0)) + min(q.max(), 0.0))


def start_pose(spec: WorldSpec, seed: int, start: Start = "paper") -> np.ndarray:
    """(3,) float64 x, y [m] and heading [rad] (float32 values) where rollout ``seed`` starts."""
    if start == "paper":
        x, y = spec.start_point
        pose = (x, y, math.radians(spec.robot.start_heading_deg))
    else:
        candidates = start_candidates(spec)
        if not len(candidates):
            from .config import ConfigError
            raise ConfigError(f"config field 'start' = 'random': world {spec.name!r} has no floor cell "
                              "clear of walls, obstacles and targets to start at")
        rng = np.random.default_rng([START_STREAM, seed])
        x, y = candidates[rng.integers(len(candidates))]
        pose = (x, y, rng.uniform(-math.pi, math.pi))
    return np.asarray(pose, np.float32).astype(np.float64)
