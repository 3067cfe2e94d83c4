"""Where an MJX step's time goes: each part of the step timed alone, side by side.

Every row is a ``lax.scan`` over ``--steps`` steps, vmapped over the batch, from the
state a real rollout reached after one chunk (so contacts and obstacle positions are
those of the rollout). Rows:

  rollout step                   the whole step of ``MjxRollout`` (rays, controller,
                                 labels, resampling, ``mjx.step``)
  rollout step, MJX's mocap     the same with MJX's own paths (``backend_mjx.mjx_model``,
    bodies and sensor pass       movers "mocap"): targets and obstacles as mocap bodies and
                                 the touch sensors from MJX's sensor pass (the others: world
                                 geoms and ``touch_mjx``)
  rollout step, mjx.ray pass     the same with ``mjx.ray`` on each ray (every geom)
                                 instead of the culled pass
  rollout step, no contacts      contacts disabled (what collision + constraints cost)
  rollout step, touch frozen     the touch readings not recomputed (they keep the start's
                                 values): what ``touch_mjx`` costs
  mjx.kinematics                 one kinematics pass of the stepped model, alone
  ray pass, culled               ``rays_mjx.cast`` (the geoms within sensor range), alone
  ray pass, mjx.ray              ``mjx.ray`` on each of the 17 rays, alone
  agent step                     readings, controller, labels (``agent.agent_step``) on
                                 fixed rays, alone

The rows without "rollout" are scans of that part alone (XLA fuses it differently inside
the whole step, so they are not an additive split of the first row).

    python bench/step_parts.py [--world maze64] [--batches 16384 65536] [--steps 200]
                               [--nondeterministic] [--out FILE]
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import os
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from rcnav.mjcf import constants as C
from rcnav.sim import agent as A
from rcnav.sim.backend_mjx import MjxRollout
from rcnav.sim.config import RolloutConfig
from rcnav.sim.mjx_import import load_mjx
from rcnav.sim.world import SimWorld, make_world
from results_table import emit  # noqa: E402  (bench/ is on sys.path when run as a script)
from rollout import parse_with_kernels, time_chunks  # noqa: E402  (the same measurement as bench/rollout.py)


def timed(fn, carry, steps: int) -> float:
    """Seconds per scan of ``steps`` applications of ``fn`` (best of two, compiled first)."""
    run = jax.jit(lambda c: jax.lax.scan(lambda c, _: (fn(c), None), c, None, length=steps)[0])
    jax.block_until_ready(run(carry))
    best = float("inf")
    for _ in range(2):
        start = time.perf_counter()
        jax.block_until_ready(run(carry))
        best = min(best, time.perf_counter() - start)
    return best


def mjx_ray_pass(world: SimWorld):
    """``mjx.ray`` on each ray: every geom tested (the pass the culled one replaces)."""
    mjx, ids = load_mjx(), world.ids
    return lambda m, d, pnt, vecs: jax.vmap(
        lambda v: mjx.ray(m, d, pnt, v, tuple(C.RAY_GEOMGROUP.tolist()), True, ids.robot_body))(vecs)


def rollout_time(world: SimWorld, batch: int, steps: int, every_geom: bool = False, movers: str = "geoms",
                 touch: bool = True):
    """(seconds per chunk, the runner, the carry after one chunk) of ``MjxRollout``
    (``touch=False``: without the touch readings; the stepped model has no sensor pass)."""
    config = RolloutConfig(world=world.spec.name, steps=steps, chunk_steps=steps, full_rate=False)
    runner = MjxRollout(world, config, batch, movers)
    if every_geom:
        runner.ray_pass = mjx_ray_pass(world)
    if not touch:                          # read when the chunk program is first traced
        runner.touch_sites = None
    best, _, carry = time_chunks(runner, steps)
    return best, runner, carry


def with_disabled(world: SimWorld, flag) -> SimWorld:
    model = copy.copy(world.model)
    model.opt.disableflags |= flag
    return dataclasses.replace(world, model=model)


def parts(world_name: str, batch: int, steps: int) -> list[tuple[str, float]]:
    mjx = load_mjx()
    world = make_world(world_name)
    seconds, runner, carry = rollout_time(world, batch, steps)
    rows = [("rollout step", seconds),
            ("rollout step, MJX's mocap bodies and sensor pass",
             rollout_time(world, batch, steps, movers="mocap")[0]),
            ("rollout step, mjx.ray pass", rollout_time(world, batch, steps, every_geom=True)[0]),
            ("rollout step, no contacts",
             rollout_time(with_disabled(world, mujoco.mjtDisableBit.mjDSBL_CONTACT), batch, steps)[0]),
            ("rollout step, touch frozen", rollout_time(world, batch, steps, touch=False)[0])]
    data, state = carry
    m, ids, p, config = runner.model, world.ids, runner.params, runner.config

    def kinematics(d):
        return mjx.kinematics(m, d.replace(qpos=d.qpos + 1e-6))
    rows.append(("mjx.kinematics", timed(jax.vmap(kinematics), data, steps)))

    def ray_input(d):
        pose = d.qpos[ids.qpos_adr]
        direction = pose[2] + p.ray_angles
        vec = jnp.stack([jnp.cos(direction), jnp.sin(direction), jnp.zeros_like(direction)], -1)
        return jnp.array([pose[0], pose[1], p.radius]), vec

    def ray_part(ray_pass):
        def part(c):
            d, acc = c
            pnt, vec = ray_input(d)
            dist, geom = ray_pass(m, d, pnt + acc * 1e-9, vec)
            return d, acc + dist[0] + geom[0]
        return jax.vmap(part)

    acc = jnp.zeros(batch, jnp.float32)
    rows.append(("ray pass, culled", timed(ray_part(runner.ray_pass), (data, acc), steps)))
    rows.append(("ray pass, mjx.ray", timed(ray_part(mjx_ray_pass(world)), (data, acc), steps)))

    pnt, vec = jax.vmap(ray_input)(data)
    dist, geom = jax.vmap(lambda d, pn, v: runner.ray_pass(m, d, pn, v))(data, pnt, vec)
    touch = data.sensordata[:, ids.touch_adr]
    zeros = jnp.zeros(C.N_RAYS, jnp.float32)

    def agent(c):
        s, pose, *readings = c
        s, qvel, wheels, record = A.agent_step(jnp, p, config.controller, s, pose, *readings[:3],
                                               zeros, jnp.float32(0.0), jnp.float32(1.0), readings[3], None)
        return (s, pose + 1e-6 * qvel, *readings)
    poses = data.qpos[:, ids.qpos_adr]
    obstacles = data.mocap_pos[:, ids.obstacle_mocap]
    rows.append(("agent step", timed(jax.vmap(agent), (state, poses, dist, geom, touch, obstacles), steps)))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--world", default="maze64")
    parser.add_argument("--batches", nargs="*", type=int, default=[16384, 65536])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--out")
    args = parse_with_kernels(parser)
    device = jax.devices()[0].device_kind
    lines = [f"Parts of one MJX step, {args.world}, {device}, jax {jax.__version__}, scans of "
             f"{args.steps} steps; XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}", "", "| part | batch | ns per env-step | env-steps/s |",
             "|---|---:|---:|---:|"]
    for batch in args.batches:
        for name, seconds in parts(args.world, batch, args.steps):
            per = seconds / (batch * args.steps)
            lines.append(f"| {name} | {batch:,} | {per * 1e9:,.1f} | {1 / per:,.0f} |")
            print(lines[-1], flush=True)
    emit(lines, args.out)


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
