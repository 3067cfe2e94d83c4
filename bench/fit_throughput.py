"""Harvest + fit throughput of many trajectories (issue 21): the paper's readout fitted on
every sample (``reservoir.model.fit_model``, what ``rcnav train --save`` fits), the
trajectories side by side in lanes against one scan with resets (the harvest of one store,
a matrix-vector product per sample), each after a warm-up run of the same shapes (so
compilation is left out), on the same synthetic exp-3-shaped data: K trajectories of T
samples (35 inputs in [0, 1], 64 location classes held 50 samples each).

A figure counts only at a precision shown equal to a float64 NumPy reference on the same
data: for reservoir 0, the states of the timed harvest (its chunks, lanes and seeds) on the
first trajectory and on the one across the first chunk edge against a float64 loop (each
trajectory from the zero state), and the readout fitted on the first trajectories (in
chunks that cut one) against ``numpy.linalg.lstsq`` on float64 states (the classes both give).
The fit rows include building the reservoirs (``fit_model`` builds them: the spectral radius
by 12 squarings of each W), the 'harvest only' rows do not.

    python bench/fit_throughput.py [--trajectories 64] [--length 1800] [--seeds 4] [--neurons 400]
                                   [--chunk 16384] [--modes lanes 'one scan' 'harvest only'] [--reference 2]
                                   [--out bench/results/fit-throughput-cpu2.md]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from functools import partial

import numpy as np
from results_table import emit  # noqa: E402  (bench/ is on sys.path when run as a script)


MODES = ("lanes", "one scan", "harvest only")


def data(trajectories: int, length: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    """(inputs (K T, 35), classes (K T,), trajectory starts) of K trajectories of T samples."""
    rng = np.random.default_rng(seed)
    n = trajectories * length
    t = np.arange(length)[None, :, None]
    phase = rng.uniform(0, 6, (trajectories, 1, 35))
    period = rng.uniform(20, 400, 35)
    inputs = (0.5 + 0.4 * np.sin(2 * np.pi * t / period + phase)
              + 0.05 * rng.standard_normal((trajectories, length, 35))).clip(0, 1).astype(np.float32)
    offset = rng.integers(0, 64, trajectories)[:, None]
    classes = ((np.arange(length)[None, :] // 50 + offset) % 64).astype(np.int32)
    return inputs.reshape(n, 35), classes.reshape(n), tuple(range(0, n, length))


def numpy_states(w_in: np.ndarray, w: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Float64 states of the paper's network (leak 1, scaling 1, no bias) from the zero state."""
    x, out = np.zeros(w.shape[0]), np.empty((len(u), w.shape[0]))
    for t in range(len(u)):
        x = np.tanh(w_in[:, :-1] @ u[t] + w @ x)
        out[t] = x
    return out


def numpy_fit(states: np.ndarray, classes: np.ndarray, n_classes: int) -> np.ndarray:
    """The paper's readout in float64: least squares onto fisher targets (eq. 4)."""
    y = np.where(classes[:, None] == np.arange(n_classes)[None, :], 1.0, -1.0)
    n, pos = len(y), (y > 0).sum(0)
    target = np.where(y > 0, n / np.maximum(pos, 1), -n / np.maximum(n - pos, 1))
    z = np.concatenate([states, np.ones((n, 1))], axis=1)
    return np.linalg.lstsq(z, target, rcond=None)[0]


