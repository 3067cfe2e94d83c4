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


def test_a_circling_switch_leaves_straight_where_the_new_side_is_open():
    """Circling an island on its right (the turn integral past -circling_deg) in a world with
    islands, the explorer switches to its left; where nothing is there (a pillar in a hall) it
    goes straight for ``leave_steps``, then drifts left as a follower that lost its wall
    (turning round the empty side at once, it circled the next pillar: a figure of eight);
    where a wall is there, it follows that wall at once."""
    from rcnav.mjcf.constants import CLASS_NOTHING, CLASS_WALL
    from rcnav.mjcf.mazes import HAND_MAZES, maze_spec
    from rcnav.sim.controller import ControllerParams, initial_explorer, steer
    from rcnav.sim.params import host_params
    from rcnav.sim.world import make_world

    p, c = host_params(make_world(maze_spec("pillars", HAND_MAZES["pillars"])).params), ControllerParams()
    assert p.side_switching > 0
    beside = p.radius + c.follow_distance                        # centre to the followed face [m]
    wall_at = {"right": (0, 2), "left": (16, 14)}

    def seen(*sides):
        metres, cls = np.full(17, p.sensor_range), np.full(17, CLASS_NOTHING)
        for side in sides:                                       # a wall parallel to the heading
            r90, r67 = wall_at[side]
            metres[[r90, r67]] = beside - p.radius, beside / np.sin(np.radians(67.5)) - p.radius
            cls[[r90, r67]] = CLASS_WALL
        return metres / p.sensor_range, cls

    zero, no_switch = np.float32(0), np.float32(1)
    circling = initial_explorer(np)._replace(turned=np.float32(-c.circling_deg - 50))
    _, state = steer(np, p, c, *seen("right"), circling, zero, no_switch)
    assert state.side == -1 and state.leaving == c.leave_steps
    for _ in range(3):                             # the leg: no wall followed, the left counts as lost
        turn, state = steer(np, p, c, *seen("right"), state, zero, no_switch)
        assert turn == 0 and state.wall_memory == c.lost_steps and state.side == -1
    turn, state = steer(np, p, c, *seen("right", "left"), state, zero, no_switch)
    assert turn == 0 and 0 < state.leaving < c.leave_steps   # a wall seen during the leg: still straight
    state = state._replace(leaving=np.int32(1))
    _, state = steer(np, p, c, *seen("right"), state, zero, no_switch)
    assert state.leaving == 0
    turn, state = steer(np, p, c, *seen("right"), state, zero, no_switch)
    assert 0 < turn <= c.search_turn + 1e-6        # a slow drift to the left, not a turn round it
    _, state = steer(np, p, c, *seen("left"), state, zero, no_switch)
    assert state.wall_memory == 0                  # a wall on the new side: followed again
    # a wall on the new side at the switch: no leg, that wall is followed at once
    _, state = steer(np, p, c, *seen("right", "left"), circling, zero, no_switch)
    assert state.side == -1 and state.leaving == c.leave_steps
    _, state = steer(np, p, c, *seen("right", "left"), state, zero, no_switch)
    assert state.leaving == 0 and state.wall_memory == 0
