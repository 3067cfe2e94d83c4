"""Determinism on the machine at hand: the same ``rcnav generate`` command run twice gives
byte-identical stores (every file of every store hashed with SHA-256).

On a GPU this is the check behind ``sim/determinism.py`` (XLA's deterministic GPU ops):
the test suite runs the same audit on the CPU only. Each run is its own process, as a
user's would be. Prints one table: per run, its wall time, the stores, files and bytes
written and the digest over all files; then whether the runs are identical.

    python bench/same_bytes.py [--world maze64_moving] [--batch 1024] [--steps 2000]
                               [--chunk-steps 1000] [--backend mjx] [--out FILE]
"""

from __future__ import annotations

import argparse
import hashlib
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from results_table import emit  # noqa: E402  (bench/ is on sys.path when run as a script)


def tree_digest(root: Path) -> tuple[str, int, int]:
    """(SHA-256 over every file's relative path and bytes, files, bytes) of a folder."""
    h, files, size = hashlib.sha256(), 0, 0
    for f in sorted(root.rglob("*")):
        if f.is_file():
            data = f.read_bytes()
            h.update(str(f.relative_to(root)).encode() + b"\0" + hashlib.sha256(data).digest())
            files, size = files + 1, size + len(data)
    return h.hexdigest(), files, size


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--world", default="maze64_moving")
    parser.add_argument("--batch", type=int, default=1024)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--chunk-steps", type=int, default=1000)
    parser.add_argument("--backend", default="mjx")
    parser.add_argument("--runs", type=int, default=2)
    parser.add_argument("--out")
    args = parser.parse_args()
    command = [sys.executable, "-m", "rcnav.analysis.cli", "generate", "--world", args.world,
               "--batch", str(args.batch), "--steps", str(args.steps), "--chunk-steps",
               str(args.chunk_steps), "--backend", args.backend, "--quiet"]
    lines = [f"Same command, same bytes: {args.world}, batch {args.batch}, {args.steps} steps in chunks of "
             f"{args.chunk_steps}, backend {args.backend}, DEVICE", "",
             "| run | wall s | stores | files | bytes | digest (SHA-256 over all files) |",
             "|---:|---:|---:|---:|---:|---|"]
    root = Path(tempfile.mkdtemp())
    digests = []
    try:
        for run in range(args.runs):
            out = root / f"run{run}"
            start = time.perf_counter()
            subprocess.run(command + ["--out", str(out)], check=True)
            wall = time.perf_counter() - start
            digest, files, size = tree_digest(out)
            digests.append(digest)
            stores = len(list(out.glob("*.zarr")))
            lines.append(f"| {run + 1} | {wall:.0f} | {stores:,} | {files:,} | {size:,} | `{digest[:16]}` |")
            print(lines[-1], flush=True)
            shutil.rmtree(out)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    import jax      # after the runs: this process must not hold the GPU while they run
    lines[0] = lines[0].replace("DEVICE", jax.devices()[0].device_kind)
    lines += ["", f"identical: {'yes' if len(set(digests)) == 1 else 'NO'}"]
    emit(lines, args.out)


if __name__ == "__main__":
    main()
