"""C MuJoCo backend: one rollout on the CPU, step by step, in chunks.

Each step: targets and obstacles move (``agent.world_step``), kinematics are
updated, the 17 rays are cast in one ``mj_multiRay`` call from the chassis centre
(distance and hit geom: the distance and colour readings), the touch sensors are
read, ``agent.agent_step`` decides the steering, the base velocity is set from the
wheel speeds and ``mj_step`` advances the physics.
"""

from __future__ import annotations

from typing import Iterator, NamedTuple

import mujoco
import numpy as np

from mjcf import constants as C

from . import agent as A
from .config import RolloutConfig
from .noise import block_noise, rollout_key
from .resample import resample_records
from .params import host_params
from .world import SimWorld


class Chunk(NamedTuple):
    index: int
    full: dict        # full-rate arrays of this chunk
    resampled: dict   # resampled arrays of this chunk


class PhysicsError(RuntimeError):
    """The physics state became non-finite or left the world."""


def _full_dtypes() -> dict:
    return {"distance": np.float32, "colour": np.float32, "contact": np.uint8, "steering": np.float32,
            "pose": np.float32, "location": np.int16, "event": np.int8, "obstacles": np.float32,
            "targets": np.uint8}


def reset(world: SimWorld, data: mujoco.MjData) -> None:
    """Puts the robot at the world's start pose."""
    spec, ids = world.spec, world.ids
    mujoco.mj_resetData(world.model, data)
    data.qpos[ids.qpos_adr] = (*spec.start_point, np.radians(spec.robot.start_heading_deg))
    mujoco.mj_forward(world.model, data)


def rollout_c(world: SimWorld, config: RolloutConfig) -> Iterator[Chunk]:
    """Runs one rollout and yields it chunk by chunk (``config.chunk_steps`` steps each)."""
    m, ids, p = world.model, world.ids, host_params(world.params)
    if not config.noise:
        p = p._replace(noise_sigma=0.0)
    c = config.controller
    data = mujoco.MjData(m)
    reset(world, data)
    key = rollout_key(config.seed)
    state = A.initial_state(np, p, data.qpos[ids.qpos_adr[:2]])
    kidnap = {step: loc for step, loc in config.kidnap}
    points = np.array(world.spec.location_points, np.float64).reshape(-1, 2)
    n_k = p.obstacle_p0.shape[0]
    factor = config.resample_factor
    geomid = np.zeros(C.N_RAYS, np.int32)
    dist = np.zeros(C.N_RAYS, np.float64)
    vec = np.zeros((C.N_RAYS, 3), np.float64)
    pnt = np.zeros(3, np.float64)
    pnt[2] = world.spec.robot.radius
    cutoff = float(p.radius + p.sensor_range)
    angles = p.ray_angles
    qpos_adr, dof_adr = ids.qpos_adr, ids.dof_adr
    n_loc, n_ev = len(world.spec.location_points), len(world.spec.events)
    for index, start in enumerate(range(0, config.steps, config.chunk_steps)):
        length = min(config.chunk_steps, config.steps - start)
        noise = block_noise(key, start // factor, length // factor, factor, n_k)
        n_dist, n_wander, n_blink = (np.asarray(x, np.float64) for x in noise)
        full = {k: np.zeros((length,) + shape, dt) for (k, dt), shape in zip(
            _full_dtypes().items(),
            [(C.N_RAYS,), (C.N_RAYS,), (C.N_RAYS,), (), (3,), (), (), (n_k, 3), (p.target_xy.shape[0],)])}
        for i in range(length):
            t = start + i
            if t in kidnap:
                data.qpos[qpos_adr[:2]] = points[kidnap[t]]
                state = state._replace(prev_xy=points[kidnap[t]])
            pose = data.qpos[qpos_adr]
            state, target_mocap, obstacle_mocap = A.world_step(np, p, state, pose[:2], n_blink[i])
            if len(ids.target_mocap):
                data.mocap_pos[ids.target_mocap] = target_mocap
            if n_k:
                data.mocap_pos[ids.obstacle_mocap] = obstacle_mocap
            mujoco.mj_kinematics(m, data)
            heading = data.qpos[qpos_adr[2]] + angles
            vec[:, 0] = np.cos(heading)
            vec[:, 1] = np.sin(heading)
            pnt[:2] = data.qpos[qpos_adr[:2]]
            mujoco.mj_multiRay(m, data, pnt, vec.reshape(-1), C.RAY_GEOMGROUP, 1, ids.robot_body,
                               geomid, dist, None, C.N_RAYS, cutoff)
            touch = data.sensordata[ids.touch_adr]
            state, qvel, wheels, rec = A.agent_step(
                np, p, c, state, pose, dist, geomid, touch, n_dist[i], n_wander[i],
                obstacle_mocap)
            data.qvel[dof_adr] = qvel
            data.ctrl[ids.wheel_act] = wheels
            mujoco.mj_step(m, data)
            for k, v in zip(A.StepRecord._fields, rec):
                full[k][i] = v
        if not np.all(np.isfinite(data.qpos)):
            raise PhysicsError(f"non-finite physics state in chunk {index} (steps {start}..{start + length})")
        resampled = resample_records(np, full, factor, n_loc, n_ev)
        yield Chunk(index, full, resampled)
