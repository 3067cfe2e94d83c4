"""Env-steps per second: C MuJoCo on all cores against MJX at batch sizes 1 to 65536.

Everything a dataset needs is computed: controller, distances, colours, contacts,
labels, dynamic obstacles, and the on-device resampling; nothing is written (the
streaming rate is another row to add). Prints one table, measured in one run:

    python bench/rollout.py [--worlds maze64 maze64_moving] [--batches 1 256 4096 16384 65536]
                            [--steps 500] [--out bench/results/rollout-<card>.md]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import jax

from sim.backend_c import rollout_c
from sim.backend_mjx import MjxRollout
from sim.config import RolloutConfig
from sim.generate import cpu_process_pool
from sim.world import make_world


_WORLDS: dict = {}


def _c_rollout(args) -> int:
    """One C rollout in a worker; the world and the noise program are built once per worker."""
    world_name, steps, seed = args
    if world_name not in _WORLDS:
        _WORLDS[world_name] = make_world(world_name)
    world = _WORLDS[world_name]
    for _ in rollout_c(world, RolloutConfig(world=world_name, steps=steps, chunk_steps=1000, seed=seed)):
        pass
    return steps


def c_rate(world: str, steps: int, cores: int) -> float:
    with cpu_process_pool(cores) as pool:
        list(pool.map(_c_rollout, [(world, 1000, s) for s in range(cores)]))   # warm the workers
        start = time.perf_counter()
        total = sum(pool.map(_c_rollout, [(world, steps, s) for s in range(cores)]))
        return total / (time.perf_counter() - start)


def mjx_rate(world, steps: int, batch: int) -> tuple[float, float]:
    config = RolloutConfig(world=world.spec.name, steps=steps, chunk_steps=steps, full_rate=False)
    runner = MjxRollout(world, config, batch)
    carry = runner.initial_carry()

    def run(carry):
        return runner.run_chunk(carry, 0, steps, full_rate=False)

    start = time.perf_counter()
    carry, out = run(carry)
    jax.block_until_ready(out)
    compile_s = time.perf_counter() - start
    best = float("inf")
    for _ in range(2):
        start = time.perf_counter()
        carry, out = run(carry)
        jax.block_until_ready(out)
        best = min(best, time.perf_counter() - start)
    return batch * steps / best, compile_s


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--worlds", nargs="*", default=["maze64", "maze64_moving"])
    parser.add_argument("--batches", nargs="*", type=int, default=[1, 256, 4096, 16384, 65536])
    parser.add_argument("--steps", type=int, default=500, help="steps per MJX measurement")
    parser.add_argument("--cpu-steps", type=int, default=5000, help="steps per C rollout (x1000)")
    parser.add_argument("--out")
    args = parser.parse_args()
    cores = os.cpu_count() or 1
    device = jax.devices()[0].device_kind
    rows = []
    for name in args.worlds:
        world = make_world(name)
        c = c_rate(name, args.cpu_steps, cores)
        rows.append((name, f"C MuJoCo, {cores} processes", cores, c, None, 1.0))
        print(rows[-1], flush=True)
        for batch in args.batches:
            rate, compile_s = mjx_rate(world, args.steps, batch)
            rows.append((name, f"MJX ({device})", batch, rate, compile_s, rate / c))
            print(rows[-1], flush=True)
    lines = [f"env-steps/s, {device}, {cores} CPU cores ({platform.processor() or platform.machine()}), "
             f"jax {jax.__version__}; MJX chunks of {args.steps} steps, C rollouts of {args.cpu_steps}", "",
             "| world | backend | batch | env-steps/s | compile s | x C (all cores) |",
             "|---|---|---:|---:|---:|---:|"]
    for name, backend, batch, rate, compile_s, ratio in rows:
        comp = "" if compile_s is None else f"{compile_s:.0f}"
        lines.append(f"| {name} | {backend} | {batch:,} | {rate:,.0f} | {comp} | {ratio:.2f} |")
    text = "\n".join(lines)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
