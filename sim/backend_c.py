"""C MuJoCo backend: one rollout on the CPU, step by step, in chunks.

Each step is ``step.control_step`` with numpy and :class:`CPhysics`: targets and
obstacles move, the kinematics are updated, the 17 rays are cast in one ``mj_multiRay``
call from the chassis centre (distance and hit geom: the distance and colour readings),
the touch sensors are read, the controller steers, the base velocity is set from the
wheel speeds and ``mj_step`` advances the physics.
"""

from __future__ import annotations

from typing import Iterator, NamedTuple

import mujoco
import numpy as np

from rcnav.errors import RcnavError
from rcnav.mjcf import constants as C

from . import agent as A
from . import schema
from .carry import CARRY_FIELDS, from_carry, to_carry
from .config import RolloutConfig
from .noise import block_noise, rollout_key
from .params import host_params
from .resample import resample_records
from .step import Physics, StepInputs, control_step, healthy
from .store import ARRAYS
from .world import SimWorld


class Chunk(NamedTuple):
    index: int
    full: dict        # full-rate arrays of this chunk
    resampled: dict   # resampled arrays of this chunk
    carry: dict       # everything needed to continue after this chunk (``carry.to_carry``)
    resets: list      # steps at which the physics guard restarted the rollout (``step.MAX_SPEED``)


def save_carry(data: mujoco.MjData, state: A.AgentState) -> dict:
    """The rollout's carry (``carry.to_carry``: the same named fields as the MJX backend's).
    The noise needs no carry: it is a function of the seed and the block index."""
    return to_carry({k: getattr(data, k) for k in CARRY_FIELDS}, state)


def restore_carry(data: mujoco.MjData, carry: dict) -> A.AgentState:
    physics, state = from_carry(carry)
    for k, v in physics.items():
        if k == "time":
            data.time = float(v)
        else:
            getattr(data, k)[:] = v
    return A.AgentState(**{k: (v if v.ndim else v[()]) for k, v in state._asdict().items()})


class PhysicsError(RcnavError, RuntimeError):
    """The physics state cannot be recovered: not finite even at the start pose."""


class RayCaster:
    """Casts the 17 rays of the robot in one ``mj_multiRay`` call (buffers reused)."""

    def __init__(self, world: SimWorld):
        self.model, self.ids = world.model, world.ids
        self.geom = np.zeros(C.N_RAYS, np.int32)
        self.dist = np.zeros(C.N_RAYS, np.float64)
        self.vec = np.zeros((C.N_RAYS, 3), np.float64)
        self.pnt = np.zeros(3, np.float64)
        self.cutoff = float(world.spec.robot.radius + world.spec.sensors.range)

    def cast(self, data: mujoco.MjData, origin, directions) -> tuple[np.ndarray, np.ndarray]:
        """(distance from ``origin``, geom id) of each ray along ``directions`` (17, 3); -1
        where nothing is hit (``step.ray_frame`` gives both for a pose).

        Uses the current kinematics of ``data`` (call ``mj_kinematics`` after moving bodies).
        """
        self.pnt[:] = origin
        self.vec[:] = directions
        mujoco.mj_multiRay(self.model, data, self.pnt, self.vec.reshape(-1), C.RAY_GEOMGROUP, 1,
                           self.ids.robot_body, self.geom, self.dist, None, C.N_RAYS, self.cutoff)
        return self.dist, self.geom


def reset(world: SimWorld, data: mujoco.MjData) -> None:
    """Puts the robot at the world's start pose (the model's keyframe ``start``)."""
    mujoco.mj_resetDataKeyframe(world.model, data, 0)
    mujoco.mj_forward(world.model, data)


class CPhysics(Physics):
    """The C MuJoCo side of ``step.control_step``: one ``MjData``, changed in place and passed
    through; decisions that MJX takes with ``where`` are Python branches here."""

    def __init__(self, world: SimWorld, p):
        self.world, self.model, self.ids, self.p = world, world.model, world.ids, p
        self.rays = RayCaster(world)

    def restart(self, data, state, ok):
        if not ok:
            reset(self.world, data)
            if not healthy(np, data.qpos, data.qvel):
                raise PhysicsError(f"world {self.world.spec.name!r}: the physics state is not finite "
                                   "at the start pose")
            state = A.initial_state(np, self.p, data.qpos[self.ids.qpos_adr[:2]])
        return data, state

    def move_to(self, data, xy, moved):
        if moved:
            data.qpos[self.ids.qpos_adr[:2]] = xy
        return data

    def place(self, data, target_mocap, obstacle_mocap):
        ids = self.ids
        if len(ids.target_mocap):
            data.mocap_pos[ids.target_mocap] = target_mocap
        if len(ids.obstacle_mocap):
            data.mocap_pos[ids.obstacle_mocap] = obstacle_mocap
        mujoco.mj_kinematics(self.model, data)
        return data

    def cast(self, data, origin, directions):
        return self.rays.cast(data, origin, directions)

    def advance(self, data, base_velocity, wheels):
        data.qvel[self.ids.dof_adr] = base_velocity
        data.ctrl[self.ids.wheel_act] = wheels
        mujoco.mj_step(self.model, data)
        return data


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
        state = restore_carry(data, carry)
    kidnap = {step: loc for step, loc in config.kidnap}
    points = np.array(world.spec.location_points, np.float64).reshape(-1, 2)
    n_k = p.obstacle_p0.shape[0]
    factor = config.resample_factor
    sim = CPhysics(world, p)
    n_loc, n_ev = len(world.spec.location_points), len(world.spec.events)
    record_shapes = schema.record_shapes(schema.dims(n_k, p.target_xy.shape[0]))
    for index, start in enumerate(range(0, config.steps, config.chunk_steps)):
        if index < start_chunk:
            continue
        length = min(config.chunk_steps, config.steps - start)
        noise = block_noise(key, start // factor, length // factor, factor, n_k)
        n_dist, n_wander, n_blink, n_switch = (np.asarray(x, np.float64) for x in noise)
        full = {k: np.zeros((length,) + shape, ARRAYS[k][0]) for k, shape in record_shapes.items()}
        resets = []
        for i in range(length):
            t = start + i
            # a kidnapping only where one is scheduled: a Python branch, not a where per step
            inputs = StepInputs(n_dist[i], n_wander[i], n_blink[i], n_switch[i], kidnap.get(t),
                                None if steering is None else float(steering[t]))
            data, state, rec, reset_now = control_step(np, sim, p, c, points, data, state, inputs)
            if reset_now:
                resets.append(t)
            for k, v in zip(A.StepRecord._fields, rec):
                full[k][i] = v
        resampled = resample_records(np, full, factor, n_loc, n_ev)
        yield Chunk(index, full, resampled, save_carry(data, state), resets)
