"""MJX backend: a batch of rollouts, vmapped over seeds, ``lax.scan`` over time, in chunks.

The step for one robot is the C backend's step with jax.numpy: the same
``agent.world_step`` / ``agent.agent_step`` functions, the rays cast with one
``mjx.ray`` per site (distance and hit geom), touch sensors from MJX's sensordata.
Batch element ``b`` uses seed ``config.seed + b``: its noise is the C backend's for
that seed (``noise.block_noise``), so the two backends agree within float32 error.
Each chunk is resampled on the device; while the host writes chunk k, the device
already computes chunk k + 1 (JAX's asynchronous dispatch).
"""

from __future__ import annotations

from functools import partial
from typing import Iterator, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjcf import constants as C

from . import agent as A
from .config import RolloutConfig
from .mjx_import import load_mjx
from .noise import block_noise, rollout_key
from .resample import resample_records
from .world import SimWorld


class BatchChunk(NamedTuple):
    index: int
    full: dict | None     # (B, T, ...) host arrays, when full-rate data is kept
    resampled: dict       # (B, T / factor, ...) host arrays


class MjxRollout:
    """Compiled chunk function of one world, config and batch size."""

    def __init__(self, world: SimWorld, config: RolloutConfig, batch: int):
        self.mjx = mjx = load_mjx()
        self.world, self.config, self.batch = world, config, batch
        p = world.params
        if not config.noise:
            p = p._replace(noise_sigma=np.float32(0.0))
        self.params = jax.tree.map(jnp.asarray, p)
        self.model = mjx.put_model(world.model)
        self.n_obstacles = p.obstacle_p0.shape[0]
        self.keys = jax.vmap(rollout_key)(config.seed + jnp.arange(batch, dtype=jnp.uint32))
        self.points = jnp.asarray(np.array(world.spec.location_points, np.float32).reshape(-1, 2))
        # model and params are arguments, not constants baked into the program: compiling is
        # faster and one compiled program serves every seed and config of a world and shape
        self.chunk_fn = jax.jit(self._chunk, static_argnames=("length", "full_rate"))

    def initial_carry(self):
        mjx, ids = self.mjx, self.world.ids
        data = mjx.make_data(self.model)
        qpos = jnp.asarray(self.world.model.key_qpos[0], jnp.float32)   # keyframe "start"
        data = mjx.forward(self.model, data.replace(qpos=qpos))
        agent = A.initial_state(jnp, self.params, qpos[ids.qpos_adr[:2]])
        one = (data, agent)
        return jax.tree.map(lambda x: jnp.broadcast_to(x, (self.batch,) + x.shape), one)

    def _step(self, m, p, carry, inputs):
        mjx, ids = self.mjx, self.world.ids
        data, state = carry
        n_dist, n_wander, n_blink, kidnap = inputs
        qpos = data.qpos
        if self.points.shape[0]:
            moved = kidnap >= 0
            xy = jnp.where(moved, self.points[jnp.maximum(kidnap, 0)], qpos[ids.qpos_adr[:2]])
            qpos = qpos.at[ids.qpos_adr[:2]].set(xy)
            state = state._replace(prev_xy=jnp.where(moved, xy, state.prev_xy))
        pose = qpos[ids.qpos_adr]
        state, target_mocap, obstacle_mocap = A.world_step(jnp, p, state, pose[:2], n_blink)
        mocap = data.mocap_pos
        if len(ids.target_mocap):
            mocap = mocap.at[ids.target_mocap].set(target_mocap)
        if self.n_obstacles:
            mocap = mocap.at[ids.obstacle_mocap].set(obstacle_mocap)
        data = mjx.kinematics(m, data.replace(qpos=qpos, mocap_pos=mocap))
        direction = pose[2] + p.ray_angles
        vec = jnp.stack([jnp.cos(direction), jnp.sin(direction), jnp.zeros_like(direction)], axis=-1)
        pnt = jnp.array([pose[0], pose[1], p.radius])
        dist, geom = jax.vmap(lambda v: mjx.ray(m, data, pnt, v, tuple(C.RAY_GEOMGROUP.tolist()),
                                                True, ids.robot_body))(vec)
        touch = data.sensordata[ids.touch_adr]
        state, qvel, wheels, record = A.agent_step(jnp, p, self.config.controller, state, pose, dist,
                                                   geom, touch, n_dist, n_wander, obstacle_mocap)
        data = data.replace(qvel=data.qvel.at[ids.dof_adr].set(qvel),
                            ctrl=data.ctrl.at[ids.wheel_act].set(wheels))
        data = mjx.step(m, data)
        return (data, state), record

    def _kidnap_schedule(self, start, length):
        kidnap = np.full(length, -1, np.int32)
        for step, location in self.config.kidnap:
            if start <= step < start + length:
                kidnap[step - start] = location
        return kidnap

    def _chunk(self, m, p, carry, keys, start, kidnap, length: int, full_rate: bool):
        factor = self.config.resample_factor
        world = self.world

        def one(carry_b, key):
            noise = block_noise(key, start // factor, length // factor, factor, self.n_obstacles)
            carry_b, records = jax.lax.scan(partial(self._step, m, p), carry_b,
                                            (noise.distance, noise.wander, noise.blink, kidnap))
            full = dict(zip(A.StepRecord._fields, records))
            resampled = resample_records(jnp, full, factor, len(world.spec.location_points),
                                         len(world.spec.events))
            return carry_b, (full if full_rate else None, resampled)

        return jax.vmap(one)(carry, keys)


def rollout_mjx(world: SimWorld, config: RolloutConfig, batch: int) -> Iterator[BatchChunk]:
    """Runs ``batch`` rollouts (seeds ``config.seed .. + batch - 1``) and yields them chunk by chunk."""
    runner = MjxRollout(world, config, batch)
    carry = runner.initial_carry()
    starts = list(range(0, config.steps, config.chunk_steps))

    def launch(start):
        length = min(config.chunk_steps, config.steps - start)
        kidnap = jnp.asarray(runner._kidnap_schedule(start, length))
        return runner.chunk_fn(runner.model, runner.params, carry, runner.keys, jnp.int32(start),
                               kidnap, length=length, full_rate=config.full_rate)

    pending = launch(starts[0])
    for index in range(len(starts)):
        carry, (full, resampled) = pending
        if index + 1 < len(starts):
            pending = launch(starts[index + 1])      # dispatched before the host waits on chunk k
        resampled = jax.device_get(resampled)
        full = jax.device_get(full) if full is not None else None
        yield BatchChunk(index, full, resampled)
