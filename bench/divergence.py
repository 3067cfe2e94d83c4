"""Closed-loop horizon: for how many control steps C MuJoCo (float64) and MJX (float32)
stay within 1 cm of each other, controller and noise in the loop, per world and seed.

The step is a chain of threshold decisions (wall lost, front blocked, obstacle turns back),
so once float32 rounding tips one of them the two runs part; this measures when.

    python bench/divergence.py [--worlds ...] [--seeds 4] [--steps 3000]
"""

from __future__ import annotations

import argparse

import numpy as np

from rcnav.sim.backend_c import rollout_c
from rcnav.sim.backend_mjx import rollout_mjx
from rcnav.sim.config import RolloutConfig
from rcnav.sim.world import make_world


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--worlds", nargs="*", default=["corridor", "maze64"])
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--tolerance", type=float, default=0.01, help="[m]")
    args = parser.parse_args()
    print(f"steps until |pose difference| > {args.tolerance} m (of {args.steps}), noise on")
    print("| world | " + " | ".join(f"seed {s}" for s in range(args.seeds)) + " | median |")
    print("|---|" + "---:|" * (args.seeds + 1))
    for name in args.worlds:
        world = make_world(name)
        config = RolloutConfig(world=name, steps=args.steps, chunk_steps=args.steps)
        mjx_pose = next(rollout_mjx(world, config, args.seeds)).full["pose"]
        horizons = []
        for seed in range(args.seeds):
            c_pose = next(rollout_c(world, RolloutConfig(**{**config.__dict__, "seed": seed}))).full["pose"]
            err = np.linalg.norm(mjx_pose[seed, :, :2] - c_pose[:, :2], axis=1)
            apart = np.flatnonzero(err > args.tolerance)
            horizons.append(int(apart[0]) if len(apart) else args.steps)
        cells = " | ".join(f"{h:,}" + ("+" if h == args.steps else "") for h in horizons)
        print(f"| {name} | {cells} | {int(np.median(horizons)):,} |", flush=True)


if __name__ == "__main__":
    main()
