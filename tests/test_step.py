"""The one control step (sim.step): the C backend's rollouts through it equal the step loop it
replaced, bit for bit (the rays are horizontal, so the origin's height, now the float32-rounded
robot radius, changes no reading); the C physics guard restarts a broken state (the MJX guard,
the same policy: tests/test_faults.py)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from rcnav.mjcf import constants as C
from rcnav.sim import agent as A
from rcnav.sim.backend_c import CPhysics, RayCaster, reset, rollout_c
from rcnav.sim.carry import CARRY_FIELDS
from rcnav.sim.config import RolloutConfig
from rcnav.sim.noise import block_noise, rollout_key
from rcnav.sim.params import host_params
from rcnav.sim.step import MAX_SPEED, StepInputs, control_step


def reference_rollout(world, config: RolloutConfig) -> dict:
    """The C backend's step loop as it was written before ``sim.step`` (one chunk, full rate):
    kidnap, targets and obstacles, kinematics, rays from the centre along heading + angle,
    touch, agent step, base velocity and wheels, mj_step."""
    m, ids, p = world.model, world.ids, host_params(world.params)
    data = mujoco.MjData(m)
    reset(world, data)
    state = A.initial_state(np, p, data.qpos[ids.qpos_adr[:2]])
    kidnap = dict(config.kidnap)
    points = np.array(world.spec.location_points, np.float64).reshape(-1, 2)
    n_k = p.obstacle_p0.shape[0]
    noise = block_noise(rollout_key(config.seed), 0, config.steps // 100, 100, n_k)
    n_dist, n_wander, n_blink, n_switch = (np.asarray(x, np.float64) for x in noise)
    caster = RayCaster(world)
    angles = np.radians(C.RAY_ANGLES_DEG)
    records = []
    for t in range(config.steps):
        if t in kidnap:
            data.qpos[ids.qpos_adr[:2]] = points[kidnap[t]]
            state = state._replace(prev_xy=points[kidnap[t]])
        pose = data.qpos[ids.qpos_adr]
        state, target_mocap, obstacle_mocap = A.world_step(np, p, state, pose[:2], n_blink[t])
        if len(ids.target_mocap):
            data.mocap_pos[ids.target_mocap] = target_mocap
        if n_k:
            data.mocap_pos[ids.obstacle_mocap] = obstacle_mocap
        mujoco.mj_kinematics(m, data)
        direction = pose[2] + angles
        vec = np.stack([np.cos(direction), np.sin(direction), np.zeros(17)], axis=-1)
        dist, geom = caster.cast(data, np.array([pose[0], pose[1], world.spec.robot.radius]), vec)
        state, qvel, wheels, rec = A.agent_step(np, p, config.controller, state, pose, dist.copy(), geom.copy(),
                                                data.sensordata[ids.touch_adr], n_dist[t], n_wander[t],
                                                n_switch[t], obstacle_mocap)
        data.qvel[ids.dof_adr] = qvel
        data.ctrl[ids.wheel_act] = wheels
        mujoco.mj_step(m, data)
        records.append(rec)
    return {k: np.stack([np.asarray(getattr(r, k)) for r in records]) for k in A.StepRecord._fields}


@pytest.mark.parametrize("name", ["corridor", "corridor_blink", "maze64", "symmetric29", "maze64_moving"])
def test_the_step_keeps_the_trajectories_bit_for_bit(worlds, name):
    world = worlds(name)
    kidnap = ((300, 5), (700, 0)) if len(world.spec.location_points) > 5 else ()
    config = RolloutConfig(world=name, steps=1000, chunk_steps=1000, seed=7, kidnap=kidnap)
    want = reference_rollout(world, config)
    (chunk,) = list(rollout_c(world, config))
    for k, v in want.items():
        np.testing.assert_array_equal(chunk.full[k], v.astype(chunk.full[k].dtype), err_msg=k)
    assert chunk.resets == []


def test_the_guard_restarts_a_broken_state(worlds):
    world = worlds("maze64")
    p = host_params(world.params)
    sim = CPhysics(world, p)
    data = [mujoco.MjData(world.model) for _ in range(2)]      # a batch of two in lockstep
    for d in data:
        reset(world, d)
    start = data[0].qpos.copy()
    state = A.initial_state(np, p, np.stack([d.qpos[world.ids.qpos_adr[:2]] for d in data]))
    inputs = StepInputs(np.zeros((2, 17)), np.zeros(2), np.zeros((2, 0)), np.full(2, 0.5), None)
    points = np.array(world.spec.location_points, np.float64)
    data, state, _, was_reset = control_step(np, sim, p, RolloutConfig().controller, points, data, state, inputs)
    assert not was_reset.any() and not np.array_equal(data[0].qpos, start)
    state = state._replace(lane=np.full(2, 0.1, np.float32))    # kept by the step (no random switch drawn)
    for broken in (np.nan, 2 * MAX_SPEED):
        data[1].qvel[0] = broken                                 # only the second one breaks
        data, after, record, was_reset = control_step(np, sim, p, RolloutConfig().controller, points, data, state,
                                                      inputs)
        assert was_reset.tolist() == [False, True]
        assert after.lane[1] == 0 and after.lane[0] == np.float32(0.1)   # its agent state restarted too
        np.testing.assert_array_equal(record.pose[1], start[world.ids.qpos_adr])   # sensed from the start pose
        assert np.isfinite(record.distance).all()


def test_one_carry_format(worlds):
    world = worlds("maze64_moving")
    (chunk,) = list(rollout_c(world, RolloutConfig(world="maze64_moving", steps=200, chunk_steps=200)))
    assert set(chunk.carry) == ({f"data_{k}" for k in CARRY_FIELDS}
                                | {f"agent_{k}" for k in A.AgentState._fields})


def test_the_c_backends_noise_is_block_noise_bit_for_bit():
    """``chunk_noise`` (one block per call, one compiled program for every chunk length)
    draws what ``block_noise`` draws for the whole chunk at once."""
    from rcnav.sim.noise import chunk_noise

    for seed, first, n, n_k in ((0, 0, 12, 11), (3, 37, 3, 1), (11, 5, 2, 0)):
        whole = block_noise(rollout_key(seed), first, n, 100, n_k)
        parts = chunk_noise(rollout_key(seed), first, n, 100, n_k)
        for a, b in zip(whole, parts):
            assert b.dtype == np.float32 and b.shape == a.shape
            np.testing.assert_array_equal(np.asarray(a).view(np.uint32), b.view(np.uint32))
