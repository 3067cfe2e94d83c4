"""What the disk under the stores does per second: file creations, renames and fsyncs from
one process and from 15 (rcnav generate's writer processes on a 16-core host), and
sequential bandwidth. The store writers' costs (bench/writers.py) follow from these: every
store-chunk creates about a dozen files, and before the group commit (sim/store.py) it
fsynced two of them. Prints one table, measured in one run:

    python bench/disk_ops.py [DIR=the temporary folder]
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import time
from multiprocessing import get_context

MODES = ("plain", "mkdir+file", "rename", "fsync", "fsync+rename")


def work(args) -> float:
    """Seconds for one process to write ``n`` 12 kB files (about a store-chunk's file) in ``mode``."""
    root, i, n, mode = args
    d = os.path.join(root, f"p{i}")
    os.makedirs(d)
    data = os.urandom(12000)
    t = time.perf_counter()
    for k in range(n):
        if mode == "mkdir+file":
            sub = os.path.join(d, f"s{k}")
            os.mkdir(sub)
            path = os.path.join(sub, "c.0")
        else:
            path = os.path.join(d, f"f{k}")
        tmp = path + ".tmp" if mode.endswith("rename") else path
        with open(tmp, "wb") as f:
            f.write(data)
            if mode.startswith("fsync"):
                f.flush()
                os.fsync(f.fileno())
        if tmp != path:
            os.replace(tmp, path)
    return time.perf_counter() - t


def main() -> None:
    base = sys.argv[1] if len(sys.argv) > 1 else tempfile.gettempdir()
    print(f"Disk operations under {base} ({os.cpu_count()} cores)\n")
    print("| processes | mode | files | s | files/s |\n|---:|---|---:|---:|---:|")
    context = get_context("spawn")
    for procs in (1, 15):
        with context.Pool(procs) as pool:
            for mode in MODES:
                root = tempfile.mkdtemp(dir=base)
                n = 2000 if procs == 1 else 1000
                t = time.perf_counter()
                pool.map(work, [(root, i, n, mode) for i in range(procs)])
                t = time.perf_counter() - t
                print(f"| {procs} | {mode} | {procs * n} | {t:.2f} | {procs * n / t:,.0f} |", flush=True)
                shutil.rmtree(root)
    root = tempfile.mkdtemp(dir=base)
    block = os.urandom(64 << 20)
    t = time.perf_counter()
    with open(os.path.join(root, "big"), "wb") as f:
        for _ in range(64):
            f.write(block)
        written = time.perf_counter()
        f.flush()
        os.fsync(f.fileno())
    synced = time.perf_counter()
    shutil.rmtree(root)
    print(f"\nbandwidth: 4 GiB written in {written - t:.1f} s, fsync {synced - written:.1f} s: "
          f"{4096 / (synced - t):.0f} MiB/s to disk")
    t = time.perf_counter()
    os.sync()
    print(f"os.sync with nothing dirty: {1e3 * (time.perf_counter() - t):.1f} ms")


if __name__ == "__main__":
    main()
