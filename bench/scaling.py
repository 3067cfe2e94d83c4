"""MJX generation over 1, 2, 4 and 8 devices of one host: env-steps/s and efficiency.

Each device count runs in its own process that sees only that many devices (GPUs through
``CUDA_VISIBLE_DEVICES``; on a machine without GPUs, XLA CPU devices through
``--xla_force_host_platform_device_count``). The batch grows with the devices (weak
scaling: ``--per-device`` elements each), split over them by ``sim.backend_mjx``'s batch
sharding. Efficiency = rate / (devices x one-device rate); the target is >= 90 %.

    python bench/scaling.py [--world maze64] [--devices 1 2 4 8] [--per-device 16384]
                            [--steps 500] [--out bench/results/scaling-<card>.md]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from results_table import emit  # bench/ is on sys.path when run as a script

CHILD = """
import json, sys
sys.path.insert(0, sys.argv[4])          # bench/: the same measurement as bench/rollout.py
import jax
from rollout import mjx_rate
from rcnav.sim.backend_mjx import batch_sharding
from rcnav.sim.world import make_world
world, batch, steps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
rate, _ = mjx_rate(make_world(world), steps, batch)
print(json.dumps({"devices": len(jax.devices()), "kind": jax.devices()[0].device_kind,
                  "sharded": batch_sharding(batch) is not None, "rate": rate}))
"""


def gpu_count() -> int:
    try:
        out = subprocess.run(["nvidia-smi", "-L"], capture_output=True, text=True)
    except FileNotFoundError:
        return 0
    return len([line for line in out.stdout.splitlines() if line.startswith("GPU")])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--world", default="maze64")
    parser.add_argument("--devices", nargs="*", type=int, default=[1, 2, 4, 8])
    parser.add_argument("--per-device", type=int, default=16384)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--out")
    args = parser.parse_args()
    gpus = gpu_count()
    rows = []
    for n in args.devices:
        env = dict(os.environ)
        if gpus:
            if n > gpus:
                print(f"skipping {n} devices: this host has {gpus} GPUs", flush=True)
                continue
            env["CUDA_VISIBLE_DEVICES"] = ",".join(str(i) for i in range(n))
        else:
            env["JAX_PLATFORMS"] = "cpu"
            env["XLA_FLAGS"] = f"{env.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={n}".strip()
        t = time.perf_counter()
        run = subprocess.run([sys.executable, "-c", CHILD, args.world, str(n * args.per_device), str(args.steps),
                              str(Path(__file__).resolve().parent)],
                             capture_output=True, text=True, env=env)
        if run.returncode:
            raise SystemExit(run.stderr[-2000:])
        result = json.loads(run.stdout.strip().splitlines()[-1])
        result["wall"] = time.perf_counter() - t
        rows.append(result)
        print(result, flush=True)
    base = rows[0]["rate"] / rows[0]["devices"]
    lines = [f"MJX env-steps/s by device count, {args.world}, {args.per_device:,} elements per device, "
             f"chunks of {args.steps} steps, {rows[0]['kind']}", "",
             "| devices | batch | sharded | env-steps/s | x one device | efficiency |",
             "|---:|---:|---|---:|---:|---:|"]
    for r in rows:
        speedup = r["rate"] / base
        lines.append(f"| {r['devices']} | {r['devices'] * args.per_device:,} | {'yes' if r['sharded'] else 'no'} | "
                     f"{r['rate']:,.0f} | {speedup:.2f} | {speedup / r['devices']:.0%} |")
    emit(lines, args.out)


if __name__ == "__main__":
    main()
