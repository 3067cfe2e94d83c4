"""Sweep throughput (issue 22): configurations x seeds cross-validated per second, rcnav against
reservoirpy 0.4.2 on the same grid, data and folds, in one run on this machine.

Grid: spectral radius x input scaling x leak rate (each configuration needs its own harvest),
400 neurons, the paper's 3 contiguous folds, exp. 3's trajectory 0 at the paper's length (1,800
samples, 35 inputs, 64 locations; generated under ~/.cache/rcnav-bench on first use).

- reservoirpy, as its documentation's hyperparameter tutorial writes the objective (one
  ``Reservoir(units, sr=, lr=, input_scaling=, seed=) >> Ridge(ridge=)`` model per
  configuration and seed, ``model.fit(train).run(test)`` per fold; the training folds as a
  list of sequences), sequentially, as ``reservoirpy.hyper.research`` runs its trials.
- rcnav, the whole grid x seeds in one call: ``cross_validate`` (the paper's readout, k-fold
  fits from one harvest) and ``nested_cross_validate`` (what ``rcnav sweep`` runs: the readout
  chosen on inner folds as well).

The error column is for orientation only: the readouts differ (reservoirpy: ridge 1e-6 on +-1
targets, its own input bias; rcnav: fisher targets, and the nested selection's choice).

    python bench/sweep_throughput.py [--seeds 30] [--reservoirpy-seeds 2] [--out FILE]
"""

from __future__ import annotations

import argparse
import itertools
import os
import platform
import time
from pathlib import Path

if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                               f" --xla_force_host_platform_device_count={os.cpu_count() or 1}").strip()

import jax  # noqa: E402
import numpy as np  # noqa: E402

from rcnav import reservoir as R  # noqa: E402
from rcnav.reservoir.nested import Readout, nested_cross_validate  # noqa: E402
from rcnav.sim.config import RolloutConfig  # noqa: E402
from rcnav.sim.dataset import open_dataset  # noqa: E402
from results_table import emit  # noqa: E402

CACHE = Path(os.environ.get("RCNAV_BENCH_CACHE", Path.home() / ".cache" / "rcnav-bench"))
RADII, SCALINGS, LEAKS = (0.5, 0.8, 0.95, 1.2), (0.5, 1.0), (0.5, 1.0)


def exp3_store() -> Path:
    path = CACHE / "maze64_seed0_180k.zarr"
    if not path.exists() or not open_dataset(path, allow_partial=True).complete:
        from rcnav.sim.generate import generate
        CACHE.mkdir(parents=True, exist_ok=True)
        generate(RolloutConfig(world="maze64", steps=180_000, full_rate=False), path, overwrite=True)
    return path


def reservoirpy_grid(inputs, classes, n_classes, folds, seeds, points) -> tuple[float, float]:
    """(seconds, mean test error) of the documented objective over every point and seed."""
    from reservoirpy.nodes import Reservoir, Ridge

    u = inputs.astype(np.float64)
    y = np.where(classes[:, None] == np.arange(n_classes)[None], 1.0, -1.0)
    bounds = R.fold_bounds(len(classes), folds)
    wrong, start = [], time.perf_counter()
    for (sr, scaling, leak), s in itertools.product(points, range(seeds)):
        for a, b in zip(bounds[:-1], bounds[1:]):
            parts = [(0, a), (b, len(classes))]
            xs = [u[lo:hi] for lo, hi in parts if hi > lo]
            ys = [y[lo:hi] for lo, hi in parts if hi > lo]
            model = Reservoir(400, sr=sr, lr=leak, input_scaling=0.15 * scaling, input_connectivity=0.3,
                              rc_connectivity=1.0, seed=s) >> Ridge(ridge=1e-6)
            out = model.fit(xs, ys).run(u[a:b])
            wrong.append(np.argmax(out, axis=1) != classes[a:b])
    return time.perf_counter() - start, float(np.mean(np.concatenate(wrong)))


def rcnav_grid(inputs, classes, n_classes, folds, seeds, points, nested: bool) -> tuple[float, float]:
    grid = R.Hyperparameters(*(np.asarray(v, np.float32) for v in zip(*points)))._replace(
        bias_input=np.zeros(len(points), np.float32), ridge=np.full(len(points), 1e-6, np.float32))
    task = R.Task(n_classes, False)
    res = R.make_reservoirs(jax.random.PRNGKey(0), seeds, inputs.shape[1])
    start = time.perf_counter()
    if nested:
        confusion = nested_cross_validate(res, grid, inputs, classes, task, folds, Readout()).confusion
    else:
        confusion, _ = R.cross_validate(res, grid, inputs, classes, task, folds)
    seconds = time.perf_counter() - start
    return seconds, float(np.nanmean(R.rates(confusion.sum(axis=2), False)["error"][..., 1]))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--data", help="a store (default: exp. 3's trajectory 0)")
    parser.add_argument("--seeds", type=int, default=30, help="rcnav reservoirs per configuration")
    parser.add_argument("--reservoirpy-seeds", type=int, default=2,
                        help="reservoirpy's per configuration (its loop is linear in them)")
    parser.add_argument("--skip-reservoirpy", action="store_true")
    parser.add_argument("--out")
    args = parser.parse_args()
    data = open_dataset(args.data or exp3_store())
    inputs, classes = np.asarray(data["inputs"], np.float32), np.asarray(data["location"]).astype(np.int64)
    n_classes = int(data.attrs["n_locations"])
    points = list(itertools.product(RADII, SCALINGS, LEAKS))
    rows = []
    for name, nested in (("rcnav cross_validate, the paper's readout (grid in one call)", False),
                         ("rcnav nested_cross_validate, what `rcnav sweep` runs (grid in one call)", True)):
        first, _ = rcnav_grid(inputs, classes, n_classes, 3, args.seeds, points, nested)      # compiles
        again, err = rcnav_grid(inputs, classes, n_classes, 3, args.seeds, points, nested)
        rows.append((name, args.seeds, first, again, err))
    if not args.skip_reservoirpy:
        seconds, err = reservoirpy_grid(inputs, classes, n_classes, 3, args.reservoirpy_seeds, points)
        rows.append((f"reservoirpy {__import__('reservoirpy').__version__}, its documented objective, "
                     "sequential", args.reservoirpy_seeds, seconds, seconds, err))
    base = rows[-1][1] * len(points) / rows[-1][3] if not args.skip_reservoirpy else None
    device = jax.devices()[0].device_kind
    lines = [f"Sweep throughput: {len(points)} configurations (spectral radius {RADII} x input scaling {SCALINGS} "
             f"x leak {LEAKS}), 400 neurons, 3 folds, {len(classes):,} samples x {inputs.shape[1]} inputs, "
             f"{n_classes} classes; {device}, {os.cpu_count()} CPU cores ({platform.machine()}), jax "
             f"{jax.__version__}. Seconds with compilation (first call) and without (second call).", "",
             "| implementation | seeds | s, first call | s, again | configurations x seeds / s | x reservoirpy "
             "| mean test error |", "|---|---:|---:|---:|---:|---:|---:|"]
    for name, seeds, first, again, err in rows:
        rate = seeds * len(points) / again
        ratio = "" if base is None else f"{rate / base:.1f}"
        lines.append(f"| {name} | {seeds} | {first:.2f} | {again:.2f} | {rate:.2f} | {ratio} | {100 * err:.1f} % |")
    emit(lines, args.out)


if __name__ == "__main__":
    main()
