"""The nested cross-validation of ``nested`` in passes over chunks: memory bounded by the
chunk, not by the sequence.

``nested._one`` holds one reservoir's whole harvest (T x N states, and their float64
features) while it sums, fits and scores. Here the sequence is harvested again in each of
three passes, chunk by chunk, the state carried from chunk to chunk (every state equals the
one-pass harvest's), with the same pieces (``nested.split_fits``, ``inner_wrong``,
``choose``, ``chosen_confusion``):

1. the [head, body] normal-equation sums of every sub-block; then every split's fits;
2. the inner splits' errors of every candidate on the sub-blocks they leave out, and the
   paper readout's confusion; then each outer fold's choice and its fit;
3. the confusion of each outer fold's chosen fit and decision.

A chunk never straddles two sub-blocks (the last chunk of a sub-block is padded, its
padding labelled -1, which counts nowhere). The grid points go one after another; the seeds
are split over the devices and vmapped (accelerators) or looped over (CPU) as in
``nested``. Sums are added in another order than in one pass, so fits agree to float64
rounding, not bit for bit; where a chunk holds several trajectories they are harvested side
by side in lanes of the chunk's shape (``lanes``), not the whole sequence's, so the float32
states agree to their rounding and the fits to that times the normal equations' condition.
The choices and counts were identical in every test (a near tie between candidates could in
principle go the other way).
"""

from __future__ import annotations

from functools import lru_cache, partial
from typing import Callable, Iterator

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec as P

from .chunks import chunk_size, padded, spans
from .config import Hyperparameters
from .crossval import _each
from .network import Reservoir, harvest
from .nested import Layout, Readout, chosen_confusion, choose, chunk_resets, inner_wrong, split_fits, with_bias
from .readout import FoldStatistics, Task, add_statistics, block_confusion, block_statistics


def cuts(layout: Layout, chunk: int) -> list[tuple[int, int, int, int]]:
    """(sub-block, offset in it, start, stop) of each chunk, in sequence order: no chunk beyond
    its sub-block's own length."""
    return [(j, start, a + start, a + stop) for j, (a, b) in enumerate(zip(layout.starts[:-1], layout.starts[1:]))
            for start, stop in spans(b - a, chunk)]


def pieces(cut: list[tuple[int, int, int, int]], resets: list, inputs: np.ndarray, classes: np.ndarray,
           chunk: int) -> Iterator[tuple[int, int, int, jax.Array, jax.Array, object]]:
    """(sub-block, offset in it, length, inputs, classes, resets) of each chunk of ``cut``
    (from ``cuts``), each padded to ``chunk`` samples (inputs 0, class -1; ``resets``: per
    chunk its reset flags, or its lanes when a chunk holds several trajectories,
    ``nested.chunk_resets``): pass the chunk size no longer than the longest sub-block
    (``chunked_nested`` does)."""
    for (j, start, lo, hi), rs in zip(cut, resets):
        yield (j, start, hi - lo, jnp.asarray(padded(inputs, lo, hi, chunk)),
               jnp.asarray(padded(classes, lo, hi, chunk, -1)), rs)


def _states(res, hyper, x0, u, resets, length):
    states, _ = harvest(res, hyper, u, x0, resets=resets)
    return states, states[length - 1]


def _sums(res, hyper, x0, u, cls, resets, offset, length, *, task: Task, washout: int):
    """Pass 1 for one reservoir: the chunk's [head, body] sums (its head: the samples within
    ``washout`` of the sub-block's start)."""
    states, last = _states(res, hyper, x0, u, resets, length)
    all_classes = Task(task.n_classes, reject=False)
    head = offset + jnp.arange(len(cls)) < washout
    heads = block_statistics(states[:washout], jnp.where(head, cls, -1)[:washout], all_classes)
    bodies = block_statistics(states, jnp.where(head, -1, cls), all_classes)
    return last, heads, bodies


def _scores(res, hyper, x0, u, cls, resets, offset, length, fits, rows, paper_readouts, fold, *,
            task: Task, readout: Readout):
    """Pass 2 for one reservoir: inner errors of the splits ``rows`` that leave this chunk's
    sub-block out, and the paper readouts' confusion."""
    states, last = _states(res, hyper, x0, u, resets, length)
    z = with_bias(states)
    wrong, scored = inner_wrong(z, cls, offset + jnp.arange(len(cls)), fits[rows], task=task, readout=readout)
    return last, wrong, scored, block_confusion(states, cls, fold, paper_readouts, task)


def _confusion(res, hyper, x0, u, cls, resets, length, fits, chosen, fold, *, task: Task, readout: Readout):
    """Pass 3 for one reservoir: the chosen candidates' confusion on this chunk."""
    states, last = _states(res, hyper, x0, u, resets, length)
    return last, chosen_confusion(with_bias(states), cls, fold, fits, chosen, task=task, readout=readout)


