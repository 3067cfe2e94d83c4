"""A long MJX generation streamed to disk, with its memory sampled while it runs.

Runs ``rcnav generate --backend mjx`` as a child process (the command a user runs) and
samples, every ``--every`` seconds, the resident memory of its whole process tree
(the generator and its store-writer processes, from /proc) and the GPU memory in use
(nvidia-smi, when there is one). JAX's GPU memory is not preallocated
(``XLA_PYTHON_CLIENT_PREALLOCATE=false``), so the GPU figure is what the run really
holds. Prints one table: a row per sample (elapsed time, env-steps committed, host and
GPU memory), then the run's totals: env-steps, wall time, rate, peak memory while
compiling and in the first and second half of the streaming (flat: bounded by the
chunk, not by the steps), and the disk its stores took.

    python bench/long_run.py [--world maze64] [--batch 4096] [--steps 250000]
                             [--chunk-steps 25000] [--out-dir DIR] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from results_table import emit  # noqa: E402  (bench/ is on sys.path when run as a script)


def tree_rss_mb(root: int) -> float:
    """Resident memory of ``root`` and all its descendants, in MB."""
    children: dict[int, list[int]] = {}
    rss: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        pid, ppid = int(entry), int(fields[1])
        children.setdefault(ppid, []).append(pid)
        rss[pid] = int(fields[21]) * os.sysconf("SC_PAGE_SIZE")
    total, stack = 0, [root]
    while stack:
        pid = stack.pop()
        total += rss.get(pid, 0)
        stack.extend(children.get(pid, []))
    return total / 1e6


def gpu_used_mb() -> float | None:
    if shutil.which("nvidia-smi") is None:
        return None
    out = subprocess.run(["nvidia-smi", "--query-gpu=memory.used", "--format=csv,noheader,nounits"],
                         capture_output=True, text=True)
    return float(out.stdout.split()[0]) if out.returncode == 0 else None


def committed_steps(out_dir: Path) -> int:
    """Steps committed by the first store (all stores of a batch commit the same chunk)."""
    stores = sorted(out_dir.glob("*.zarr"))
    if not stores:
        return 0
    try:
        return int(json.loads((stores[0] / "rcnav_commit.json").read_text())["committed_steps"])
    except (OSError, ValueError, KeyError):
        return 0


def disk(out_dir: Path) -> tuple[int, int]:
    """(bytes, files) under ``out_dir``."""
    size = files = 0
    for dirpath, _, names in os.walk(out_dir):
        for name in names:
            size += os.path.getsize(os.path.join(dirpath, name))
            files += 1
    return size, files


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--world", default="maze64")
    parser.add_argument("--batch", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=250_000)
    parser.add_argument("--chunk-steps", type=int, default=25_000)
    parser.add_argument("--out-dir", default="/tmp/rcnav-long-run")
    parser.add_argument("--every", type=float, default=5.0, help="seconds between samples")
    parser.add_argument("--out", help="also write the table here")
    args = parser.parse_args()
    out_dir = Path(args.out_dir)
    shutil.rmtree(out_dir, ignore_errors=True)
    command = [sys.executable, "-m", "rcnav.analysis.cli", "generate", "--backend", "mjx", "--world", args.world,
               "--batch", str(args.batch), "--steps", str(args.steps), "--chunk-steps", str(args.chunk_steps),
               "--out", str(out_dir), "--quiet"]
    env = dict(os.environ, XLA_PYTHON_CLIENT_PREALLOCATE="false")
    start = time.perf_counter()
    child = subprocess.Popen(command, env=env)
    samples = []
    while child.poll() is None:
        time.sleep(args.every)
        sample = (time.perf_counter() - start, committed_steps(out_dir) * args.batch,
                  tree_rss_mb(child.pid), gpu_used_mb())
        if child.poll() is None:            # a sample of a running generation
            samples.append(sample)
            print(sample, flush=True)
    wall = time.perf_counter() - start
    if child.returncode:
        raise SystemExit(f"rcnav generate failed with exit code {child.returncode}")
    size, files = disk(out_dir)
    total = args.batch * args.steps
    lines = [f"`{' '.join(['rcnav'] + command[3:])}`", "",
             "| elapsed s | env-steps committed | host RSS MB (all processes) | GPU MB used |",
             "|---:|---:|---:|---:|"]
    for t, steps, rss, gpu in samples:
        lines.append(f"| {t:.0f} | {steps:,} | {rss:,.0f} | {'' if gpu is None else f'{gpu:,.0f}'} |")

    def streaming_rate(part):
        moved = [s for s in part if s[1] > part[0][1]] if part else []
        if not moved:
            return "n/a"
        return f"{(moved[-1][1] - part[0][1]) / (moved[-1][0] - part[0][0]):,.0f}"

    def peak(part, column):
        values = [s[column] for s in part if s[column] is not None]
        return f"{max(values):,.0f}" if values else "n/a"

    # compiling (before the first commit) grows memory once; streaming must keep it flat
    compiling = [s for s in samples if s[1] == 0]
    streaming = [s for s in samples if s[1] > 0]
    half = len(streaming) // 2
    first, second = streaming[:half], streaming[half:]
    lines += ["", "| figure | value |", "|---|---:|",
              f"| env-steps | {total:,} |", f"| wall s (with compilation) | {wall:,.0f} |",
              f"| env-steps/s over the run | {total / wall:,.0f} |",
              f"| env-steps/s streaming (first to last commit sampled) | {streaming_rate(streaming)} |",
              f"| peak host RSS MB: compiling / streaming, first half / second half | "
              f"{peak(compiling, 2)} / {peak(first, 2)} / {peak(second, 2)} |",
              f"| peak GPU MB: compiling / streaming, first half / second half | "
              f"{peak(compiling, 3)} / {peak(first, 3)} / {peak(second, 3)} |",
              f"| disk: bytes / files / stores | {size:,} / {files:,} / {args.batch:,} |",
              f"| disk bytes per env-step | {size / total:.3f} |"]
    emit(lines, args.out)


if __name__ == "__main__":
    main()
