"""C MuJoCo backend: rollouts on the CPU, step by step, in chunks; one rollout, or a batch
of them in lockstep in one process (:func:`rollout_c_batch`).

Each step is ``step.control_step`` with numpy and :class:`CPhysics`: targets and
obstacles move, the kinematics are updated, the 17 rays are cast in one ``mj_multiRay``
call from the chassis centre (distance and hit geom: the distance and colour readings),
the touch sensors are read, the controller steers, the base velocity is set from the
wheel speeds and ``mj_step`` advances the physics. In a batch the numpy part runs once for
all rollouts (arrays with a leading batch axis, each rollout's arithmetic unchanged, so
every rollout is bit-identical to the same seed alone) and the MuJoCo calls once per
rollout: the numpy dispatch, most of a step's cost, is shared.
"""

from __future__ import annotations

from typing import Iterator, NamedTuple

import mujoco
import numpy as np

from rcnav.errors import RcnavError
from rcnav.mjcf import constants as C

from . import agent as A
from . import schema
from .carry import CARRY_FIELDS, BatchChunk, from_carry, to_carry
from .config import RolloutConfig
from .params import host_params
from .resample import resample_records
from .start import start_pose
from .step import Physics, StepInputs, control_step, healthy
from .store import ARRAYS
from .world import SimWorld


class Chunk(NamedTuple):
    """One chunk of a single rollout (:func:`rollout_c`)."""
    index: int
    full: dict        # full-rate arrays of this chunk
    resampled: dict   # resampled arrays of this chunk
    carry: dict       # everything needed to continue after this chunk (``carry.to_carry``)
    resets: list      # steps at which the physics guard restarted the rollout (``step.MAX_SPEED``)


def save_carry(data: mujoco.MjData, state: A.AgentState) -> dict:
    """One rollout's carry (``carry.to_carry``: the same named fields as the MJX backend's)
    from its ``MjData`` and its (unbatched) agent state. The noise needs no carry: it is a
    function of the seed and the block index."""
    return to_carry({k: getattr(data, k) for k in CARRY_FIELDS}, state)


def restore_carry(data: mujoco.MjData, carry: dict) -> A.AgentState:
    """Sets ``data`` from a carry; returns its agent state."""
    physics, state = from_carry(carry)
    for k, v in physics.items():
        if k == "time":
            data.time = float(v)
        else:
            getattr(data, k)[:] = v
    return A.AgentState(**{k: np.asarray(v) for k, v in state._asdict().items()})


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

    def cast(self, data: mujoco.MjData, origin, directions, dist=None, geom=None) -> tuple[np.ndarray, np.ndarray]:
        """(distance from ``origin``, geom id) of each ray along ``directions`` (17, 3); -1
        where nothing is hit (``step.ray_frame`` gives both for a pose). Written into
        ``dist`` (float64) and ``geom`` (int32), contiguous (17,) arrays, if given, else into
        this caster's buffers.

        Uses the current kinematics of ``data`` (call ``mj_kinematics`` after moving bodies).
        """
        dist = self.dist if dist is None else dist
        geom = self.geom if geom is None else geom
        self.pnt[:] = origin
        self.vec[:] = directions
        mujoco.mj_multiRay(self.model, data, self.pnt, self.vec.reshape(-1), C.RAY_GEOMGROUP, 1,
                           self.ids.robot_body, geom, dist, None, C.N_RAYS, self.cutoff)
        return dist, geom


def reset(world: SimWorld, data: mujoco.MjData, pose: np.ndarray | None = None) -> None:
    """Puts the robot at the world's start pose (the model's keyframe ``start``), or at
    ``pose`` (x, y, heading; ``sim.start.start_pose``)."""
    mujoco.mj_resetDataKeyframe(world.model, data, 0)
    if pose is not None:
        data.qpos[world.ids.qpos_adr] = pose
    mujoco.mj_forward(world.model, data)


