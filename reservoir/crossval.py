"""k-fold cross-validation of a batch of reservoirs (seeds x hyperparameters) in one program.

States are harvested once per reservoir over the whole sequence; the folds are
contiguous blocks of it. The normal equations are summed per fold, and the readout
of fold ``k`` is solved from the totals minus fold ``k``, so k folds cost about one fit.
Long sequences go in chunks of at most ``chunk`` samples (a chunk never straddles two
folds): a first pass sums the normal equations, a second pass harvests again and
scores the readouts, so memory is bounded by the chunk size. A sequence no longer
than one chunk is harvested once, in one compiled call.

Batching: the S reservoirs (seeds) are split over all devices (``shard_map``; on a CPU,
one device per core when the process asks XLA for them); on each device the seeds and
the H hyperparameter points are vmapped (accelerators) or looped over (CPU, see
``default_vectorize``). Readouts are fitted in float64 (see
``readout``), inside ``jax.enable_x64``.
"""

from __future__ import annotations

from functools import lru_cache, partial
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec as P

from .chunks import CHUNK, block_samples, chunk_size, padded, padded_rows, spans
from .config import Architecture, Hyperparameters, ReservoirConfigError, validate_hyperparameters
from .network import Reservoir, harvest, make_reservoir
from .readout import (FoldStatistics, Task, add_statistics, block_confusion, block_statistics, fit_folds,
                      fit_sums, warn_underdetermined)

DEFAULT_CHUNK = 4096


