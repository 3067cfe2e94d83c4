"""30 seeds x 3 folds at the paper's scale: rcnav's JAX reservoir against reservoirpy 0.4.2.

End to end, both sides: building the reservoirs (spectral radius included), harvesting,
fisher-relabelled least-squares fits on the training folds, winner-take-all on train
and test samples. reservoirpy runs the same computation as a plain loop (its
``mat_gen`` matrices; ``Reservoir.run``; ``Ridge.fit`` per fold), then once more with
rcnav's matrices (untimed) to check that both give the same predictions.

Data: the ``resampled`` inputs and location labels of a store (default: a maze64 rollout
of 360,000 steps = 3,600 samples, 35 inputs, 64 locations, generated with the C backend
on first use and kept under ~/.cache/rcnav-bench).

    python bench/reservoir.py [--data STORE] [--seeds 30] [--folds 3] [--repeats 3] [--out FILE]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

# one XLA CPU device per core, as `rcnav train` sets up (reservoirs are split over devices)
if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                               f" --xla_force_host_platform_device_count={os.cpu_count() or 1}").strip()

import jax  # noqa: E402
import numpy as np  # noqa: E402

from rcnav import reservoir as R  # noqa: E402
from rcnav.sim.config import RolloutConfig  # noqa: E402
from rcnav.sim.dataset import open_dataset  # noqa: E402

CACHE = Path(os.environ.get("RCNAV_BENCH_CACHE", Path.home() / ".cache" / "rcnav-bench"))


def paper_scale_store() -> Path:
    path = CACHE / "maze64_seed0_360k.zarr"
    if not (path / "rcnav_commit.json").exists() or not open_dataset(path, allow_partial=True).complete:
        from rcnav.sim.generate import generate
        CACHE.mkdir(parents=True, exist_ok=True)
        generate(RolloutConfig(world="maze64", steps=360_000, full_rate=False), path, overwrite=True)
    return path


def fisher_targets(classes: np.ndarray, n_outputs: int) -> np.ndarray:
    y = np.where(classes[:, None] == np.arange(n_outputs)[None, :], 1.0, -1.0)
    pos = y > 0
    n_plus, n = pos.sum(0), len(y)
    p = np.where(n_plus > 0, n / np.maximum(n_plus, 1), 1.0)
    q = np.where(n - n_plus > 0, -n / np.maximum(n - n_plus, 1), -1.0)
    return np.where(pos, p, q)


def reservoirpy_loop(inputs, classes, n_classes, folds, seeds, matrices=None):
    """The plain reservoirpy loop; returns (test predictions (S, T), seconds).

    The training errors are computed too (as rcnav does), not returned."""
    from reservoirpy import mat_gen
    from reservoirpy.nodes import Reservoir, Ridge

    bounds = R.fold_bounds(len(classes), folds)
    u = inputs.astype(np.float64)
    predictions = np.zeros((seeds, len(classes)), np.int64)
    train_errors = []
    start = time.perf_counter()
    for s in range(seeds):
        if matrices is None:
            w = mat_gen.normal(400, 400, sr=0.95, connectivity=1.0, seed=s)
            w_in = mat_gen.bernoulli(400, u.shape[1], input_scaling=0.15, connectivity=0.3, seed=s).toarray()
        else:
            w, w_in = matrices[0][s], matrices[1][s]
        states = Reservoir(W=np.asarray(w, np.float64), Win=np.asarray(w_in, np.float64), bias=0.0).run(u)
        for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
            train = np.r_[0:a, b:len(classes)]
            ridge = Ridge(ridge=0.0)
            ridge.fit(states[train], fisher_targets(classes[train], n_classes))
            out = ridge.run(states)
            predictions[s, a:b] = np.argmax(out[a:b], axis=1)
            train_errors.append(np.mean(np.argmax(out[train], axis=1) != classes[train]))
    return predictions, time.perf_counter() - start


def rcnav_run(inputs, classes, n_classes, folds, seeds, key):
    task = R.Task(n_classes, reject=False)
    t0 = time.perf_counter()
    res = R.make_reservoirs(key, seeds, inputs.shape[1])
    jax.block_until_ready(res)
    t1 = time.perf_counter()
    confusion, readouts = R.cross_validate(res, R.Hyperparameters(), inputs, classes, task, folds)
    t2 = time.perf_counter()
    return res, confusion, readouts, t1 - t0, t2 - t1


def long_child(store: str, n: int, seeds: int, chunk: int) -> None:
    """One long training in this (fresh) process; prints seconds and peak resident memory."""
    import json
    import resource

    data = open_dataset(store)
    reps = -(-n // len(data))
    inputs = np.tile(data["inputs"], (reps, 1))[:n]
    classes = np.tile(data["location"].astype(np.int64), reps)[:n]
    n_classes = int(data.attrs["n_locations"])
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    res = R.make_reservoirs(jax.random.PRNGKey(0), seeds, inputs.shape[1])
    start = time.perf_counter()
    confusion, _ = R.cross_validate(res, R.Hyperparameters(), inputs, classes, R.Task(n_classes, False), 3,
                                    chunk=chunk)
    seconds = time.perf_counter() - start
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    error = R.rates(confusion[0].sum(1), detection=False)["error"][:, 1].mean()
    print(json.dumps({"seconds": seconds, "peak_mb": peak / 1024, "data_mb": (inputs.nbytes + classes.nbytes) / 2**20,
                      "before_mb": base / 1024, "test_error": float(error)}))


def long_rows(store: str, sizes: list[int], seeds: int, chunk: int) -> list[str]:
    """Each size in its own process, so that each peak memory is its own."""
    import json
    import subprocess

    rows = ["", f"long data (the store tiled), {seeds} seeds x 3 folds, chunks of {chunk} samples, two passes:", "",
            "| samples | seconds | samples/s | peak RSS MB | of which the data MB |", "|---:|---:|---:|---:|---:|"]
    for n in sizes:
        out = subprocess.run([sys.executable, __file__, "--long-child", store, str(n), str(seeds), str(chunk)],
                             check=True, capture_output=True, text=True).stdout
        r = json.loads(out.strip().splitlines()[-1])
        rows.append(f"| {n:,} | {r['seconds']:.1f} | {n / r['seconds']:,.0f} | {r['peak_mb']:.0f} | {r['data_mb']:.0f} |")
        print(rows[-1], flush=True)
    return rows


def main() -> None:
    if len(sys.argv) == 6 and sys.argv[1] == "--long-child":
        long_child(sys.argv[2], *(int(v) for v in sys.argv[3:]))
        return
    parser = argparse.ArgumentParser()
    parser.add_argument("--data")
    parser.add_argument("--seeds", type=int, default=30)
    parser.add_argument("--folds", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=3, help="rcnav timings: best of")
    parser.add_argument("--skip-reservoirpy", action="store_true")
    parser.add_argument("--long", nargs="*", type=int, default=[],
                        help="also train on the data tiled to these sample counts (e.g. 100000 1000000)")
    parser.add_argument("--long-seeds", type=int, default=30)
    parser.add_argument("--long-chunk", type=int, default=4096)
    parser.add_argument("--out")
    args = parser.parse_args()
    store = str(args.data or paper_scale_store())
    data = open_dataset(store)
    inputs, classes = data["inputs"], data["location"].astype(np.int64)
    n_classes = int(data.attrs.get("n_locations", classes.max() + 1))
    device = jax.devices()[0].device_kind
    key = jax.random.PRNGKey(0)

    rcnav_run(inputs, classes, n_classes, args.folds, args.seeds, key)        # compile
    best_build = best_cv = float("inf")
    for _ in range(args.repeats):
        res, confusion, readouts, build, cv = rcnav_run(inputs, classes, n_classes, args.folds, args.seeds, key)
        best_build, best_cv = min(best_build, build), min(best_cv, cv)
    test_error = R.rates(confusion[0].sum(1), detection=False)["error"][:, 1]
    rows = [("rcnav (JAX, " + device + ")", best_build, best_cv, best_build + best_cv,
             f"{test_error.mean():.4f} +- {test_error.std():.4f}")]
    agreement = ""
    if not args.skip_reservoirpy:
        predictions, total = reservoirpy_loop(inputs, classes, n_classes, args.folds, args.seeds)
        err = (predictions != classes[None]).mean(axis=1)
        rows.append(("reservoirpy 0.4.2 (NumPy, float64)", None, None, total, f"{err.mean():.4f} +- {err.std():.4f}"))
        w = np.asarray(res.w_unit) * 0.95
        peer, _ = reservoirpy_loop(inputs, classes, n_classes, args.folds, args.seeds,
                                   (w, np.asarray(res.w_in)[:, :, :-1]))
        import jax.numpy as jnp
        ours = np.zeros_like(peer)
        bounds = R.fold_bounds(len(classes), args.folds)
        with jax.enable_x64(True):
            for s in range(args.seeds):
                states, _ = R.harvest(jax.tree.map(lambda x: x[s], res), R.Hyperparameters(), jnp.asarray(inputs))
                z = np.concatenate([np.asarray(states, np.float64), np.ones((len(classes), 1))], axis=1)
                for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
                    ours[s, a:b] = np.argmax(z[a:b] @ readouts[0, s, k], axis=1)
        agreement = (f"same W, W_in: rcnav and reservoirpy predict the same class for "
                     f"{(ours == peer).mean() * 100:.2f} % of the {peer.size:,} test samples")
    lines = [f"{args.seeds} seeds x {args.folds} folds, {len(classes):,} samples, {inputs.shape[1]} inputs, "
             f"{n_classes} outputs; {device}, {os.cpu_count()} CPU cores "
             f"({platform.processor() or platform.machine()}), jax {jax.__version__}", "",
             "| implementation | build s | harvest + fits + tests s | total s | test error (mean +- sd over seeds) |",
             "|---|---:|---:|---:|---|"]
    for name, build, cv, total, err in rows:
        b = "" if build is None else f"{build:.3f}"
        c = "" if cv is None else f"{cv:.3f}"
        lines.append(f"| {name} | {b} | {c} | {total:.3f} | {err} |")
    if len(rows) > 1:
        lines += ["", f"speed-up, end to end: {rows[1][3] / rows[0][3]:.1f}x; {agreement}"]
    if args.long:
        lines += long_rows(store, args.long, args.long_seeds, args.long_chunk)
    text = "\n".join(lines)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