@lru_cache(maxsize=32)
def _programs(mesh, layout: Layout, task: Task, readout: Readout, vectorize: bool):
    """The compiled passes, seeds split over ``mesh`` (each takes one grid point's scalars)."""
    s, r = P("seeds"), P()

    def split(fn, in_specs):
        return jax.jit(jax.shard_map(fn, mesh=mesh, in_specs=in_specs, out_specs=s, check_vma=False))

    def seeds(fn, n_seed_args):
        """``fn(res, hyper, *per_seed, *shared)`` mapped over the seeds of its per-seed arguments."""
        def batch(res, hyper, *args):
            per_seed, shared = args[:n_seed_args], args[n_seed_args:]
            return _each(lambda xs: fn(xs[0], hyper, *xs[1:], *shared), (res, *per_seed), vectorize)
        return batch

    sums = partial(_sums, task=task, washout=layout.washout)
    first = split(seeds(sums, 1), (s, r, s) + (r,) * 5)

    def scores(res, h, x, fits, paper, u, cls, resets, offset, length, rows, fold):
        return _scores(res, h, x, u, cls, resets, offset, length, fits, rows, paper, fold, task=task, readout=readout)
    second = split(seeds(scores, 3), (s, r, s, s, s) + (r,) * 7)

    def confusion(res, h, x, fits, chosen, u, cls, resets, length, fold):
        return _confusion(res, h, x, u, cls, resets, length, fits, chosen, fold, task=task, readout=readout)
    third = split(seeds(confusion, 3), (s, r, s, s, s) + (r,) * 5)

    def fit(heads, bodies, h):
        return _each(lambda hb: split_fits(hb[0], hb[1], h, layout=layout, task=task, readout=readout,
                                           vectorize=vectorize), (heads, bodies), vectorize)
    fits = jax.jit(jax.shard_map(fit, mesh=mesh, in_specs=(s, s, r), out_specs=s, check_vma=False))

    def pick(inner_err, outer_stats):
        return _each(lambda eo: choose(eo[0], eo[1], task=task, readout=readout, vectorize=vectorize),
                     (inner_err, outer_stats), vectorize)
    picks = jax.jit(jax.shard_map(pick, mesh=mesh, in_specs=(s, s), out_specs=s, check_vma=False))
    return first, fits, second, picks, third


def chunked_nested(mesh, reservoirs: Reservoir, points: Hyperparameters, inputs: np.ndarray, classes: np.ndarray,
                   starts: tuple[int, ...], layout: Layout, task: Task, readout: Readout, vectorize: bool,
                   chunk: int, progress: Callable[[float], None] | None = None) -> tuple:
    """``nested``'s seven per-(point, seed) results, (P, S, ...) each, computed in three passes
    over chunks of at most ``chunk`` samples. Call inside ``jax.enable_x64(True)``.

    ``progress`` is called after each chunk with the fraction of all passes it made up, times
    the number of samples (so the calls add up to ``len(classes)``).
    """
    first, fits, second, picks, third = _programs(mesh, layout, task, readout, vectorize)
    chunk = chunk_size(max(np.diff(layout.starts)), chunk)     # sub-blocks shorter than a chunk: no padding beyond
    cut = cuts(layout, chunk)
    resets = chunk_resets(len(classes), (0, *starts), [(lo, hi) for *_, lo, hi in cut], chunk)
    n_points, (n_seeds, n) = len(points.spectral_radius), reservoirs.w_unit.shape[:2]
    k, c = layout.n_folds, task.n_classes
    n_cand = len(readout.ridges) * len(readout.decisions(task))
    share = 1.0 / (3 * n_points)
    results = []
    for h in range(n_points):
        point = Hyperparameters(*(v[h] for v in points))
        zeros = jnp.zeros((n_seeds, n), jnp.float32)

        x, heads, bodies = zeros, [None] * layout.n_blocks, [None] * layout.n_blocks
        for j, offset, m, u, cls, rs in pieces(cut, resets, inputs, classes, chunk):
            x, hd, bd = first(reservoirs, point, x, u, cls, rs, jnp.int32(offset), jnp.int32(m))
            heads[j] = hd if heads[j] is None else add_statistics(heads[j], hd)
            bodies[j] = bd if bodies[j] is None else add_statistics(bodies[j], bd)
            if progress:
                progress(m * share)
        stack = lambda xs: FoldStatistics(*(jnp.stack(f, axis=1) for f in zip(*xs)))   # noqa: E731  (S, B, ...)
        paper_readouts, inner_fits, outer_stats = fits(stack(heads), stack(bodies), point)
        del heads, bodies

        x = zeros
        inner_err = np.zeros((n_seeds, k, n_cand), np.int64)
        inner_n = np.zeros((n_seeds, k), np.int64)
        paper_conf = np.zeros((n_seeds, k, 2, c, c), np.int64)
        for j, offset, m, u, cls, rs in pieces(cut, resets, inputs, classes, chunk):
            rows = layout.left_out(j)
            x, wrong, scored, conf = second(reservoirs, point, x, inner_fits, paper_readouts, u, cls, rs,
                                            jnp.int32(offset), jnp.int32(m), jnp.asarray(rows),
                                            jnp.int32(layout.fold[j]))
            folds = [layout.inner[i][0] for i in rows]
            inner_err[:, folds] += np.asarray(wrong, np.int64)
            inner_n[:, folds] += np.asarray(scored, np.int64)[:, None]
            paper_conf += np.asarray(conf, np.int64)
            if progress:
                progress(m * share)
        del inner_fits
        chosen, sel_readouts = picks(jnp.asarray(inner_err, jnp.int32), outer_stats)

        x = zeros
        conf_sel = np.zeros((n_seeds, k, 2, c, c), np.int64)
        for j, _, m, u, cls, rs in pieces(cut, resets, inputs, classes, chunk):
            x, conf = third(reservoirs, point, x, sel_readouts, chosen, u, cls, rs, jnp.int32(m),
                            jnp.int32(layout.fold[j]))
            conf_sel += np.asarray(conf, np.int64)
            if progress:
                progress(m * share)
        results.append((paper_conf, conf_sel, np.asarray(chosen), inner_err.astype(np.int32),
                        inner_n.astype(np.int32), np.asarray(paper_readouts), np.asarray(sel_readouts)))
    return tuple(np.stack(parts) for parts in zip(*results))
