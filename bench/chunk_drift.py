"""MJX env-steps/s along a rollout: is the rate a property of the chunk length or of the
robots' state? Runs ``--chunks`` consecutive chunks of ``--steps`` (one compiled program)
at one batch and prints each chunk's rate against the step it starts at, then (same
machine, same run) chunks of ``--long`` steps from the end state. Prints one table.

    python bench/chunk_drift.py [--world maze64_moving] [--batch 65536] [--steps 500]
                                [--chunks 20] [--long 5000] [--out FILE]
"""

from __future__ import annotations

import argparse
import time

import jax
from results_table import emit  # noqa: E402  (bench/ is on sys.path when run as a script)
from rollout import parse_with_kernels

from rcnav.sim.backend_mjx import MjxRollout
from rcnav.sim.config import RolloutConfig
from rcnav.sim.world import make_world


def timed(runner: MjxRollout, carry, start: int, steps: int):
    t0 = time.perf_counter()
    carry, out = runner.run_chunk(carry, start, steps, full_rate=False)
    jax.block_until_ready(out)
    return carry, time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--world", default="maze64_moving")
    parser.add_argument("--batch", type=int, default=65536)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--chunks", type=int, default=20)
    parser.add_argument("--long", type=int, default=5000, help="then two chunks of this length (0: none)")
    parser.add_argument("--out")
    args = parse_with_kernels(parser)
    world = make_world(args.world)
    total = args.steps * args.chunks + 3 * args.long
    config = RolloutConfig(world=args.world, steps=total, chunk_steps=args.steps, full_rate=False)
    runner = MjxRollout(world, config, args.batch)
    carry, start, rows = runner.initial_carry(), 0, []
    for length, count in ((args.steps, args.chunks), (args.long, 3 if args.long else 0)):
        for k in range(count):
            carry, s = timed(runner, carry, start, length)
            rows.append((start, length, s, args.batch * length / s, k == 0))
            print(rows[-1], flush=True)
            start += length
    lines = [f"{args.world}, batch {args.batch:,}, {jax.devices()[0].device_kind}, jax {jax.__version__}; "
             "each chunk's rate against the step it starts at (a chunk length's first chunk compiles)", "",
             "| first step | chunk steps | s | env-steps/s |", "|---:|---:|---:|---:|"]
    for first, length, s, rate, compiles in rows:
        lines.append(f"| {first:,} | {length:,} | {s:.2f} | {'(compiles) ' if compiles else ''}{rate:,.0f} |")
    emit(lines, args.out)


if __name__ == "__main__":
    main()