def chunked_harvest(args, neurons: int, inputs, starts, show: bool = False):
    """``fit_model``'s harvest alone: its reservoirs, chunks and lanes, the seeds vmapped on an
    accelerator and looped over on a CPU as there. Returns (reservoirs, chunks (start, stop),
    ``run(keep)``): ``run`` harvests every chunk and returns each chunk's states of reservoir
    0 where ``keep(start, stop)`` (else each chunk's states summed, so nothing is left out)."""
    import jax
    import jax.numpy as jnp

    from rcnav import reservoir as R
    from rcnav.reservoir.chunks import chunk_size, padded, spans
    from rcnav.reservoir.crossval import _each, default_vectorize
    from rcnav.reservoir.nested import chunk_resets

    res = R.make_reservoirs(jax.random.PRNGKey(0), args.seeds, inputs.shape[1], R.Architecture(n_neurons=neurons))
    size = chunk_size(len(inputs), args.chunk)
    cut = spans(len(inputs), size)
    parts = [(jnp.asarray(padded(inputs, a, b, size)), rs)
             for (a, b), rs in zip(cut, chunk_resets(len(inputs), starts, cut, size))]
    vectorize = default_vectorize() if args.harvest_seeds == "as fit_model" else args.harvest_seeds == "vmap"

    @partial(jax.jit, static_argnames="keep")
    def chunk(res, x, u, rs, length, keep):
        def one(rx):
            states, _ = R.harvest(rx[0], R.Hyperparameters(), u, rx[1], unroll=args.unroll, resets=rs)
            return states[length - 1], states if keep else states.sum(0)
        x, out = _each(one, (res, x), vectorize)
        return x, out[0] if keep else out

    def run(keep=lambda a, b: False):
        x, out = jnp.zeros((args.seeds, neurons), jnp.float32), []
        for (a, b), (u, rs) in zip(cut, parts):
            x, o = chunk(res, x, u, rs, jnp.int32(b - a), keep(a, b))
            out.append(np.asarray(o)[:b - a] if keep(a, b) else o)
        return jax.block_until_ready(out)

    if show:                     # how the compiled program computes its products (a library call or not)
        (u, rs), (a, b) = parts[0], cut[0]
        text = chunk.lower(res, jnp.zeros((args.seeds, neurons), jnp.float32), u, rs, jnp.int32(b - a),
                           False).compile().as_text()
        calls = sorted({line.split("custom_call_target=")[1].split(",")[0] for line in text.splitlines()
                        if "custom_call_target=" in line})
        print(f"harvest program: {text.count(' dot(')} dot ops, {text.count('fusion(')} fusions, "
              f"custom calls {calls}", flush=True)
    return res, cut, run


def timed_harvest(args, neurons: int, inputs, starts) -> float:
    """Seconds (second of two runs) of the harvest alone of ``fit_model``'s chunks and seeds:
    its share of a fit."""
    _, _, run = chunked_harvest(args, neurons, inputs, starts, show=args.show_gemms)
    run()
    begin = time.perf_counter()
    run()
    return time.perf_counter() - begin


