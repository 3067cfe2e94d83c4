"""Where rollouts start (sim.start): the paper's pose by default; with ``start = "random"`` a
free place and heading drawn from each seed, recorded in the store, the one the physics
guard restarts at."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from rcnav.mjcf.spec import WALL
from rcnav.sim.backend_c import CPhysics, reset, rollout_c
from rcnav.sim.config import ConfigError, RolloutConfig
from rcnav.sim.dataset import open_dataset
from rcnav.sim.generate import generate
from rcnav.sim.params import host_params
from rcnav.sim.start import start_candidates, start_pose
from rcnav.sim import agent as A
from rcnav.sim.step import MAX_SPEED, StepInputs, control_step

WORLDS = ["corridor", "corridor_blink", "maze64", "symmetric29", "maze64_moving"]


@pytest.mark.parametrize("name", WORLDS)
def test_random_starts_lie_on_open_floor_clear_of_obstacles(worlds, name):
    spec = worlds(name).spec
    points = start_candidates(spec)
    assert len(points) > 20
    rows = spec.shape[0]
    for x, y in points:
        r, c = rows - 1 - int(y // spec.cell_size), int(x // spec.cell_size)
        # the cell and its four neighbours are floor: the robot touches no wall
        assert all(spec.layout[r + dr][c + dc] != WALL for dr, dc in ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)))
        for o in spec.obstacles:
            q = np.abs(np.subtract((x, y), o.p0)) - np.asarray(o.half_size)
            assert np.linalg.norm(np.maximum(q, 0)) + min(q.max(), 0) - spec.robot.radius >= o.clearance
    poses = np.array([start_pose(spec, seed, "random") for seed in range(50)])
    assert len({tuple(p[:2]) for p in poses}) > 20                 # seeds start at different places
    assert np.all(np.abs(poses[:, 2]) <= np.pi) and np.ptp(poses[:, 2]) > 5   # headings all round
    assert np.array_equal(poses[7], start_pose(spec, 7, "random"))  # from the seed alone
    x, y = spec.start_point
    np.testing.assert_allclose(start_pose(spec, 3), [x, y, np.radians(spec.robot.start_heading_deg)], atol=1e-6)


def _walled_corner_room(spec):
    """maze64's layout (a list of rows of cells) with its bottom-right 3x3 room walled in (its
    5x5 ring of cells walls but for the inside), and the starts drawn inside that room."""
    layout = [list(line) for line in spec.layout]
    rows, cols = len(layout), len(layout[0])
    for r in range(rows - 5, rows):
        for c in range(cols - 5, cols):
            inside = rows - 4 <= r <= rows - 2 and cols - 4 <= c <= cols - 2
            layout[r][c] = "." if inside else WALL

    def corner(layout_rows):
        s = dataclasses.replace(spec, layout=tuple("".join(line) for line in layout_rows))
        return [(x, y) for x, y in start_candidates(s) if x > (cols - 5) * spec.cell_size and y < 5 * spec.cell_size]

    return layout, corner


def test_a_walled_in_room_is_never_a_start(worlds):
    spec = worlds("maze64").spec
    walled, corner = _walled_corner_room(spec)
    assert corner(spec.layout) and corner(walled) == []


def test_a_room_behind_a_passage_narrower_than_the_robot_is_never_a_start(worlds):
    """The floor cells connect the room (a one-cell gap in its wall), but the robot's body does
    not pass (the gap is its own width: mjcf.reach closes it), so no start is drawn inside."""
    spec = worlds("maze64").spec
    layout, corner = _walled_corner_room(spec)
    rows, cols = len(layout), len(layout[0])
    gap = next((rows - 5, c) for c in range(cols - 4, cols - 1) if layout[rows - 6][c] != WALL)
    layout[gap[0]][gap[1]] = "."                  # the room's floor now meets the maze's
    assert corner(layout) == []
    layout[gap[0]][gap[1] - 1] = layout[gap[0]][gap[1] + 1] = "."     # three cells wide: the robot passes
    assert corner(layout)


def test_a_random_start_is_where_the_rollout_begins_and_is_recorded(worlds, tmp_path):
    world = worlds("maze64")
    config = RolloutConfig(world="maze64", steps=400, chunk_steps=200, seed=4, start="random")
    (first, _) = list(rollout_c(world, config))
    want = start_pose(world.spec, 4, "random")
    np.testing.assert_array_equal(first.full["pose"][0], want)
    store = generate(config, tmp_path / "s.zarr", progress=False)
    data = open_dataset(store)
    assert data.attrs["start_pose"] == want.tolist() and data.attrs["config"]["start"] == "random"
    paper = generate(dataclasses.replace(config, start="paper"), tmp_path / "p.zarr", progress=False)
    x, y = world.spec.start_point
    np.testing.assert_allclose(open_dataset(paper).attrs["start_pose"][:2], [x, y], atol=1e-6)


def test_the_guard_restarts_a_random_start_at_its_own_pose(worlds):
    world = worlds("maze64")
    p = host_params(world.params)
    starts = [start_pose(world.spec, s, "random") for s in (1, 2)]
    sim = CPhysics(world, p, starts)
    data = [mujoco.MjData(world.model) for _ in range(2)]
    for d, s in zip(data, starts):
        reset(world, d, s)
    state = A.initial_state(np, p, np.stack([s[:2] for s in starts]))
    inputs = StepInputs(np.zeros((2, 17)), np.zeros(2), np.zeros((2, 0)), np.full(2, 0.5), None)
    points = np.array(world.spec.location_points, np.float64)
    for _ in range(20):
        data, state, _, _ = control_step(np, sim, p, RolloutConfig().controller, points, data, state, inputs)
    data[1].qvel[0] = 2 * MAX_SPEED
    data, state, record, was_reset = control_step(np, sim, p, RolloutConfig().controller, points, data, state,
                                                  inputs)
    assert was_reset.tolist() == [False, True]
    np.testing.assert_array_equal(record.pose[1], starts[1])


def test_start_names_its_field():
    with pytest.raises(ConfigError, match="'start' = 'middle'"):
        RolloutConfig(start="middle").validate()