def rows(parts: list) -> np.ndarray:
    """The rows of a batch stacked on a leading axis (one row: a view, no copy)."""
    return parts[0][None] if len(parts) == 1 else np.stack(parts)


class CPhysics(Physics):
    """The C MuJoCo side of ``step.control_step`` for a batch of rollouts in lockstep: ``data``
    is the list of their ``MjData`` (changed in place and passed through), every array the
    step sees has the batch axis first; decisions that MJX takes with ``where`` are Python
    branches here."""

    def __init__(self, world: SimWorld, p, starts: list | None = None):
        """``starts``: each rollout's start pose (None: the world's), where the guard restarts it."""
        self.world, self.model, self.ids, self.p = world, world.model, world.ids, p
        self.rays = RayCaster(world)
        self.starts = starts

    def pose(self, data):
        return rows([d.qpos[self.ids.qpos_adr] for d in data])

    def position(self, data):
        return rows([d.qpos for d in data])

    def velocity(self, data):
        return rows([d.qvel for d in data])

    def touch(self, data):
        return rows([d.sensordata[self.ids.touch_adr] for d in data])

    def restart(self, data, state, ok):
        if ok.all():
            return data, state
        fields = {k: np.array(v) for k, v in state._asdict().items()}
        for b in np.flatnonzero(~ok):
            reset(self.world, data[b], None if self.starts is None else self.starts[b])
            if not healthy(np, data[b].qpos, data[b].qvel):
                pose = data[b].qpos[self.ids.qpos_adr].tolist()
                raise PhysicsError(f"world {self.world.spec.name!r}: the physics state is not finite "
                                   f"at the start pose {pose}")
            start = A.initial_state(np, self.p, data[b].qpos[self.ids.qpos_adr[:2]])
            for k, v in fields.items():
                v[b] = getattr(start, k)
        return data, A.AgentState(**fields)

    def move_to(self, data, xy, moved):
        for b in np.flatnonzero(np.broadcast_to(moved, (len(data),))):
            data[b].qpos[self.ids.qpos_adr[:2]] = xy[b]
        return data

    def place(self, data, target_mocap, obstacle_mocap):
        ids = self.ids
        for b, d in enumerate(data):
            if len(ids.target_mocap):
                d.mocap_pos[ids.target_mocap] = target_mocap[b]
            if len(ids.obstacle_mocap):
                d.mocap_pos[ids.obstacle_mocap] = obstacle_mocap[b]
            mujoco.mj_kinematics(self.model, d)
        return data

    def cast(self, data, origin, directions):
        dist = np.empty((len(data), C.N_RAYS), np.float64)
        geom = np.empty((len(data), C.N_RAYS), np.int32)
        for b, d in enumerate(data):
            self.rays.cast(d, origin[b], directions[b], dist[b], geom[b])
        return dist, geom

    def advance(self, data, base_velocity, wheels):
        for b, d in enumerate(data):
            d.qvel[self.ids.dof_adr] = base_velocity[b]
            d.ctrl[self.ids.wheel_act] = wheels[b]
            mujoco.mj_step(self.model, d)
        return data


