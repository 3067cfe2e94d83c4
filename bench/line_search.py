"""MJX env-steps/s with the Newton line search capped at 8 iterations (the worlds' models,
``mjcf.world.LS_ITERATIONS``) against MuJoCo's default 50, side by side in one run.

MJX runs the line search as a scan of ``ls_iterations`` steps whose body is a ``lax.cond``:
vmapped over a batch it evaluates every step for every robot whenever one robot of the
batch is in contact, so its cost follows how often any robot of the batch touches. Two
steerings show both ends: the controller's (closed loop: robots rarely touch) and open
loop (straight ahead, then a turn, from random starts: robots run into walls and boxes).
The rows count the steps at which at least one robot of the batch touches.

    python bench/line_search.py [--worlds maze64_moving] [--batches 64] [--steps 500] [--out FILE]
"""

from __future__ import annotations

import argparse
import platform
import time

import jax
import numpy as np

from rcnav.mjcf.world import LS_ITERATIONS
from rcnav.sim.backend_mjx import MjxRollout
from rcnav.sim.config import RolloutConfig
from rcnav.sim.world import make_world
from results_table import emit  # noqa: E402  (bench/ is on sys.path when run as a script)
from rollout import parse_with_kernels  # noqa: E402


def rate(world, batch: int, steps: int, ls_iterations: int, open_loop: bool) -> tuple[float, float]:
    """(env-steps/s, fraction of steps with a robot of the batch touching), best of two
    chunks after the compiling one."""
    config = RolloutConfig(world=world.spec.name, steps=steps, chunk_steps=steps, start="random", seed=3)
    runner = MjxRollout(world, config, batch)
    runner.model = runner.model.replace(opt=runner.model.opt.replace(ls_iterations=ls_iterations))
    steering = np.where(np.arange(steps) % 250 < 200, 0.0, 2.0).astype(np.float32) if open_loop else None
    carry = runner.initial_carry()
    best, touching = float("inf"), 0.0
    for i in range(3):
        start = time.perf_counter()
        _, (full, _, _) = jax.block_until_ready(runner.run_chunk(carry, 0, steps, True, steering))
        if i:
            best = min(best, time.perf_counter() - start)
        touching = float((np.asarray(full["contact"]).sum(-1) > 0).any(0).mean())
    return batch * steps / best, touching


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--worlds", nargs="*", default=["maze64_moving"])
    parser.add_argument("--batches", nargs="*", type=int, default=[64])
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--out")
    args = parse_with_kernels(parser)
    device = jax.devices()[0]
    where = device.device_kind if device.platform != "cpu" else f"cpu, {platform.machine()}"
    lines = [f"MJX env-steps/s by line-search cap, {where}, jax {jax.__version__}, chunks of {args.steps} "
             "steps, random starts, full-rate records", "",
             "| world | steering | batch | steps with a robot touching | ls 50 | "
             f"ls {LS_ITERATIONS} | x |", "|---|---|---:|---:|---:|---:|---:|"]
    for name in args.worlds:
        world = make_world(name)
        for open_loop in (False, True):
            for batch in args.batches:
                (slow, touching), (fast, _) = (rate(world, batch, args.steps, ls, open_loop)
                                               for ls in (50, LS_ITERATIONS))
                lines.append(f"| {name} | {'open loop' if open_loop else 'controller'} | {batch:,} | "
                             f"{touching:.1%} | {slow:,.0f} | {fast:,.0f} | {fast / slow:.2f} |")
                print(lines[-1], flush=True)
    emit(lines, args.out)


if __name__ == "__main__":
    main()
