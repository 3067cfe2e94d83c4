"""Time to generate the paper's datasets with the C backend on this machine (one core each).

Prints one table: world, control steps, wall time (world build, rollout, resampling
and writing the Zarr store with full-rate data), steps/s. The target of the
foundation issue: the exp-5 dataset (maze64_moving, 360,000 steps) in at most 60 s.

    python bench/generate.py [--only exp5] [--out bench/results/generate.md]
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


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--only", nargs="*", default=list(EXPERIMENTS))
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
        rows.append((name, world, steps, seconds, steps / seconds, size / 2**20))
    lines = [f"C backend, one process, {platform.processor() or platform.machine()}, "
             f"Python {platform.python_version()}", "",
             "| experiment | world | steps | seconds | steps/s | store MiB |",
             "|---|---|---:|---:|---:|---:|"]
    lines += [f"| {n} | {w} | {s:,} | {t:.1f} | {r:,.0f} | {m:.1f} |" for n, w, s, t, r, m in rows]
    emit(lines, args.out)


if __name__ == "__main__":
    main()