def rollout_c_batch(world: SimWorld, config: RolloutConfig, batch: int, start_chunk: int = 0,
                    carries: list[dict] | None = None, steering: np.ndarray | None = None) -> Iterator[BatchChunk]:
    """Runs ``batch`` rollouts (seeds ``config.seed .. + batch - 1``) in lockstep in this
    process and yields them chunk by chunk (``config.chunk_steps`` steps each), as
    ``backend_mjx.rollout_mjx`` does; each rollout is bit-identical to its seed run alone.

    Args:
      start_chunk, carries: continue after chunk ``start_chunk - 1`` from the per-rollout
        carries saved with it (``BatchChunk.carry``); bit-identical to an unbroken run.
      steering: (steps,) steering adjustments [deg] applied to every rollout instead of the
        controller's (open loop; the wheel speeds follow from them).
    """
    m, ids, p = world.model, world.ids, host_params(world.params)
    if not config.noise:
        p = p._replace(noise_sigma=0.0)
    c = config.controller
    datas = [mujoco.MjData(m) for _ in range(batch)]
    # the paper's start is the keyframe itself; a random one is set over it (``sim.start``)
    starts = None if config.start == "paper" else [start_pose(world.spec, config.seed + b, config.start)
                                                   for b in range(batch)]
    for b, d in enumerate(datas):
        reset(world, d, None if starts is None else starts[b])
    from .noise import chunk_noise, rollout_key      # JAX: imported by rollouts only (a replay needs none)

    keys = [rollout_key(config.seed + b) for b in range(batch)]
    if carries is not None:
        restored = [restore_carry(d, carry) for d, carry in zip(datas, carries)]
        state = A.AgentState(*(np.stack(v) for v in zip(*restored)))
    else:
        state = A.initial_state(np, p, np.stack([d.qpos[ids.qpos_adr[:2]] for d in datas]))
    kidnap = {step: loc for step, loc in config.kidnap}
    points = np.array(world.spec.location_points, np.float64).reshape(-1, 2)
    n_k = p.obstacle_p0.shape[0]
    factor = config.resample_factor
    sim = CPhysics(world, p, starts)
    n_loc, n_ev = len(world.spec.location_points), len(world.spec.events)
    record_shapes = schema.record_shapes(schema.dims(n_k, p.target_xy.shape[0]))
    for index, start in enumerate(range(0, config.steps, config.chunk_steps)):
        if index < start_chunk:
            continue
        length = min(config.chunk_steps, config.steps - start)
        draws = [chunk_noise(key, start // factor, length // factor, factor, n_k) for key in keys]
        # (length, B, ...): the draws of step i for every rollout at once
        n_dist, n_wander, n_blink, n_switch = (np.stack([np.asarray(d[j], np.float64) for d in draws], axis=1)
                                               for j in range(4))
        full = {k: np.zeros((batch, length) + shape, ARRAYS[k][0]) for k, shape in record_shapes.items()}
        resets = np.zeros((batch, length), bool)
        for i in range(length):
            t = start + i
            # a kidnapping only where one is scheduled: a Python branch, not a where per step
            inputs = StepInputs(n_dist[i], n_wander[i], n_blink[i], n_switch[i], kidnap.get(t),
                                None if steering is None else np.full(batch, float(steering[t])))
            datas, state, rec, reset_now = control_step(np, sim, p, c, points, datas, state, inputs)
            resets[:, i] = reset_now
            for k, v in zip(A.StepRecord._fields, rec):
                full[k][:, i] = v
        resampled = [resample_records(np, {k: v[b] for k, v in full.items()}, factor, n_loc, n_ev)
                     for b in range(batch)]
        carry = [save_carry(d, A.AgentState(*(v[b] for v in state))) for b, d in enumerate(datas)]
        yield BatchChunk(index, full, {k: np.stack([r[k] for r in resampled]) for k in resampled[0]},
                         resets, carry)


def rollout_c(world: SimWorld, config: RolloutConfig, start_chunk: int = 0,
              carry: dict | None = None, steering: np.ndarray | None = None) -> Iterator[Chunk]:
    """Runs one rollout and yields it chunk by chunk (``config.chunk_steps`` steps each): a
    batch of one (:func:`rollout_c_batch`).

    Args:
      start_chunk, carry: continue a rollout after chunk ``start_chunk - 1``, from the carry
        saved with it (``Chunk.carry``); the result is bit-identical to an unbroken run.
      steering: (steps,) steering adjustments [deg] to apply instead of the controller's
        (open loop; the wheel speeds follow from them).
    """
    for chunk in rollout_c_batch(world, config, 1, start_chunk, None if carry is None else [carry], steering):
        yield Chunk(chunk.index, {k: v[0] for k, v in chunk.full.items()},
                    {k: v[0] for k, v in chunk.resampled.items()}, chunk.carry[0],
                    (chunk.index * config.chunk_steps + np.flatnonzero(chunk.resets[0])).tolist())