def timed_fit(mode: str, args, neurons: int, inputs, classes, starts):
    """Seconds of ``fit_model`` (second of two runs) with the trajectories in lanes or one scan."""
    from rcnav import reservoir as R
    from rcnav.reservoir import lanes
    from rcnav.reservoir.model import fit_model

    plan = lanes.plan
    if mode == "one scan":          # today's one-store harvest on the same data: no lanes planned
        lanes.plan = lambda *a, **k: None
    try:
        hyper = R.Hyperparameters(*(np.full(args.seeds, v, np.float32) for v in R.Hyperparameters()))
        arch = R.Architecture(n_neurons=neurons)
        run = lambda: fit_model(0, arch, hyper, inputs, classes, R.Task(64, False), starts=starts,  # noqa: E731
                                chunk=args.chunk)
        run()
        begin = time.perf_counter()
        model = run()
        import jax
        jax.block_until_ready(model.readouts)
        return time.perf_counter() - begin, model
    finally:
        lanes.plan = plan


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trajectories", type=int, default=64)
    parser.add_argument("--length", type=int, default=1800, help="samples per trajectory")
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--neurons", default="400", help="comma-separated reservoir sizes (precision: the first)")
    parser.add_argument("--chunk", type=int, default=16384, help="samples harvested at once")
    parser.add_argument("--modes", nargs="*", default=list(MODES), choices=MODES,
                        help="lanes, one scan (today's one-store harvest), 'harvest only' (lanes: the harvest's share)")
    parser.add_argument("--unroll", type=int, default=8, help="scan steps unrolled in the 'harvest only' rows "
                        "(the library's harvest: 8)")
    parser.add_argument("--harvest-seeds", default="as fit_model", choices=("as fit_model", "vmap", "map"),
                        help="the 'harvest only' rows' seeds vmapped or looped over (lax.map); default as fit_model: "
                             "vmapped on accelerators, looped on a CPU")
    parser.add_argument("--show-gemms", action="store_true",
                        help="print the dot ops and library calls of the compiled harvest program")
    parser.add_argument("--reference", type=int, default=2, help="trajectories checked against float64 NumPy")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()

    import jax

    from rcnav import reservoir as R
    from rcnav.reservoir.model import fit_model, predict_model

    inputs, classes, starts = data(args.trajectories, args.length)
    n = len(classes)
    sizes = [int(v) for v in args.neurons.split(",")]
    rows = []
    for neurons in sizes:
        for mode in args.modes:
            try:
                seconds = timed_harvest(args, neurons, inputs, starts) if mode == "harvest only" else \
                    timed_fit(mode, args, neurons, inputs, classes, starts)[0]
                rows.append((neurons, mode, f"{seconds:.2f}", f"{n * args.seeds / seconds:,.0f}"))
            except Exception as exc:     # e.g. out of device memory: the row says so
                rows.append((neurons, mode, "failed", str(exc).splitlines()[0][:120]))
            stats = jax.local_devices()[0].memory_stats() or {}
            rows[-1] += (f"{stats.get('peak_bytes_in_use', 0) / 2**30:.1f}",)
            print(rows[-1], flush=True)

    # precision against float64 NumPy, on the timed configuration (its chunks, lanes and seeds):
    # the states of reservoir 0 on the first trajectory and on the one that straddles the
    # first chunk edge (its state carried from one chunk into the next)
    res, cut, run = chunked_harvest(args, sizes[0], inputs, starts)
    edge = cut[0][1]
    checked = sorted({0, min(edge // args.length, args.trajectories - 1)})
    spans_ = [(t * args.length, (t + 1) * args.length) for t in checked]
    kept = run(lambda a, b: any(a < hi and lo < b for lo, hi in spans_))
    states = np.concatenate([o for o in kept if isinstance(o, np.ndarray)])
    rows_kept = np.concatenate([np.arange(a, b) for (a, b), o in zip(cut, kept) if isinstance(o, np.ndarray)])
    r0 = jax.tree.map(lambda x: np.asarray(x[0], np.float64), res)
    rho = float(R.Hyperparameters().spectral_radius)
    state_err = max(np.abs(states[np.searchsorted(rows_kept, np.arange(lo, hi))]
                           - numpy_states(r0.w_in, r0.w_unit * rho, inputs[lo:hi])).max() for lo, hi in spans_)
    # the readout: fit_model on the first trajectories, in chunks that cut one of them, against
    # numpy.linalg.lstsq on float64 states
    m = args.reference * args.length
    sub = R.Hyperparameters(*(np.full(1, v, np.float32) for v in R.Hyperparameters()))
    small = fit_model(0, R.Architecture(n_neurons=sizes[0]), sub, inputs[:m], classes[:m], R.Task(64, False),
                      starts=starts[:args.reference], chunk=args.length + args.length // 2)
    r0 = jax.tree.map(lambda x: np.asarray(x[0], np.float64), small.reservoirs())
    ref_states = np.concatenate([numpy_states(r0.w_in, r0.w_unit * rho, inputs[a:a + args.length])
                                 for a in starts[:args.reference]])
    w_ref = numpy_fit(ref_states, classes[:m], 64)
    ref_classes = np.argmax(np.concatenate([ref_states, np.ones((m, 1))], axis=1) @ w_ref, axis=1)
    _, got = predict_model(small, inputs[:m], starts[:args.reference], chunk=args.length + args.length // 2)
    agree = float(np.mean(got[0] == ref_classes))
    err_ref, err_got = float(np.mean(ref_classes != classes[:m])), float(np.mean(got[0] != classes[:m]))

    device = jax.devices()[0].device_kind if jax.default_backend() != "cpu" else \
        f"CPU {platform.machine()}, {os.cpu_count()} cores"
    lines = [f"Harvest + fit (`fit_model`, paper's readout) of {args.trajectories} trajectories x {args.length:,} "
             f"samples ({n:,}), {args.seeds} reservoirs, chunks of {args.chunk:,}, "
             f"{device} ({jax.default_backend()}), second of two runs"
             + ("" if args.unroll == 8 else f"; 'harvest only' unrolled {args.unroll} steps")
             + ("" if args.harvest_seeds == "as fit_model" else f"; 'harvest only' seeds by {args.harvest_seeds}"),
             "",
             "| neurons | harvest | seconds | reservoir-samples/s | peak device GiB (so far) |",
             "|---:|---|---:|---:|---:|"]
    lines += ["| " + " | ".join(str(v) for v in row) + " |" for row in rows]
    lines += ["", f"Precision against float64 NumPy ({sizes[0]} neurons, reservoir 0): states of trajectories "
              f"{checked} (the last straddles the first chunk edge) in the timed chunks, max abs difference "
              f"{state_err:.1e}; the readout of the first {args.reference} trajectories ({m:,} samples, chunks of "
              f"{args.length + args.length // 2:,}): training classes of the fitted readout equal to lstsq's on "
              f"{agree:.4%} of samples (training error {err_got:.4%} against {err_ref:.4%})."]
    emit(lines, args.out)


if __name__ == "__main__":
    main()