def fold_bounds(n: int, n_folds: int) -> list[int]:
    """Start of each of ``n_folds`` contiguous folds of ``n`` samples, and ``n``."""
    if n_folds < 2:
        raise ReservoirConfigError(f"folds = {n_folds!r}: must be >= 2")
    if n < n_folds:
        raise ReservoirConfigError(f"folds = {n_folds}: more folds than the {n} samples")
    return [k * n // n_folds for k in range(n_folds + 1)]


def default_vectorize() -> bool:
    """Vectorise over seeds and grid points on accelerators; loop over them on a CPU.

    On a CPU a harvest step is a matrix-vector product bound by memory, and one
    reservoir's weights stay in cache; batched LAPACK calls (the Cholesky factorisations
    of vmapped fits) also deadlocked XLA's CPU client with several host devices.
    """
    return jax.default_backend() != "cpu"


@partial(jax.jit, static_argnames=("n_seeds", "n_inputs", "arch"))
def make_reservoirs(key: jax.Array, n_seeds: int, n_inputs: int,
                    arch: Architecture = Architecture()) -> Reservoir:
    """``n_seeds`` reservoirs from one key (reservoir ``s`` from ``jax.random.split(key)[s]``)."""
    keys = jax.random.split(key, n_seeds)
    return jax.vmap(make_reservoir, in_axes=(0, None, None))(keys, n_inputs, arch)


def _each(fn, xs, vectorize: bool):
    """``fn`` over the leading axis of the pytree ``xs``: vmapped, or a loop (``lax.map``)."""
    return jax.vmap(fn)(xs) if vectorize else jax.lax.map(fn, xs)


def _fused(res, grid, u, classes, *, bounds, task, vectorize):
    """Harvest, fold sums, fits and scores of every (grid point, seed); the folds padded to
    one length (``chunks.block_samples``: zero states of class -1, counted nowhere) and
    mapped over."""
    sample = block_samples(bounds)
    folds = jnp.arange(len(bounds) - 1)

    def one(h, r):
        states, _ = harvest(r, h, u)
        s, c = padded_rows(states, sample), padded_rows(classes, sample, -1)
        readouts = fit_folds(jax.vmap(lambda a, b: block_statistics(a, b, task))(s, c), h.ridge)
        confusion = jax.lax.map(lambda xs: block_confusion(*xs, readouts, task), (s, c, folds))
        return confusion.sum(0, dtype=jnp.int32), readouts
    return _each(lambda h: _each(lambda r: one(h, r), res, vectorize), grid, vectorize)


def _first_pass(res, x0, grid, u, classes, length, *, task, vectorize):
    def one(h, r, x):
        states, _ = harvest(r, h, u, x)
        return states[length - 1], block_statistics(states, classes, task)
    return _each(lambda hx: _each(lambda rx: one(hx[0], *rx), (res, hx[1]), vectorize), (grid, x0), vectorize)


def _fit(stats, grid, *, vectorize):
    return _each(lambda sh: _each(lambda st: fit_folds(st, sh[1].ridge), sh[0], vectorize),
                 (stats, grid), vectorize)


def _second_pass(res, x0, readouts, grid, u, classes, length, fold, *, task, vectorize):
    def one(h, r, x, w):
        states, _ = harvest(r, h, u, x)
        return states[length - 1], block_confusion(states, classes, fold, w, task)
    return _each(lambda hxw: _each(lambda rxw: one(hxw[0], *rxw), (res, hxw[1], hxw[2]), vectorize),
                 (grid, x0, readouts), vectorize)


def seed_mesh(n_seeds: int | None = None) -> Mesh:
    """The devices of the default backend on one axis: reservoirs are split over them (all of
    them, or no more than ``n_seeds``, so that a few reservoirs are not padded to many devices).

    On a CPU, start the process with ``XLA_FLAGS=--xla_force_host_platform_device_count=N``
    to get N devices (one per core); ``rcnav train`` does this itself.
    """
    devices = jax.devices()
    return Mesh(np.array(devices[:max(1, min(len(devices), n_seeds or len(devices)))]), ("seeds",))


@lru_cache(maxsize=64)
def _programs(mesh: Mesh, bounds: tuple, task: Task, vectorize: bool):
    """The compiled steps for one data shape, seeds split over the mesh."""
    s, r, hs = P("seeds"), P(), P(None, "seeds")

    def split(fn, in_specs, out_specs, **kw):
        return jax.jit(jax.shard_map(partial(fn, vectorize=vectorize, **kw), mesh=mesh,
                                     in_specs=in_specs, out_specs=out_specs, check_vma=False))

    fused = split(_fused, (s, r, r, r), (hs, hs), bounds=bounds, task=task)
    first = split(_first_pass, (s, hs, r, r, r, r), (hs, hs), task=task)
    fit = split(_fit, (hs, r), hs)
    second = split(_second_pass, (s, hs, hs, r, r, r, r, r), (hs, hs), task=task)
    return fused, first, second, fit


def as_grid(hyper: Hyperparameters) -> Hyperparameters:
    """Hyperparameters with every leaf of shape (H,) (scalars become a grid of one)."""
    validate_hyperparameters(hyper)
    leaves = [np.atleast_1d(np.asarray(v, np.float32)) for v in hyper]
    h = max(len(v) for v in leaves)
    if any(v.ndim != 1 or len(v) not in (1, h) for v in leaves):
        raise ReservoirConfigError(f"hyperparameter grid: leaves of shapes {[v.shape for v in leaves]} "
                                   "do not broadcast to one axis")
    return Hyperparameters(*(jnp.asarray(np.broadcast_to(v, (h,))) for v in leaves))


def check_inputs(reservoirs: Reservoir, inputs, classes, task: Task) -> tuple[np.ndarray, np.ndarray]:
    """(inputs float32 (T, n), classes int32 (T,)) after checking shapes, values and labels."""
    inputs, classes = check_sequence(inputs, classes, task)
    if inputs.shape[1] + 1 != reservoirs.w_in.shape[-1]:
        raise ReservoirConfigError(f"inputs have {inputs.shape[1]} columns; the reservoirs were built "
                                   f"for {reservoirs.w_in.shape[-1] - 1}")
    return inputs, classes


def check_sequence(inputs, classes, task: Task) -> tuple[np.ndarray, np.ndarray]:
    """``check_inputs`` without a reservoir: shapes, finite inputs, labels in range."""
    inputs = np.asarray(inputs, np.float32)
    classes = np.asarray(classes)
    if inputs.ndim != 2 or classes.ndim != 1 or len(inputs) != len(classes):
        raise ReservoirConfigError(f"inputs of shape {inputs.shape} and labels of shape {classes.shape}: "
                                   "need (T, n_inputs) and (T,)")
    if not np.all(np.isfinite(inputs)):
        bad = np.argwhere(~np.isfinite(inputs))[0]
        raise ReservoirConfigError(f"inputs[{bad[0]}, {bad[1]}] = {inputs[tuple(bad)]}: not finite")
    if len(classes) and (classes.min() < -1 or classes.max() >= task.n_classes):
        value = classes.min() if classes.min() < -1 else classes.max()
        raise ReservoirConfigError(f"label {int(value)}: out of range [-1, {task.n_classes - 1}] "
                                   f"for {task.n_classes} classes")
    return inputs, classes.astype(np.int32)


def shard_seeds(reservoirs: Reservoir, mesh: Mesh) -> tuple[Reservoir, int]:
    """The reservoirs padded (by repeating the first ones) to a multiple of the mesh's devices,
    and their number before padding."""
    n_seeds, n_dev = reservoirs.w_unit.shape[0], mesh.devices.size
    total = -(-n_seeds // n_dev) * n_dev
    if total != n_seeds:
        again = jnp.asarray(np.arange(total) % n_seeds)        # fewer seeds than devices repeat too
        reservoirs = jax.tree.map(lambda x: x[again], reservoirs)
    return reservoirs, n_seeds


def cross_validate(reservoirs: Reservoir, hyper: Hyperparameters, inputs: np.ndarray,
                   classes: np.ndarray, task: Task, n_folds: int, chunk: int = DEFAULT_CHUNK,
                   vectorize: bool | None = None,
                   progress: Callable[[int], None] | None = None,
                   points_at_once: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Cross-validates every reservoir at every hyperparameter point.

    Args:
      reservoirs: a batch of S reservoirs (leaves with a leading seed axis).
      hyper: scalars or (H,) grid leaves.
      inputs: (T, n_inputs); classes: (T,) int in [-1, n_classes), -1 = unknown (ignored).
      chunk: most samples harvested at once; a longer sequence takes two passes.
      vectorize: vmap over seeds and grid points (default: on accelerators) or loop.
      progress: called with the number of samples done after each chunk (each pass; with
        several groups of points, each group's calls add up to its share of the samples).
      points_at_once: grid points computed together. Vmapped (an accelerator), the points of
        one reservoir share its matrix (``harvest`` scales the product by each point's
        spectral radius), so each step is one matrix-matrix product over them, and memory
        grows with the points (states and fold sums of each). None: all of them, or on a
        device that states its memory limit (a GPU) as many as fit it
        (``memory.fitting_group``). A point's arithmetic does not depend on the others', so
        on a CPU (points looped over) the groups change nothing; vmapped, a batch of another
        size may round the float32 products differently in their last bits.

    Returns:
      (confusion (H, S, k, 2, C, C) int64 [fold, train/test, true, predicted],
       readouts (H, S, k, N + 1, n_outputs) float64).
    """
    from .memory import device_budget, fitting_group

    inputs, classes = check_inputs(reservoirs, inputs, classes, task)
    if chunk < 1:
        raise ReservoirConfigError(f"chunk = {chunk!r}: must be >= 1")
    if points_at_once is not None and points_at_once < 1:
        raise ReservoirConfigError(f"points_at_once = {points_at_once!r}: must be >= 1")
    bounds = tuple(fold_bounds(len(classes), n_folds))
    grid = as_grid(hyper)
    warn_underdetermined(len(classes) - max(np.diff(bounds)), reservoirs.w_unit.shape[-1] + 1, grid.ridge)
    mesh = seed_mesh()
    reservoirs, n_seeds = shard_seeds(reservoirs, mesh)
    vectorize = default_vectorize() if vectorize is None else vectorize
    programs = _programs(mesh, bounds, task, vectorize)
    n_points = len(grid.spectral_radius)
    points = lambda a, b: jax.tree.map(lambda v: v[a:b], grid)      # noqa: E731
    group, compiled = n_points if points_at_once is None else min(points_at_once, n_points), None
    budget = device_budget() if points_at_once is None and vectorize and n_points > 1 else None
    if budget is not None:          # as many points at once as the device's memory holds

        def compile_for(size: int):
            with jax.enable_x64(True):
                return _probe(programs, reservoirs, points(0, size), inputs, classes, chunk).compile()

        what = f"neurons = {reservoirs.w_unit.shape[-1]} on {min(len(classes), chunk)} samples"
        group, compiled = fitting_group(compile_for, n_points, budget, what, unit=f"grid point of {n_seeds} reservoirs")
    outs = []
    for a in range(0, n_points, group):
        b = min(a + group, n_points)
        share = None if progress is None else (lambda m, f=(b - a) / n_points: progress(m * f))
        confusion, readouts = _validate(programs, reservoirs, points(a, b), inputs, classes, task, bounds,
                                        chunk, share, compiled if b - a == group else None)
        outs.append((np.asarray(confusion, np.int64)[:, :n_seeds], np.asarray(readouts)[:, :n_seeds]))
    return np.concatenate([o[0] for o in outs]), np.concatenate([o[1] for o in outs])


def _probe(programs, reservoirs, grid, inputs, classes, chunk):
    """The lowered program whose memory bounds a group of points: the one-call program for a
    sequence of at most ``chunk`` samples, else the first pass over a chunk."""
    fused, first, _, _ = programs
    if len(classes) <= chunk:
        return fused.lower(reservoirs, grid, jnp.asarray(inputs), jnp.asarray(classes))
    h, s, n = len(grid.spectral_radius), *reservoirs.w_unit.shape[:2]
    u, c = padded(inputs, 0, chunk, chunk), padded(classes, 0, chunk, chunk, -1)
    return first.lower(reservoirs, jnp.zeros((h, s, n), jnp.float32), grid, jnp.asarray(u), jnp.asarray(c),
                       jnp.int32(chunk))


def _validate(programs, reservoirs, grid, inputs, classes, task, bounds, chunk, progress, probed=None):
    """``cross_validate`` of one group of grid points (the seeds padded to the mesh); ``probed``:
    ``_probe``'s program compiled for a group of this size (the one-call program or the first
    pass, whichever this sequence takes), reused rather than compiled again."""
    fused, first, second, fit = programs
    n_folds, n_padded = len(bounds) - 1, reservoirs.w_unit.shape[0]
    with jax.enable_x64(True):
        if len(classes) <= chunk:
            program = fused if probed is None else probed
            confusion, readouts = program(reservoirs, grid, jnp.asarray(inputs), jnp.asarray(classes))
            if progress:
                progress(len(classes))
            return confusion, readouts

        def blocks():
            """(fold, length, inputs, classes) chunks, padded to ``chunk`` with class -1."""
            for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
                for start, stop in spans(b - a, chunk):
                    lo, hi = a + start, a + stop
                    yield (k, hi - lo, jnp.asarray(padded(inputs, lo, hi, chunk)),
                           jnp.asarray(padded(classes, lo, hi, chunk, -1)))

        h, size = len(grid.spectral_radius), reservoirs.w_unit.shape[-1]
        zeros = jnp.zeros((h, n_padded, size), jnp.float32)
        x, sums = zeros, [None] * n_folds
        for k, m, u, c in blocks():
            x, part = (first if probed is None else probed)(reservoirs, x, grid, u, c, jnp.int32(m))
            sums[k] = part if sums[k] is None else add_statistics(sums[k], part)
            if progress:
                progress(m)
        stats = FoldStatistics(*(jnp.stack(f, axis=2) for f in zip(*sums)))   # (H, S, k, ...)
        readouts = fit(stats, grid)
        x = zeros
        confusion = np.zeros((h, n_padded, n_folds, 2, task.n_classes, task.n_classes), np.int64)
        for k, m, u, c in blocks():
            x, part = second(reservoirs, x, readouts, grid, u, c, jnp.int32(m), jnp.int32(k))
            confusion += np.asarray(part, np.int64)
            if progress:
                progress(m)
        return confusion, readouts


def _point(hyper: Hyperparameters) -> Hyperparameters:
    """One hyperparameter point, checked, as float32 scalars."""
    validate_hyperparameters(hyper)
    return Hyperparameters(*(jnp.float32(v) for v in hyper))


@partial(jax.jit, static_argnames=("task", "vectorize"))
def _fit_all(res, hyper, u, classes, task, vectorize):
    def one(r):
        states, _ = harvest(r, hyper, u)
        return fit_sums(block_statistics(states, classes, task), hyper.ridge)
    return _each(one, res, vectorize)


def fit_readouts(reservoirs: Reservoir, hyper: Hyperparameters, inputs: np.ndarray, classes: np.ndarray,
                 task: Task) -> np.ndarray:
    """One readout per reservoir trained on all samples (no held-out fold): (S, N + 1, n_outputs).

    ``hyper`` is one point (scalars), the seeds vmapped on accelerators. For data that fits in
    memory. ``reservoir.model.paper_model`` fits the same readouts (per reservoir, with its own
    hyperparameters, trajectory restarts and a file format; tests/test_model.py checks the two agree).
    """
    h = _point(hyper)
    with jax.enable_x64(True):
        return np.asarray(_fit_all(reservoirs, h, jnp.asarray(inputs, jnp.float32),
                                   jnp.asarray(np.asarray(classes), jnp.int32), task, default_vectorize()))


@partial(jax.jit, static_argnames=("task", "vectorize"))
def _predict(res, hyper, x0, u, readouts, resets, length, task, vectorize):
    from .readout import winner_take_all

    def one(rwx):
        r, w, x = rwx
        states, _ = harvest(r, hyper, u, x, resets=resets)
        z = jnp.concatenate([states, jnp.ones_like(states[:, :1])], axis=-1).astype(jnp.float64)
        out = z @ w
        return out.astype(jnp.float32), winner_take_all(out, task), states[length - 1]
    return _each(one, (res, readouts, x0), vectorize)


def predict(reservoirs: Reservoir, hyper: Hyperparameters, inputs: np.ndarray, readouts: np.ndarray,
            task: Task, starts: tuple[int, ...] = (0,), chunk: int = CHUNK) -> tuple[np.ndarray, np.ndarray]:
    """Outputs (S, T, n_outputs) and winner-take-all classes (S, T) of S reservoirs, each with
    its readout (S, N + 1, n_outputs), driven from the zero state by ``inputs`` (and again at
    each trajectory start in ``starts``); harvested ``chunk`` samples at a time (``chunks``)."""
    from .nested import chunk_resets

    if chunk < 1:
        raise ReservoirConfigError(f"chunk = {chunk!r}: must be >= 1")
    h = _point(hyper)
    inputs = np.asarray(inputs, np.float32)
    n, (n_seeds, size) = len(inputs), reservoirs.w_unit.shape[:2]
    length = chunk_size(n, chunk)
    cut = spans(n, length)
    outputs = np.zeros((n_seeds, n, readouts.shape[-1]), np.float32)
    classes = np.zeros((n_seeds, n), np.int32)
    with jax.enable_x64(True):
        x, w = jnp.zeros((n_seeds, size), jnp.float32), jnp.asarray(readouts)
        for (a, b), resets in zip(cut, chunk_resets(n, starts, cut, length)):
            out, cls, x = _predict(reservoirs, h, x, jnp.asarray(padded(inputs, a, b, length)), w, resets,
                                   jnp.int32(b - a), task, default_vectorize())
            outputs[:, a:b], classes[:, a:b] = np.asarray(out)[:, :b - a], np.asarray(cls)[:, :b - a]
    return outputs, classes


def cv_predictions(reservoirs: Reservoir, hyper: Hyperparameters, inputs: np.ndarray, readouts: np.ndarray,
                     task: Task, n_folds: int, starts: tuple[int, ...] = (0,), bounds: list[int] | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Cross-validated outputs and classes (S, T, ...): each sample scored by the readout of
    its own fold (trained without it); ``readouts`` (S, k, N + 1, n_outputs) from
    :func:`cross_validate` at this hyperparameter point; ``bounds``: the folds (default
    contiguous and equal), ``starts``: the trajectories (``predict``)."""
    bounds = fold_bounds(len(inputs), n_folds) if bounds is None else bounds
    outs, classes = [], []
    for k in range(n_folds):
        out, cls = predict(reservoirs, hyper, inputs, readouts[:, k], task, starts)
        outs.append(out[:, bounds[k]:bounds[k + 1]])
        classes.append(cls[:, bounds[k]:bounds[k + 1]])
    return np.concatenate(outs, axis=1), np.concatenate(classes, axis=1)
