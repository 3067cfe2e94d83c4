"""``--quick`` against the full reproduction on the same datasets: is the quick scale a faithful
small version of the full one?

Runs ``rcnav reproduce`` at the paper's scale (30 reservoirs) and at ``QUICK_SCALE`` into the
same folder, so that the quick run reuses the full run's datasets where their lengths agree,
and prints one table: per experiment the test error of both readouts at both scales and the
difference, and each run's wall time (training and test; generation is timed once, by the
first run). The quick scale is chosen to land within 2 points of the full one everywhere.
Each run's report goes to ``OUT_DIR/full`` and ``OUT_DIR/quick``.

    python bench/quick_vs_full.py --out-dir /tmp/qvf [--trajectories 1] [--out bench/results/quick-vs-full.md]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out-dir", required=True, help="where both runs keep their datasets")
    parser.add_argument("--trajectories", type=int, default=1)
    parser.add_argument("--out")
    args = parser.parse_args()
    from results_table import emit    # bench/ is first on sys.path when run as a script

    os.environ.setdefault("XLA_FLAGS", f"--xla_force_host_platform_device_count={os.cpu_count() or 1}")
    from rcnav.analysis.experiments import PAPER_SCALE, QUICK_SCALE
    from rcnav.analysis.reproduce import run_reproduction, write_reproduction

    runs, walls = {}, {}
    for name, scale in (("full", PAPER_SCALE), ("quick", QUICK_SCALE)):
        start = time.perf_counter()
        runs[name] = run_reproduction(args.out_dir, scale, args.trajectories, progress=False)
        walls[name] = time.perf_counter() - start
        write_reproduction(Path(args.out_dir) / name, runs[name], progress=False)   # report.md of each
    full, quick = ({r["experiment"]: r for r in runs[n].table1()} for n in ("full", "quick"))
    lines = [f"quick ({QUICK_SCALE.seeds} reservoirs of {QUICK_SCALE.neurons}, steps x {QUICK_SCALE.steps_factor:g}) "
             f"against full ({PAPER_SCALE.seeds} of {PAPER_SCALE.neurons}), {args.trajectories} trajectory seed(s), "
             f"{os.cpu_count()} CPU cores ({platform.machine()}); test error, mean over reservoirs and trajectories",
             "", "| exp. | paper | selected: full | quick | quick - full | paper's readout: full | quick | quick - full |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    worst = 0.0
    for e, f in full.items():
        q = quick[e]
        cells = [f"{100 * f['paper_figure_test_error']:.1f} %"]
        for readout in ("selected", "paper"):
            a, b = f[f"{readout}_test_error_mean"], q[f"{readout}_test_error_mean"]
            worst = max(worst, abs(b - a)) if readout == "selected" else worst
            cells += [f"{100 * a:.1f} %", f"{100 * b:.1f} %", f"{100 * (b - a):+.1f}"]
        lines.append(f"| {e} | " + " | ".join(cells) + " |")
    lines += ["", f"largest |quick - full| of the selected readout: {100 * worst:.1f} points (target <= 2)",
              f"wall: full {walls['full']:.0f} s (generation included), quick {walls['quick']:.0f} s "
              "(on the full run's datasets where the lengths agree)"]
    emit(lines, args.out)


if __name__ == "__main__":
    main()
