"""Targets are captured and put back; obstacles never move onto the robot."""

import numpy as np
import pytest

from rcnav.mjcf.constants import HIDDEN_Z
from rcnav.sim import dynamics
from rcnav.sim.params import host_params


def test_target_capture_and_refractory(worlds):
    p = host_params(worlds("corridor").params)
    timer = np.zeros(2, np.int32)
    at_a = p.target_xy[0]
    timer, pos = dynamics.target_step(np, p, at_a, timer)
    assert timer[0] == p.refractory_steps and timer[1] == 0
    assert pos[0, 2] == HIDDEN_Z and pos[1, 2] > 0
    for _ in range(int(p.refractory_steps)):
        timer, pos = dynamics.target_step(np, p, np.array([2.0, 0.5]), timer)
    assert timer[0] == 0 and pos[0, 2] > 0


def test_blinking_obstacle_never_appears_on_the_robot(worlds):
    p = host_params(worlds("corridor_blink").params)
    centre = p.obstacle_p0[0]
    rng = np.random.default_rng(0)
    s, d, visible = np.zeros(1), np.ones(1), np.zeros(1, bool)
    appeared = 0
    for _ in range(20000):
        s, d, visible2, pos = dynamics.obstacle_step(np, p, centre, s, d, visible, rng.random(1))
        assert not (visible2[0] and not visible[0]), "appeared with the robot inside"
        visible = visible2
    s, d, visible = np.zeros(1), np.ones(1), np.zeros(1, bool)
    far = np.array([0.5, 3.0])
    for _ in range(20000):
        s, d, visible2, pos = dynamics.obstacle_step(np, p, far, s, d, visible, rng.random(1))
        appeared += int(visible2[0] and not visible[0])
        visible = visible2
    mean_interval = 1 / p.obstacle_toggle[0]
    assert appeared == pytest.approx(20000 / mean_interval / 2, rel=0.5)


def test_patrol_turns_back_rather_than_push(worlds):
    p = host_params(worlds("maze64_moving").params)
    k = p.obstacle_p0.shape[0]
    s, d, visible = np.full(k, 0.5), np.ones(k), np.ones(k, bool)
    seg = p.obstacle_p1 - p.obstacle_p0
    centre = p.obstacle_p0 + 0.5 * seg
    unit = seg / np.linalg.norm(seg, axis=1, keepdims=True)
    robot = centre[0] + unit[0] * (p.obstacle_half[0].max() + p.radius + 0.05)   # just ahead
    for _ in range(200):
        before = p.obstacle_p0 + s[:, None] * seg
        s, d, visible, pos = dynamics.obstacle_step(np, p, robot, s, d, visible, np.zeros(k))
        after = pos[:, :2]
        gap_before = dynamics.box_gap(np, robot, before, p.obstacle_half)
        gap_after = dynamics.box_gap(np, robot, after, p.obstacle_half)
        near = gap_before - p.radius < p.obstacle_clearance
        assert np.all(gap_after[near] >= gap_before[near] - 1e-9)
    assert np.all(visible)


def test_patrols_leave_every_passage_open():
    """maze64_moving's geometric rule (tools/make_maze_layouts.py), checked on the layout:
    wherever a patrol box stands, one side of it is flush with a wall that has no opening
    beside the box, and the other side leaves at least the robot's diameter plus twice the
    controller's safe distance free, so no box position closes a corridor or a side passage."""
    from rcnav.mjcf.registry import load_world
    from rcnav.mjcf.spec import WALL
    from rcnav.sim.controller import ControllerParams

    spec = load_world("maze64_moving")
    gap = 2 * spec.robot.radius + 2 * ControllerParams().safe_distance
    cell, rows = spec.cell_size, len(spec.layout)

    def wall(x, y):
        return spec.layout[rows - 1 - int(np.floor(y / cell))][int(np.floor(x / cell))] == WALL

    patrols = [o for o in spec.obstacles if o.kind == "patrol"]
    assert len(patrols) == 11
    for n, o in enumerate(patrols):
        p0, p1, half = np.array(o.p0), np.array(o.p1), np.array(o.half_size)
        axis = (p1 - p0) / np.linalg.norm(p1 - p0)
        normal = np.array([-axis[1], axis[0]])
        h_along, h_across = abs(half @ axis), abs(half @ normal)
        for s in np.linspace(0.0, 1.0, 41):                       # box positions along the patrol
            centre = p0 + s * (p1 - p0)
            sides = []
            for sign in (1, -1):
                free = 0.0
                while free < 1.0 and not any(wall(*(centre + t * axis + sign * (h_across + free + 0.01) * normal))
                                             for t in np.linspace(-h_along, h_along, 5)):
                    free += 0.01
                sides.append(free)
            assert min(sides) < 0.02, (n, centre, sides)           # flush with a wall along its whole face
            assert max(sides) >= gap - 0.02, (n, centre, sides)    # 0.46 m free on the other side
