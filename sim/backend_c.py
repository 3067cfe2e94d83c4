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

from rcnav.mjcf import constants as C

from . import agent as A
from .config import RolloutConfig
from .noise import block_noise, rollout_key
from .resample import resample_records
from .store import ARRAYS
from .params import host_params
from .world import SimWorld
from rcnav.errors import RcnavError


class Chunk(NamedTuple):
    index: int
    full: dict        # full-rate arrays of this chunk
    resampled: dict   # resampled arrays of this chunk
    carry: dict       # everything needed to continue after this chunk (see ``restore``)


STATE_SIG = mujoco.mjtState.mjSTATE_INTEGRATION   # qpos, qvel, act, ctrl, mocap, warmstart, ...


def save_carry(model: mujoco.MjModel, data: mujoco.MjData, state: A.AgentState) -> dict:
    """The rollout's carry as named arrays: the physics integration state, the sensor
    values of the last step (the touch readings of the next) and the agent state. The
    noise needs no carry: it is a function of the seed and the block index."""
    physics = np.zeros(mujoco.mj_stateSize(model, STATE_SIG))
    mujoco.mj_getState(model, data, physics, STATE_SIG)
    out = {"physics": physics, "sensordata": data.sensordata.copy()}
    out.update({f"agent_{k}": np.asarray(v) for k, v in state._asdict().items()})
    return out


def restore_carry(model: mujoco.MjModel, data: mujoco.MjData, carry: dict) -> A.AgentState:
    mujoco.mj_setState(model, data, carry["physics"], STATE_SIG)
    data.sensordata[:] = carry["sensordata"]
    fields = {k: carry[f"agent_{k}"] for k in A.AgentState._fields}
    return A.AgentState(**{k: (v if v.ndim else v[()]) for k, v in fields.items()})


class PhysicsError(RcnavError, RuntimeError):
    """The physics state became non-finite or left the world."""


class RayCaster:
    """Casts the 17 rays of the robot in one ``mj_multiRay`` call (buffers reused)."""

    def __init__(self, world: SimWorld):
        self.model, self.ids = world.model, world.ids
        self.angles = np.radians(C.RAY_ANGLES_DEG)
        self.geom = np.zeros(C.N_RAYS, np.int32)
        self.dist = np.zeros(C.N_RAYS, np.float64)
        self.vec = np.zeros((C.N_RAYS, 3), np.float64)
        self.pnt = np.array([0.0, 0.0, world.spec.robot.radius])
        self.cutoff = float(world.spec.robot.radius + world.spec.sensors.range)

    def cast(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """(distance from the chassis centre, geom id) of each ray; -1 where nothing is hit.

        Uses the current kinematics of ``data`` (call ``mj_kinematics`` after moving bodies).
        """
        x, y, heading = data.qpos[self.ids.qpos_adr]
        direction = heading + self.angles
        self.vec[:, 0] = np.cos(direction)
        self.vec[:, 1] = np.sin(direction)
        self.pnt[0], self.pnt[1] = x, y
        mujoco.mj_multiRay(self.model, data, self.pnt, self.vec.reshape(-1), C.RAY_GEOMGROUP, 1,
                           self.ids.robot_body, self.geom, self.dist, None, C.N_RAYS, self.cutoff)
        return self.dist, self.geom


def reset(world: SimWorld, data: mujoco.MjData) -> None:
    """Puts the robot at the world's start pose (the model's keyframe ``start``)."""
    mujoco.mj_resetDataKeyframe(world.model, data, 0)
    mujoco.mj_forward(world.model, data)


def rollout_c(world: SimWorld, config: RolloutConfig, start_chunk: int = 0,
              carry: dict | None = None, steering: np.ndarray | None = None) -> Iterator[Chunk]:
    """Runs one rollout and yields it chunk by chunk (``config.chunk_steps`` steps each).

    Args:
      start_chunk, carry: continue a rollout after chunk ``start_chunk - 1``, from the carry
        saved with it (``Chunk.carry``); the result is bit-identical to an unbroken run.
      steering: (steps,) steering adjustments [deg] to apply instead of the controller's
        (open loop; the wheel speeds follow from them).
    """
    m, ids, p = world.model, world.ids, host_params(world.params)
    if not config.noise:
        p = p._replace(noise_sigma=0.0)
    c = config.controller
    data = mujoco.MjData(m)
    reset(world, data)
    key = rollout_key(config.seed)
    state = A.initial_state(np, p, data.qpos[ids.qpos_adr[:2]])
    if carry is not None:
        state = restore_carry(m, data, carry)
    kidnap = {step: loc for step, loc in config.kidnap}
    points = np.array(world.spec.location_points, np.float64).reshape(-1, 2)
    n_k = p.obstacle_p0.shape[0]
    factor = config.resample_factor
    rays = RayCaster(world)
    qpos_adr, dof_adr = ids.qpos_adr, ids.dof_adr
    n_loc, n_ev = len(world.spec.location_points), len(world.spec.events)
    record_shapes = dict(zip(A.StepRecord._fields, [(C.N_RAYS,), (C.N_RAYS,), (C.N_RAYS,), (), (3,), (),
                                                    (), (n_k, 3), (p.target_xy.shape[0],)]))
    for index, start in enumerate(range(0, config.steps, config.chunk_steps)):
        if index < start_chunk:
            continue
        length = min(config.chunk_steps, config.steps - start)
        noise = block_noise(key, start // factor, length // factor, factor, n_k)
        n_dist, n_wander, n_blink, n_switch = (np.asarray(x, np.float64) for x in noise)
        full = {k: np.zeros((length,) + shape, ARRAYS[k][0]) for k, shape in record_shapes.items()}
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
            dist, geomid = rays.cast(data)
            touch = data.sensordata[ids.touch_adr]
            state, qvel, wheels, rec = A.agent_step(
                np, p, c, state, pose, dist, geomid, touch, n_dist[i], n_wander[i], n_switch[i],
                obstacle_mocap, None if steering is None else float(steering[t]))
            data.qvel[dof_adr] = qvel
            data.ctrl[ids.wheel_act] = wheels
            mujoco.mj_step(m, data)
            for k, v in zip(A.StepRecord._fields, rec):
                full[k][i] = v
        if not np.all(np.isfinite(data.qpos)):
            raise PhysicsError(f"non-finite physics state in chunk {index} (steps {start}..{start + length})")
        resampled = resample_records(np, full, factor, n_loc, n_ev)
        yield Chunk(index, full, resampled, save_carry(m, data, state))
