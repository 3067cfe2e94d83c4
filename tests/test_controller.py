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


def test_an_obstacle_on_the_followed_side_is_followed_not_an_opening(worlds):
    """The +-90 and +-67.5 degree rays of the followed side seeing an obstacle steer as if they
    saw a wall at those distances: read as an opening, a box beside the followed wall turned the
    robot towards it and back into the pocket it came from (maze64_moving loitered so)."""
    from rcnav.mjcf.constants import CLASS_NOTHING, CLASS_OBSTACLE, CLASS_WALL
    from rcnav.sim.controller import ControllerParams, initial_explorer, steer
    from rcnav.sim.params import host_params

    p, c = host_params(worlds("maze64_moving").params), ControllerParams()
    beside = 0.32                                     # centre to the followed surface [m]
    metres = np.full(17, p.sensor_range)
    metres[0], metres[2] = beside - p.radius, beside / np.sin(np.radians(67.5)) - p.radius
    for side, rays in ((1.0, (0, 2)), (-1.0, (16, 14))):
        state = initial_explorer(np)._replace(side=np.float32(side))
        turns = {}
        for seen in (CLASS_WALL, CLASS_OBSTACLE):
            cls = np.full(17, CLASS_NOTHING)
            cls[list(rays)] = seen
            dist = metres[::-1] if side < 0 else metres
            turns[seen], after = steer(np, p, c, dist / p.sensor_range, cls, state, np.float32(0), np.float32(1))
            assert after.wall_memory == 0                # the followed side is not open
        # the wall is 0.07 m beyond the follow distance: both turn towards it by the same amount
        assert turns[CLASS_OBSTACLE] == pytest.approx(turns[CLASS_WALL]) and side * turns[CLASS_WALL] < 0
