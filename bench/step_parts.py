"""Where an MJX step's time goes: each part of the step timed alone, side by side.

Every row is a ``lax.scan`` of one part over ``--steps`` steps, vmapped over the batch,
from the state a real rollout reached after one chunk (so contacts and obstacle
positions are those of the rollout). Rows:

  rollout step          the whole step of ``MjxRollout`` (rays, controller, labels,
                        resampling, ``mjx.step``)
  mjx.step              the physics step alone (the wheel speeds held at their last value)
  mjx.step, no contacts the same with contacts disabled (what collision + constraints cost)
  mjx.step, no sensors  the same model without its 17 touch sensors
  mjx.kinematics        the kinematics pass the ray pass needs
  ray pass, culled      ``rays_mjx.cast``: the geoms within sensor range
  ray pass, mjx.ray     ``mjx.ray`` on each of the 17 rays (every geom)
  agent step            readings, controller, labels (``agent.agent_step``) on fixed rays

    python bench/step_parts.py [--world maze64] [--batches 16384 65536] [--steps 200] [--out FILE]
"""

from __future__ import annotations

import argparse
import copy
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjcf import constants as C
from sim import agent as A
from sim.backend_mjx import MjxRollout
from sim.config import RolloutConfig
from sim.mjx_import import load_mjx
from sim.rays_mjx import cast
from sim.world import make_world
from results_table import emit  # noqa: E402  (bench/ is on sys.path when run as a script)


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


def parts(world_name: str, batch: int, steps: int) -> list[tuple[str, float]]:
    mjx = load_mjx()
    world = make_world(world_name)
    config = RolloutConfig(world=world_name, steps=steps, chunk_steps=steps, full_rate=False)
    runner = MjxRollout(world, config, batch)
    carry = runner.initial_carry()
    carry, _ = runner.run_chunk(carry, 0, steps, full_rate=False)      # a realistic state
    best = float("inf")
    for _ in range(3):       # the first call with a device-made carry may compile again
        start = time.perf_counter()
        jax.block_until_ready(runner.run_chunk(carry, 0, steps, full_rate=False))
        best = min(best, time.perf_counter() - start)
    rows = [("rollout step", best)]
    data, state = carry
    m, ids, p = runner.model, world.ids, runner.params

    no_contact = copy.copy(world.model)
    no_contact.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    no_sensor = copy.copy(world.model)
    no_sensor.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    for name, model in [("mjx.step", m), ("mjx.step, no contacts", mjx.put_model(no_contact)),
                        ("mjx.step, no sensors", mjx.put_model(no_sensor))]:
        rows.append((name, timed(jax.vmap(lambda d, model=model: mjx.step(model, d)), data, steps)))

    def kinematics(d):
        return mjx.kinematics(m, d.replace(qpos=d.qpos + 1e-6))
    rows.append(("mjx.kinematics", timed(jax.vmap(kinematics), data, steps)))

    def ray_input(d):
        pose = d.qpos[ids.qpos_adr]
        direction = pose[2] + p.ray_angles
        vec = jnp.stack([jnp.cos(direction), jnp.sin(direction), jnp.zeros_like(direction)], -1)
        return jnp.array([pose[0], pose[1], p.radius]), vec

    def culled(c):
        d, acc = c
        pnt, vec = ray_input(d)
        dist, geom = cast(runner.rays, m, d, pnt + acc * 1e-9, vec)
        return d, acc + dist[0] + geom[0]

    def every_geom(c):
        d, acc = c
        pnt, vec = ray_input(d)
        dist, geom = jax.vmap(lambda v: mjx.ray(m, d, pnt + acc * 1e-9, v, tuple(C.RAY_GEOMGROUP.tolist()),
                                                True, ids.robot_body))(vec)
        return d, acc + dist[0] + geom[0]

    acc = jnp.zeros(batch, jnp.float32)
    rows.append(("ray pass, culled", timed(jax.vmap(culled), (data, acc), steps)))
    rows.append(("ray pass, mjx.ray", timed(jax.vmap(every_geom), (data, acc), steps)))

    pnt, vec = jax.vmap(ray_input)(data)
    dist, geom = jax.vmap(lambda d, pn, v: cast(runner.rays, m, d, pn, v))(data, pnt, vec)
    touch = data.sensordata[:, ids.touch_adr]
    zeros = jnp.zeros((batch, C.N_RAYS), jnp.float32)

    def agent(c):
        s, pose = c
        s, qvel, wheels, record = A.agent_step(jnp, p, config.controller, s, pose, dist[0], geom[0],
                                               touch[0], zeros[0], jnp.float32(0.0), jnp.zeros((0, 3)), None)
        return s, pose + 1e-6 * qvel
    poses = data.qpos[:, ids.qpos_adr]
    rows.append(("agent step", timed(jax.vmap(agent), (state, poses), steps)))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--world", default="maze64")
    parser.add_argument("--batches", nargs="*", type=int, default=[16384, 65536])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--out")
    args = parser.parse_args()
    device = jax.devices()[0].device_kind
    lines = [f"Parts of one MJX step, {args.world}, {device}, jax {jax.__version__}, scans of "
             f"{args.steps} steps", "", "| part | batch | ns per env-step | env-steps/s |",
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
