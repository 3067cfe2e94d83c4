"""Time to generate the paper's datasets with the C backend on this machine (one process each),
beside the bare MuJoCo rate of the same model.

Prints one table: world, control steps, wall time (world build, rollout, resampling and
writing the Zarr store with full-rate data), steps/s; the bare rate (``mj_step`` and one
17-ray ``mj_multiRay`` cast per step from the robot's pose on the same compiled model, the
robot driven straight ahead, nothing else; measured in the same run) and the ratio of the
two, which issue 19 wants at >= 40 % on every world; and the rate of a batch of seeds
stepped in lockstep in the same single process (``backend_c.rollout_c_batch``, in memory:
control steps of all its rollouts per second), what ``rcnav generate --batch N --backend c``
runs in each of its processes, with its ratio to the bare rate.

    python bench/generate.py [--only exp5] [--bare-steps 50000] [--lockstep 16] [--out bench/results/generate.md]
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
from pathlib import Path

from rcnav.sim.config import RolloutConfig
from rcnav.sim.generate import generate
from results_table import emit  # noqa: E402  (bench/ is on sys.path when run as a script)

EXPERIMENTS = {   # paper Table 1: world, time steps before resampling
    "exp1": ("corridor", 120_000),
    "exp2": ("corridor_blink", 120_000),
    "exp3": ("maze64", 180_000),
    "exp4": ("symmetric29", 120_000),
    "exp5": ("maze64_moving", 360_000),
}


def bare_rate(world_name: str, steps: int) -> float:
    """Steps/s of mj_step plus one 17-ray cast per step from the robot's pose, the robot driven
    straight ahead at its speed (into the walls and along them, contacts included)."""
    import mujoco
    import numpy as np

    from rcnav.mjcf import constants as C
    from rcnav.sim.backend_c import RayCaster, reset
    from rcnav.sim.world import make_world

    world = make_world(world_name)
    model, ids, speed = world.model, world.ids, world.spec.robot.speed
    data = mujoco.MjData(model)
    reset(world, data)
    caster = RayCaster(world)
    angles = np.radians(C.RAY_ANGLES_DEG)
    origin, directions = np.array([0.0, 0.0, world.spec.robot.radius]), np.zeros((C.N_RAYS, 3))
    start = time.perf_counter()
    for _ in range(steps):
        x, y, heading = data.qpos[ids.qpos_adr]
        origin[0], origin[1] = x, y
        directions[:, 0], directions[:, 1] = np.cos(heading + angles), np.sin(heading + angles)
        caster.cast(data, origin, directions)
        data.qvel[ids.dof_adr] = (speed * np.cos(heading), speed * np.sin(heading), 0.0)
        mujoco.mj_step(model, data)
    return steps / (time.perf_counter() - start)


def lockstep_rate(world_name: str, batch: int, steps: int) -> float:
    """Control steps/s of ``batch`` rollouts of ``steps`` steps in lockstep in this process."""
    from rcnav.sim.backend_c import rollout_c_batch
    from rcnav.sim.world import make_world

    world = make_world(world_name)
    config = RolloutConfig(world=world_name, steps=steps, chunk_steps=steps)
    start = time.perf_counter()
    for _ in rollout_c_batch(world, config, batch):
        pass
    return batch * steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--only", nargs="*", default=list(EXPERIMENTS))
    parser.add_argument("--bare-steps", type=int, default=50_000)
    parser.add_argument("--lockstep", type=int, default=16, help="seeds stepped together in one process")
    parser.add_argument("--lockstep-steps", type=int, default=10_000)
    parser.add_argument("--out")
    args = parser.parse_args()
    # warm-up: imports and the JIT of the noise draws are paid once per process
    with tempfile.TemporaryDirectory() as tmp:
        generate(RolloutConfig(world="corridor", steps=10_000), Path(tmp) / "w.zarr", progress=False)
    rows = []
    for name in args.only:
        world, steps = EXPERIMENTS[name]
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            path = generate(RolloutConfig(world=world, steps=steps), Path(tmp) / "d.zarr", progress=False)
            seconds = time.perf_counter() - start
            size = sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
        bare = bare_rate(world, args.bare_steps)
        lockstep = lockstep_rate(world, args.lockstep, args.lockstep_steps)
        rows.append((name, world, steps, seconds, steps / seconds, size / 2**20, bare, lockstep))
    lines = [f"C backend, one process, {platform.processor() or platform.machine()}, "
             f"Python {platform.python_version()}; bare: mj_step + one 17-ray mj_multiRay per step (driving straight), "
             f"{args.bare_steps:,} steps; lockstep: {args.lockstep} seeds x {args.lockstep_steps:,} steps in one "
             "process, in memory", "",
             "| experiment | world | steps | seconds | steps/s | store MiB | bare MuJoCo steps/s | ratio "
             f"| lockstep x{args.lockstep} steps/s | ratio |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    lines += [f"| {n} | {w} | {s:,} | {t:.1f} | {r:,.0f} | {m:.1f} | {b:,.0f} | {100 * r / b:.0f} % "
              f"| {k:,.0f} | {100 * k / b:.0f} % |"
              for n, w, s, t, r, m, b, k in rows]
    emit(lines, args.out)


if __name__ == "__main__":
    main()
