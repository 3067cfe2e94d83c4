"""Frames per second of `rcnav render`, end to end (replay, render, overlays, H.264 encoding).

One table, measured in one run on this machine: one single-view 640x480 video, one side by
side (1280x480), and a batch of 8 single-view videos rendered in parallel processes (one
per core). Stores: maze64 rollouts with full-rate data, generated on first use.

    python bench/render.py [--steps 3000] [--stride 5] [--out bench/results/render-cpu2.md]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

from rcnav.analysis.offscreen import select_gl

select_gl()     # before MuJoCo is imported

from rcnav.analysis.render import RenderConfig, render, render_many  # noqa: E402
from rcnav.sim.config import RolloutConfig  # noqa: E402
from rcnav.sim.generate import generate  # noqa: E402
from results_table import emit  # noqa: E402  (bench/ is on sys.path when run as a script)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--stride", type=int, default=5)
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--out")
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="rcnav-render-"))
    stores = [generate(RolloutConfig(world="maze64", steps=args.steps, seed=s, chunk_steps=1000),
                       tmp / f"maze64_seed{s}.zarr", progress=False) for s in range(args.batch)]
    frames = args.steps // args.stride
    rows = []
    for name, view in (("single view 640x480", "top"), ("side by side 1280x480", "both")):
        config = RenderConfig(view=view, stride=args.stride)
        render(stores[0], tmp / "warm.mp4", RenderConfig(view=view, stride=args.stride, stop=50), progress=False)
        t0 = time.perf_counter()
        render(stores[0], tmp / f"{view}.mp4", config, progress=False)
        rows.append((name, 1, frames, frames / (time.perf_counter() - t0)))
        print(rows[-1], flush=True)
    t0 = time.perf_counter()
    render_many(stores, tmp / "batch", RenderConfig(view="top", stride=args.stride), progress=False)
    rows.append((f"batch of {args.batch}, single view 640x480, {os.cpu_count()} processes", args.batch,
                 frames * args.batch, frames * args.batch / (time.perf_counter() - t0)))
    lines = [f"rcnav render, end to end (replay, OSMesa render, OpenCV overlays, H.264 via imageio-ffmpeg); "
             f"{os.cpu_count()} CPU cores ({platform.processor() or platform.machine()}), MUJOCO_GL="
             f"{os.environ.get('MUJOCO_GL')}", "",
             "| video | stores | frames | frames/s |", "|---|---:|---:|---:|"]
    lines += [f"| {n} | {b} | {f:,} | {r:.0f} |" for n, b, f, r in rows]
    emit(lines, args.out)


if __name__ == "__main__":
    main()
