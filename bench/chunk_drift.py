"""MJX env-steps/s along a rollout: is the rate a property of the chunk length or of the
robots' state? Runs ``--chunks`` consecutive chunks of ``--steps`` (one compiled program)
at one batch and prints each chunk's rate against the step it starts at, then (same
machine, same run) chunks of ``--long`` steps from the end state, once per ``--solve``
(``compact``: rcnav's step, the constraint solve only for the robots that need it,
``sim/solve_mjx.py``; ``whole``: ``mjx.step``, the solve over the whole batch; the same
bits on the CPU, and the table says whether they end at the same bits here). Prints one table.

    python bench/chunk_drift.py [--world maze64_moving] [--batch 65536] [--steps 500]
                                [--chunks 20] [--long 5000] [--start paper] [--solve compact whole]
                                [--out FILE]
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np
from results_table import emit  # noqa: E402  (bench/ is on sys.path when run as a script)
from rollout import SOLVES, parse_with_kernels

from rcnav.sim.backend_mjx import MjxRollout
from rcnav.sim.config import RolloutConfig
from rcnav.sim.world import make_world


def timed(runner: MjxRollout, carry, start: int, steps: int):
    t0 = time.perf_counter()
    carry, out = runner.run_chunk(carry, start, steps, full_rate=False)
    jax.block_until_ready(out)
    return carry, time.perf_counter() - t0


def same_end(ends: dict) -> str:
    """Whether the solves left every element at the same pose (bit for bit), when both ran."""
    if len(ends) < 2:
        return ""
    a, b = ends.values()
    moved = np.any(a != b, axis=-1)
    return (f"; the final qpos of the two solves: {'the same bits' if not moved.any() else 'NOT the same bits'} "
            f"({int(moved.sum())} of {len(moved)} elements differ, "
            f"largest difference {float(np.abs(a - b).max()):.3g})")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--world", default="maze64_moving")
    parser.add_argument("--batch", type=int, default=65536)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--chunks", type=int, default=20)
    parser.add_argument("--long", type=int, default=5000, help="then three chunks of this length (0: none)")
    parser.add_argument("--start", default="paper", choices=["paper", "random"],
                        help="every element from the paper's start pose, or each from its own (sim.start)")
    parser.add_argument("--solve", nargs="*", default=list(SOLVES), choices=SOLVES)
    parser.add_argument("--out")
    args = parse_with_kernels(parser)
    world = make_world(args.world)
    total = args.steps * args.chunks + 3 * args.long
    config = RolloutConfig(world=args.world, steps=total, chunk_steps=args.steps, full_rate=False,
                           start=args.start)
    plan = ([(args.steps, k == 0) for k in range(args.chunks)]
            + [(args.long, k == 0) for k in range(3 if args.long else 0)])
    seconds, ends = {}, {}
    for solve in args.solve:
        runner = MjxRollout(world, config, args.batch, compact_solve=solve == "compact")
        carry, start, seconds[solve] = runner.initial_carry(), 0, []
        for length, _ in plan:
            carry, s = timed(runner, carry, start, length)
            seconds[solve].append(s)
            print(solve, start, length, f"{args.batch * length / s:,.0f}", flush=True)
            start += length
        ends[solve] = jax.device_get(carry[0].qpos)
    lines = [f"{args.world}, batch {args.batch:,}, {args.start} starts, {jax.devices()[0].device_kind}, "
             f"jax {jax.__version__}; "
             "env-steps/s of each chunk against the step it starts at (a chunk length's first chunk compiles); "
             "solve: compact = the constraint solve only for the robots that need it, whole = mjx.step's"
             + same_end(ends), "",
             "| first step | chunk steps | " + " | ".join(f"{s} s | {s} env-steps/s" for s in args.solve) + " |",
             "|---:|---:|" + "---:|---:|" * len(args.solve)]
    first = 0
    for k, (length, compiles) in enumerate(plan):
        cells = [f"{seconds[s][k]:.2f} | {'(compiles) ' if compiles else ''}{args.batch * length / seconds[s][k]:,.0f}"
                 for s in args.solve]
        lines.append(f"| {first:,} | {length:,} | " + " | ".join(cells) + " |")
        first += length
    emit(lines, args.out)


if __name__ == "__main__":
    main()
