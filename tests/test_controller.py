"""The explorer on short runs: it covers the maze, rarely touches walls, never leaves the
floor, meets the corridor's four events, and kidnapping moves it where asked."""

import numpy as np
import pytest

from rcnav.sim.backend_c import rollout_c
from rcnav.sim.config import RolloutConfig


def run(world, **kw):
    chunks = list(rollout_c(world, RolloutConfig(world=world.spec.name, chunk_steps=5000, **kw)))
    return {k: np.concatenate([c.full[k] for c in chunks]) for k in chunks[0].full}


def on_floor(spec, pose, margin=0.05):
    """The chassis centre stays more than ``margin`` from every wall cell (soft contacts let
    the rim sink a little into a wall it is pressed against, never through it)."""
    return all(not spec.is_wall(x + dx, y + dy) for x, y in pose[:, :2]
               for dx, dy in ((margin, 0), (-margin, 0), (0, margin), (0, -margin)))


def test_maze_coverage_no_escape(worlds):
    w = worlds("maze64")
    full = run(w, steps=30000, seed=1)
    visited = np.unique(full["location"])
    assert visited.min() >= 0
    assert len(visited) >= 56            # of 64 within 30,000 steps (a full tour takes ~25,000)
    assert (full["contact"].max(axis=1) > 0).mean() < 0.02
    assert on_floor(w.spec, full["pose"])


@pytest.mark.parametrize("name", ["symmetric29", "maze64_moving", "corridor_blink"])
def test_other_worlds_no_escape(worlds, name):
    w = worlds(name)
    full = run(w, steps=10000, seed=2)
    assert on_floor(w.spec, full["pose"])
    # touching a wall (the ray at the touching rim position sees a wall) is rare; moving
    # obstacles (mocap: infinite mass) bump into the robot whatever it does and are not counted
    wall = np.round(full["colour"] * 3).astype(int) == 1
    assert ((full["contact"] > 0) & wall).any(axis=1).mean() < 0.05


def test_corridor_events_and_targets(worlds):
    w = worlds("corridor")
    full = run(w, steps=15000, seed=0)
    assert set(np.unique(full["event"])) == {0, 1, 2, 3, 4}
    assert full["targets"].min() == 0           # both targets were captured at some point
    steering = full["steering"] * 30 - 15
    assert steering.min() >= -15 and steering.max() <= 15


def test_kidnapping_moves_the_robot(worlds):
    w = worlds("maze64")
    full = run(w, steps=3000, seed=0, kidnap=((2000, 54),))
    target = np.array(w.spec.location_points[54])
    assert np.linalg.norm(full["pose"][2000, :2] - target) < 1e-5
    assert full["location"][2000] == 54
    assert np.linalg.norm(full["pose"][1999, :2] - target) > 1.0
