"""Env-steps per second: C MuJoCo on all cores against MJX at batch sizes 1 to 65536.

Everything a dataset needs is computed: controller, distances, colours, contacts,
labels, dynamic obstacles, and the on-device resampling. The streaming rows run
``generate_batch`` (one Zarr store per element, written by worker processes while the
device computes the next chunk) against the raw rollout rate of the same batch and
chunk length; their rate is the steady state, from the hand-over of the third chunk to
that of the last (the first chunks carry the compilation and the stores' creation: chunk
1 is computed while the workers still create the stores, so it and chunk 2 reach the
writers early and would count the device's idle wait as streaming), and the time the
last chunk's writes take after it is given separately. The MJX rows time the second and
third chunk of rollouts that all start at the paper's start pose: at large batches a
transient, faster than the rate later in a rollout, when the trajectories have spread and
some robot touches something at nearly every step (``bench/chunk_drift.py`` measures the
rate along a rollout). Prints one table, measured in one run:

    python bench/rollout.py [--worlds maze64 maze64_moving] [--batches 1 256 4096 16384 65536]
                            [--steps 500] [--movers geoms mocap] [--solve compact whole]
                            [--stream-batch 4096] [--stream-chunk 10000] [--no-stream-raw]
                            [--stream-chunks 5] [--out bench/results/rollout-<card>.md]
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import tempfile
import time

import jax

from rcnav import mjcf
from rcnav.sim.backend_c import rollout_c
from rcnav.sim.backend_mjx import MjxRollout
from rcnav.sim.config import RolloutConfig
from rcnav.sim.determinism import deterministic_gpu
from rcnav.sim.generate import generate_batch
from rcnav.sim.processes import cpu_process_pool
from rcnav.sim.world import make_world
from results_table import emit  # noqa: E402  (bench/ is on sys.path when run as a script)


_WORLDS: dict = {}
# the constraint solves a run can time (MjxRollout's compact_solve: True / False)
SOLVES = ("compact", "whole")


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


def time_chunks(runner: MjxRollout, steps: int) -> tuple[float, float, object]:
    """(best seconds of two chunks of ``steps``, seconds of the first chunk, which compiles,
    and the carry after that first chunk) of a built ``MjxRollout``."""
    def run(carry):
        carry, out = runner.run_chunk(carry, 0, steps, full_rate=False)
        jax.block_until_ready(out)
        return carry

    start = time.perf_counter()
    carry = first = run(runner.initial_carry())
    compile_s = time.perf_counter() - start
    print(f"  batch {runner.batch:,}, {steps:,} steps: first chunk (compiles) {compile_s:.1f} s", flush=True)
    best = float("inf")
    for _ in range(2):
        start = time.perf_counter()
        carry = run(carry)
        best = min(best, time.perf_counter() - start)
        print(f"  chunk {time.perf_counter() - start:.1f} s", flush=True)
    return best, compile_s, first


def mjx_rate(world, steps: int, batch: int, movers: str = "geoms", solve: str = "compact") -> tuple[float, float]:
    """(env-steps/s, compile s) of MJX on ``world`` at ``batch``, chunks of ``steps``,
    targets and obstacles modelled as ``movers`` (``backend_mjx.mjx_model``), the constraint
    solve ``compact`` (only the robots that need it, ``sim/solve_mjx.py``) or ``whole``
    (``mjx.step``'s, over the whole batch)."""
    config = RolloutConfig(world=world.spec.name, steps=steps, chunk_steps=steps, full_rate=False)
    best, compile_s, _ = time_chunks(MjxRollout(world, config, batch, movers, compact_solve=solve == "compact"),
                                     steps)
    return batch * steps / best, compile_s


def stream_rate(world_name: str, batch: int, chunk: int, chunks: int, root: str) -> tuple[float, float]:
    """(env-steps/s, tail s) of ``generate_batch`` to disk: the rate at which chunks from the
    third on are handed to the writers (the pipeline's steady state: each hand-over waits
    for the device's chunk and for the writers' previous one), and the seconds from the last
    hand-over to the end (that chunk's writes and the stores' finishing, once per run)."""
    config = RolloutConfig(world=world_name, steps=chunk * chunks, chunk_steps=chunk, full_rate=False)
    out = tempfile.mkdtemp(dir=root)
    marks: list[float] = []
    begin = time.perf_counter()

    def handed_over(index):
        marks.append(time.perf_counter())
        print(f"  chunk {index} handed over {marks[-1] - begin:.1f} s into the run", flush=True)

    try:
        generate_batch(config, out, batch, backend="mjx", progress=False, on_chunk=handed_over)
        end = time.perf_counter()
    finally:
        shutil.rmtree(out, ignore_errors=True)
    return batch * chunk * (chunks - 3) / (marks[-1] - marks[2]), end - marks[-1]


def parse_with_kernels(parser: argparse.ArgumentParser) -> argparse.Namespace:
    """Adds ``--nondeterministic``, parses, and turns on XLA's deterministic GPU kernels
    unless it was given (the MJX benchmarks run as ``rcnav generate`` does)."""
    parser.add_argument("--nondeterministic", action="store_true",
                        help="without XLA's deterministic GPU kernels (rcnav generate uses them)")
    args = parser.parse_args()
    if not args.nondeterministic:
        deterministic_gpu()
    return args


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--worlds", nargs="*", default=["maze64", "maze64_moving"])
    parser.add_argument("--batches", nargs="*", type=int, default=[1, 256, 4096, 16384, 65536])
    parser.add_argument("--steps", type=int, default=500, help="steps per MJX measurement")
    parser.add_argument("--movers", nargs="*", default=["geoms"], choices=mjcf.MOVERS,
                        help="targets and obstacles as world geoms (rcnav's MJX backend) and/or "
                             "as MJX's mocap bodies: one row each")
    parser.add_argument("--solve", nargs="*", default=["compact"], choices=SOLVES,
                        help="the constraint solve only for the robots that need it (rcnav's step) and/or "
                             "mjx.step's over the whole batch (the same bits on the CPU): one row each")
    parser.add_argument("--cpu-steps", type=int, default=5000, help="steps per C rollout (x1000)")
    parser.add_argument("--stream-batch", type=int, nargs="*", default=[4096],
                        help="batch sizes of the streaming rows (none: skip them)")
    parser.add_argument("--stream-chunk", type=int, default=10_000, help="steps per streamed chunk")
    parser.add_argument("--stream-chunks", type=int, default=5, help="chunks per streamed run (>= 4)")
    parser.add_argument("--stream-dir", default=tempfile.gettempdir(), help="where streamed stores go")
    parser.add_argument("--no-stream-raw", action="store_true",
                        help="skip the streaming rows' raw rate (when a longer measurement than one call "
                             "allows is split: measure it with --steps CHUNK --batches BATCH on the same "
                             "machine, and compare the two tables)")
    parser.add_argument("--out")
    args = parse_with_kernels(parser)
    if args.stream_batch and args.stream_chunks < 4:
        parser.error(f"--stream-chunks = {args.stream_chunks}: needs at least 4 (the steady state "
                     "is timed from the third chunk's hand-over)")
    cores = os.cpu_count() or 1
    device = jax.devices()[0].device_kind
    rows = []
    for name in args.worlds:
        world = make_world(name)
        c = c_rate(name, args.cpu_steps, cores)
        rows.append((name, f"C MuJoCo, {cores} processes", cores, c, None, 1.0))
        print(rows[-1], flush=True)
        for batch in args.batches:
            for movers in args.movers:
                for solve in args.solve:
                    rate, compile_s = mjx_rate(world, args.steps, batch, movers, solve)
                    rows.append((name, f"MJX ({device}), movers as {movers}, {solve} solve", batch, rate,
                                 compile_s, rate / c))
                    print(rows[-1], flush=True)
        for batch in args.stream_batch:
            raw = None
            if not args.no_stream_raw:
                raw, compile_s = mjx_rate(world, args.stream_chunk, batch)
                rows.append((name, f"MJX, chunks of {args.stream_chunk:,}, raw", batch, raw, compile_s, raw / c))
                print(rows[-1], flush=True)
            rate, tail = stream_rate(name, batch, args.stream_chunk, args.stream_chunks, args.stream_dir)
            share = "" if raw is None else f"{rate / raw:.0%} of raw; "
            rows.append((name, f"MJX, chunks of {args.stream_chunk:,}, streamed to stores "
                               f"({share}then {tail:.0f} s to write the last chunk "
                               "and finish)", batch, rate, None, rate / c))
            print(rows[-1], flush=True)
    lines = [f"env-steps/s, {device}, {cores} CPU cores ({platform.processor() or platform.machine()}), "
             f"jax {jax.__version__}; MJX chunks of {args.steps} steps, C rollouts of {args.cpu_steps}; "
             f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}", "",
             "| world | backend | batch | env-steps/s | compile s | x C (all cores) |",
             "|---|---|---:|---:|---:|---:|"]
    for name, backend, batch, rate, compile_s, ratio in rows:
        comp = "" if compile_s is None else f"{compile_s:.0f}"
        lines.append(f"| {name} | {backend} | {batch:,} | {rate:,.0f} | {comp} | {ratio:.2f} |")
    emit(lines, args.out)


if __name__ == "__main__":
    main()
