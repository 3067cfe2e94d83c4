"""Memory of the nested selection against the length of the data: one harvest in memory
(up to ``reservoir.chunks.CHUNK`` samples) against three passes over chunks.

Each length runs in a fresh process (its own peak resident memory, ``VmHWM``), with the
nested selection as ``rcnav train`` runs it (3 outer folds, the default candidates, one
XLA device per core), on synthetic sequences shaped like exp. 3's (35 inputs in [0, 1],
64 location classes, each held for 50 samples, a trajectory restart every 3,600 samples).
A flat peak over lengths is what the chunked path is for; the throughput is
reservoir-samples (samples x seeds) per second of the whole selection (three harvests). On
a GPU the device's peak memory is given too (a row that runs out of it says so).

    python bench/nested_memory.py [--samples 20000,100000,1000000] [--seeds 2] [--neurons 400,1000]
                                  [--out bench/results/nested-memory-cpu2.md]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time


def child(samples: int, seeds: int, neurons: int, chunk: int | None, at_once: int | None) -> dict:
    """Runs one selection in this process; returns its figures."""
    if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                                   f" --xla_force_host_platform_device_count={os.cpu_count() or 1}").strip()
    import jax
    import numpy as np

    from rcnav import reservoir as R
    from rcnav.reservoir.chunks import CHUNK
    from rcnav.reservoir.nested import Readout, nested_cross_validate

    rng = np.random.default_rng(0)
    t = np.arange(samples)[:, None]
    inputs = (0.5 + 0.4 * np.sin(2 * np.pi * t / rng.uniform(20, 400, 35) + rng.uniform(0, 6, 35))
              + 0.05 * rng.standard_normal((samples, 35))).clip(0, 1).astype(np.float32)
    classes = ((np.arange(samples) // 50) % 64).astype(np.int32)
    starts = tuple(range(0, samples, 3600))
    reservoirs = R.make_reservoirs(jax.random.PRNGKey(0), seeds, 35, R.Architecture(n_neurons=neurons))
    chunk = CHUNK if chunk is None else chunk
    begin = time.perf_counter()
    result = nested_cross_validate(reservoirs, R.Hyperparameters(), inputs, classes, R.Task(64, False), 3,
                                   Readout(), starts=starts, chunk=chunk, seeds_at_once=at_once)
    seconds = time.perf_counter() - begin
    assert result.confusion[0, :, :, 1].sum() == seeds * samples        # every sample scored once
    peak = next(int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM"))
    stats = jax.local_devices()[0].memory_stats() or {}
    return {"samples": samples, "neurons": neurons, "at_once": at_once or seeds, "chunk": chunk,
            "passes": 1 if samples <= chunk else 3, "seconds": seconds, "peak_mib": peak / 1024,
            "device_peak_mib": stats.get("peak_bytes_in_use", 0) / 2**20,
            "rate": samples * seeds / seconds}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", default="20000,100000,1000000", help="comma-separated lengths")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--neurons", default="400", help="comma-separated reservoir sizes")
    parser.add_argument("--chunk", type=int, default=None, help="samples at once (default: reservoir.chunks.CHUNK)")
    parser.add_argument("--seeds-at-once", type=int, default=None, help="reservoirs computed together (default all)")
    parser.add_argument("--in-memory-up-to", type=int, default=100_000,
                        help="also run lengths up to this one as one harvest in memory (chunk = length)")
    parser.add_argument("--out", default=None)
    parser.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        print(json.dumps(child(args.child, args.seeds, int(args.neurons), args.chunk, args.seeds_at_once)))
        return
    from rcnav.reservoir.chunks import CHUNK
    rows = []
    for neurons in (int(v) for v in args.neurons.split(",")):
        for n in (int(v) for v in args.samples.split(",")):
            default = args.chunk or CHUNK
            for chunk in [args.chunk] + ([n] if default < n <= args.in_memory_up_to else []):
                cmd = [sys.executable, __file__, "--child", str(n), "--seeds", str(args.seeds),
                       "--neurons", str(neurons)] + ([] if chunk is None else ["--chunk", str(chunk)]) + \
                    ([] if args.seeds_at_once is None else ["--seeds-at-once", str(args.seeds_at_once)])
                run = subprocess.run(cmd, capture_output=True, text=True)
                if run.returncode == 0:
                    rows.append(json.loads(run.stdout.strip().splitlines()[-1]))
                else:      # e.g. out of device memory: the row says so
                    last = (run.stderr.strip().splitlines() or ["?"])[-1][:160]
                    rows.append({"samples": n, "neurons": neurons, "at_once": args.seeds_at_once or args.seeds,
                                 "chunk": chunk or default, "failed": last})
                print(rows[-1], file=sys.stderr)
    device = f"{platform.machine()}, {os.cpu_count()} cores"
    lines = [f"Nested selection (3 outer folds, default candidates), {args.seeds} reservoirs, synthetic "
             f"exp-3-shaped data, {device}, one process per row", "",
             "| neurons | samples | seeds at once | chunk | passes | seconds | peak RSS MiB | peak device MiB "
             "| reservoir-samples/s |", "|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        if "failed" in r:
            lines.append(f"| {r['neurons']} | {r['samples']:,} | {r['at_once']} | {r['chunk']:,} | failed: "
                         f"{r['failed']} | | | | |")
            continue
        lines.append(f"| {r['neurons']} | {r['samples']:,} | {r['at_once']} | {r['chunk']:,} | {r['passes']} | "
                     f"{r['seconds']:.1f} | "
                     f"{r['peak_mib']:,.0f} | {r['device_peak_mib']:,.0f} | {r['rate']:,.0f} |")
    table = "\n".join(lines)
    print(table)
    if args.out:
        with open(args.out, "w") as f:
            f.write(table + "\n")


if __name__ == "__main__":
    main()
