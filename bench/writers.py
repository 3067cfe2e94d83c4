"""How fast the store writers absorb an MJX batch's chunks, against the chunk length.

``rcnav generate --backend mjx`` hands each chunk of a batch to writer processes
(``sim.batch_store.BatchStoreWriter``), one ``StoreWriter`` per batch element; streaming
keeps up with the device only while the writers absorb env-steps at least as fast as the
device makes them. Most of a store's cost per chunk is fixed (one zarr write per array,
the carry file, the commit marker, their fsyncs), not per row, so the chunk length sets
the writers' rate. This benchmark needs no device: it writes one real chunk of a
``rcnav generate`` rollout (the C backend, identical readings) into ``--stores`` stores per
chunk length, through the same ``BatchStoreWriter`` and worker processes, and times each
chunk from its hand-over to its last commit (the creation of the stores and their
finishing are timed apart). Prints one table, measured in one run.

    python bench/writers.py [--world maze64_moving] [--stores 256]
                            [--chunk-steps 2500 10000 12500 25000 50000] [--chunks 3]
                            [--workers N] [--raw-rate 16.2e6] [--out FILE]
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import zarr
from results_table import emit  # noqa: E402  (bench/ is on sys.path when run as a script)

from rcnav.sim.backend_c import rollout_c_batch
from rcnav.sim.batch_store import BatchStoreWriter
from rcnav.sim.config import RolloutConfig
from rcnav.sim.generate import _writer_kwargs, spec_json, store_name
from rcnav.sim.world import make_world

# maze64_moving at batch 65,536 on one H100, movers as geoms (bench/results/rollout-h100-levers.md)
H100_RAW = 16.2e6


def one_rollout_chunk(world_name: str, steps: int) -> tuple[dict, dict]:
    """The resampled arrays (rows first) and the carry of one C rollout of ``steps`` steps."""
    world = make_world(world_name)
    config = RolloutConfig(world=world_name, steps=steps, chunk_steps=steps, full_rate=False)
    (chunk,) = rollout_c_batch(world, config, 1)
    return {k: v[0] for k, v in chunk.resampled.items()}, chunk.carry[0]


def time_writers(world_name: str, data: dict, carry: dict, stores: int, chunk_steps: int, chunks: int,
                 workers: int, root: Path) -> dict:
    """Seconds to create the stores, per chunk (hand-over to last commit) and to finish them."""
    world = make_world(world_name)
    config = RolloutConfig(world=world_name, steps=chunk_steps * chunks, chunk_steps=chunk_steps,
                           full_rate=False)
    rows = chunk_steps // config.resample_factor
    resampled = {k: np.broadcast_to(v[:rows], (stores,) + v[:rows].shape) for k, v in data.items()}
    spec = spec_json(world)
    requests = [(root / store_name(world_name, s), _writer_kwargs(world, config, "mjx", True, spec))
                for s in range(stores)]
    t0 = time.perf_counter()
    writer = BatchStoreWriter(requests, workers)
    writer.wait()
    out = {"create": time.perf_counter() - t0, "chunks": []}
    for index in range(chunks):
        t0 = time.perf_counter()
        writer.write_chunk(index, resampled, None, [carry] * stores, [[]] * stores)
        writer.wait()
        out["chunks"].append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    writer.finish()
    out["finish"] = time.perf_counter() - t0
    out["bytes"] = sum(f.stat().st_size for f in root.rglob("*") if f.is_file()) / stores
    out["row_bytes"] = sum(v[0, 0].nbytes for v in resampled.values())   # one resampled row of a store
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--world", default="maze64_moving")
    parser.add_argument("--stores", type=int, default=256, help="stores (batch elements) per chunk length")
    parser.add_argument("--chunk-steps", type=int, nargs="*", default=[2_500, 10_000, 12_500, 25_000, 50_000])
    parser.add_argument("--chunks", type=int, default=3, help="chunks per store (the first is not timed)")
    parser.add_argument("--workers", type=int, default=max(1, (os.cpu_count() or 2) - 1),
                        help="writer processes (rcnav generate's default: one per core but one; 0: "
                             "this process, e.g. under cProfile)")
    parser.add_argument("--raw-rate", type=float, default=H100_RAW,
                        help="a device's raw env-steps/s to compare with (default: maze64_moving, "
                             "batch 65,536, one H100)")
    parser.add_argument("--out")
    args = parser.parse_args()
    if args.chunks < 2:
        parser.error(f"--chunks = {args.chunks}: needs at least 2 (the first chunk is not timed)")
    data, carry = one_rollout_chunk(args.world, max(args.chunk_steps))
    rows = []
    for chunk_steps in args.chunk_steps:
        root = Path(tempfile.mkdtemp(prefix="rcnav-writers-"))
        try:
            t = time_writers(args.world, data, carry, args.stores, chunk_steps, args.chunks, args.workers, root)
        finally:
            shutil.rmtree(root, ignore_errors=True)
        steady = float(np.mean(t["chunks"][1:]))
        rate = args.stores * chunk_steps / steady
        procs = max(1, args.workers)          # --workers 0: the stores written in this process
        rows.append((chunk_steps, steady, 1e3 * steady * procs / args.stores, rate,
                     rate / procs, args.raw_rate / (rate / procs),
                     1e3 * t["create"] * procs / args.stores, 1e3 * t["finish"] * procs / args.stores,
                     t["bytes"] / 1e3, t["row_bytes"]))
        print(rows[-1], flush=True)
    lines = [f"Store writers ({args.workers} processes) absorbing {args.stores} {args.world} stores per chunk "
             f"length, resampled data only (factor {RolloutConfig(world=args.world).resample_factor}), "
             f"{args.chunks} chunks a store, the first not timed; "
             f"{os.cpu_count()} CPU cores ({platform.processor() or platform.machine()}), zarr {zarr.__version__}. "
             f"'processes for {args.raw_rate:.3g}': writer processes of this machine's speed that absorb "
             "that raw rate (the default is maze64_moving's at batch 65,536 on one H100).", "",
             "| chunk steps | s per chunk | ms per store-chunk (one process) | env-steps/s absorbed | "
             f"per process | processes for {args.raw_rate:.3g} | create ms/store | finish ms/store | "
             "store kB | bytes per row |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r[0]:,} | {r[1]:.2f} | {r[2]:.1f} | {r[3]:,.0f} | {r[4]:,.0f} | {r[5]:.1f} | "
                     f"{r[6]:.1f} | {r[7]:.1f} | {r[8]:,.0f} | {r[9]} |")
    emit(lines, args.out)


if __name__ == "__main__":
    main()
