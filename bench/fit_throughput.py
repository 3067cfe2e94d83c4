"""Harvest + fit throughput of many trajectories (issue 21): the paper's readout fitted on
every sample (``reservoir.model.fit_model``, what ``rcnav train --save`` fits), the
trajectories side by side in lanes against one scan with resets (the harvest of one store,
a matrix-vector product per sample), each after a warm-up run of the same shapes (so
compilation is left out), on the same synthetic exp-3-shaped data: K trajectories of T
samples (35 inputs in [0, 1], 64 location classes held 50 samples each).

A figure counts only at a precision shown equal to a float64 NumPy reference on the same
data: for reservoir 0 on the first trajectories, the harvested states against a float64
loop (each trajectory from the zero state), and the readout fitted on them by
``numpy.linalg.lstsq`` on float64 states against ``fit_model``'s (the classes both give).

    python bench/fit_throughput.py [--trajectories 64] [--length 1800] [--seeds 4] [--neurons 400]
                                   [--chunk 16384] [--modes lanes 'one scan' 'harvest only'] [--reference 2]
                                   [--out bench/results/fit-throughput-cpu2.md]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np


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


def timed_harvest(args, neurons: int, inputs, starts) -> float:
    """Seconds (second of two runs) of the harvest alone, in lanes, of ``fit_model``'s chunks
    and seeds (each chunk's states summed, so that nothing is left out): its share of a fit."""
    import jax
    import jax.numpy as jnp

    from rcnav import reservoir as R
    from rcnav.reservoir.chunks import chunk_size, padded, spans
    from rcnav.reservoir.nested import chunk_resets

    res = R.make_reservoirs(jax.random.PRNGKey(0), args.seeds, inputs.shape[1], R.Architecture(n_neurons=neurons))
    size = chunk_size(len(inputs), args.chunk)
    cut = spans(len(inputs), size)
    parts = [(jnp.asarray(padded(inputs, a, b, size)), rs, b - a)
             for (a, b), rs in zip(cut, chunk_resets(len(inputs), starts, cut, size))]

    @jax.jit
    def chunk(res, x, u, rs, length):
        def one(rx):
            states, _ = R.harvest(rx[0], R.Hyperparameters(), u, rx[1], unroll=args.unroll, resets=rs)
            return states[length - 1], states.sum(0)
        return jax.vmap(one)((res, x))

    def run():
        x, total = jnp.zeros((args.seeds, neurons), jnp.float32), 0.0
        for u, rs, m in parts:
            x, s = chunk(res, x, u, rs, jnp.int32(m))
            total = total + s
        return jax.block_until_ready(total)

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

    # precision: reservoir 0 on the first trajectories, lanes, against float64 NumPy
    m = args.reference * args.length
    sub = R.Hyperparameters(*(np.full(1, v, np.float32) for v in R.Hyperparameters()))
    arch = R.Architecture(n_neurons=sizes[0])
    small = fit_model(0, arch, sub, inputs[:m], classes[:m], R.Task(64, False), starts=starts[:args.reference])
    from rcnav.reservoir.network import harvest
    from rcnav.reservoir.nested import chunk_resets
    states = np.asarray(harvest(jax.tree.map(lambda x: x[0], small.reservoirs()), R.Hyperparameters(),
                                inputs[:m], resets=chunk_resets(m, starts[:args.reference], [(0, m)], m)[0])[0])
    res = jax.tree.map(lambda x: np.asarray(x[0], np.float64), small.reservoirs())
    ref_states = np.concatenate([numpy_states(res.w_in, res.w_unit * 0.95, inputs[a:a + args.length])
                                 for a in starts[:args.reference]])
    state_err = np.abs(states - ref_states).max()
    w_ref = numpy_fit(ref_states, classes[:m], 64)
    z_ref = np.concatenate([ref_states, np.ones((m, 1))], axis=1)
    ref_classes = np.argmax(z_ref @ w_ref, axis=1)
    _, got = predict_model(small, inputs[:m], starts[:args.reference])
    agree = float(np.mean(got[0] == ref_classes))
    err_ref, err_got = float(np.mean(ref_classes != classes[:m])), float(np.mean(got[0] != classes[:m]))

    device = jax.devices()[0].device_kind if jax.default_backend() != "cpu" else \
        f"CPU {platform.machine()}, {os.cpu_count()} cores"
    lines = [f"Harvest + fit (`fit_model`, paper's readout) of {args.trajectories} trajectories x {args.length:,} "
             f"samples ({n:,}), {args.seeds} reservoirs, chunks of {args.chunk:,}, "
             f"{device} ({jax.default_backend()}), second of two runs"
             + ("" if args.unroll == 8 else f"; 'harvest only' unrolled {args.unroll} steps"), "",
             "| neurons | harvest | seconds | reservoir-samples/s | peak device GiB (so far) |",
             "|---:|---|---:|---:|---:|"]
    lines += ["| " + " | ".join(str(v) for v in row) + " |" for row in rows]
    lines += ["", f"Precision against float64 NumPy ({sizes[0]} neurons, reservoir 0, first {args.reference} "
              f"trajectories, {m:,} samples): states max abs difference {state_err:.1e}; training classes of the "
              f"fitted readout equal to lstsq's on {agree:.4%} of samples (training error {err_got:.4%} against "
              f"{err_ref:.4%})."]
    table = "\n".join(lines)
    print(table)
    if args.out:
        with open(args.out, "w") as f:
            f.write(table + "\n")


if __name__ == "__main__":
    main()
