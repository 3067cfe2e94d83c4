"""Nested cross-validation of the readout, beside the paper's exact one, on one harvest per
reservoir and reservoir-hyperparameter candidate (three, chunk by chunk, for sequences longer
than a chunk: ``nested_chunked``).

The paper's readout (eqs. 2-4): least squares on fisher-relabelled targets, no
regularisation, and for events "no event when every output is negative". That rule is
+-1 targets with a per-output threshold of 2 p_i - 1 (p_i: the event's share of the
training samples; see ``readout``), which with rare events sits just above the no-event
target, so output noise becomes false alarms. rcnav's selected readout fits +-1 targets
(``pm1``) and chooses, on the training folds only, the ridge (a log grid that includes 0)
and, for events, the decision: no event when every event output is below a threshold
``t`` (a grid), or "no event" as one more class of a winner-take-all.

Layout: the sequence is cut into ``n_folds`` contiguous outer folds, each into ``m``
contiguous sub-blocks, ``m`` chosen so that an outer training set holds at least
``inner_folds`` sub-blocks; the inner folds of outer fold k are its training sub-blocks,
each left out in turn, so an inner training set is at least (1 - 1 / inner_folds) of the
outer one. The first ``washout`` samples of a sub-block (its *head*, where the state still
carries the previous sub-block's inputs) enter a fit only when the previous sub-block is in
the same training set, and are never scored in the inner folds. Every split's normal
equations are a weighted sum of per-sub-block sums (head and body apart), so each
reservoir is harvested once (in memory; or in three passes over chunks, ``nested_chunked``).
The paper's readout is fitted on whole outer training folds (no washout) and every sample
of an outer test fold is scored, for both readouts.

Candidates are scored by their pooled inner error (ties: the later candidate, i.e. the
larger ridge); the outer test error of the chosen candidate is reported.

Reservoir hyperparameters (``input_scalings``, ``leak_rates``) can be chosen the same way:
each of their combinations is harvested (one harvest each, the same reservoirs), its best
readout candidate found as above, and per (reservoir, outer fold) the combination with the
least pooled inner error is kept (ties: the earlier combination, the paper's values come
first by default). The paper's readout stays at the grid point's own values.
"""

from __future__ import annotations

from functools import lru_cache, partial
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import lanes
from .chunks import CHUNK, block_samples, padded_rows
from .config import Hyperparameters, ReservoirConfigError, validate_hyperparameters
from .crossval import _each, as_grid, check_inputs, default_vectorize, fold_bounds, seed_mesh, shard_seeds
from .memory import device_budget, fitting_group
from .network import Reservoir, harvest
from .readout import (FoldStatistics, Task, block_confusion, block_statistics, fisher_values, solve_readout,
                      warn_underdetermined)

RIDGES = (0.0, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0)
THRESHOLDS = (-0.8, -0.6, -0.4, -0.2, 0.0, 0.2, 0.4)


class Readout(NamedTuple):
    """What the nested selection chooses from (static under ``jit``).

    ridges: Tikhonov terms (on the states' sum of squares, bias unpenalised).
    thresholds: events: no event when every +-1 event output is below the threshold.
    no_event_class: events: also try "no event" as one more winner-take-all class.
    inner_folds: at least this many inner folds per outer fold (>= 2).
    washout: samples at the start of each sub-block kept out of fits and inner scores.
    input_scalings, leak_rates: reservoir hyperparameters chosen on the inner folds too
      (each combination is one more harvest); ``None`` keeps the grid point's value.
    """
    ridges: tuple[float, ...] = RIDGES
    thresholds: tuple[float, ...] = THRESHOLDS
    no_event_class: bool = True
    inner_folds: int = 5
    washout: int = 5
    input_scalings: tuple[float, ...] | None = None
    leak_rates: tuple[float, ...] | None = None

    def reservoir_candidates(self, point: Hyperparameters) -> list[dict]:
        """The (input_scaling, leak_rate) combinations tried at grid ``point`` (scalars)."""
        scalings = self.input_scalings if self.input_scalings is not None else (float(point.input_scaling),)
        leaks = self.leak_rates if self.leak_rates is not None else (float(point.leak_rate),)
        return [{"input_scaling": float(s), "leak_rate": float(a)} for s in scalings for a in leaks]

    def decisions(self, task: Task) -> tuple[tuple[str, float], ...]:
        """The decision rules tried: ("threshold", t), ("class", 0) for events; ("wta", 0)."""
        if not task.reject:
            return (("wta", 0.0),)
        return tuple(("threshold", float(t)) for t in self.thresholds) + \
            ((("class", 0.0),) if self.no_event_class else ())

    def candidates(self, task: Task) -> list[dict]:
        """Every (ridge, decision) point, in the order of the candidate axis."""
        return [{"ridge": float(r), "decision": d, "threshold": t}
                for r in self.ridges for d, t in self.decisions(task)]

    def validate(self, task: Task) -> "Readout":
        if not self.ridges:
            raise ReservoirConfigError("ridge = (): the nested selection needs at least one value")
        for r in self.ridges:
            if not np.isfinite(r) or r < 0:
                raise ReservoirConfigError(f"ridge = {r!r}: must be >= 0")
        if task.reject and not self.decisions(task):
            raise ReservoirConfigError("thresholds = (): events need a threshold or the no-event class")
        if self.inner_folds < 2:
            raise ReservoirConfigError(f"inner_folds = {self.inner_folds!r}: must be >= 2")
        if self.washout < 0:
            raise ReservoirConfigError(f"washout = {self.washout!r}: must be >= 0")
        for name, values in (("input_scaling", self.input_scalings), ("leak_rate", self.leak_rates)):
            if values is not None and not values:
                raise ReservoirConfigError(f"{name} = (): give at least one candidate, or None for the grid's")
            for v in values or ():
                validate_hyperparameters(Hyperparameters(**{name: v}))
        return self


def decide(outputs: jax.Array, decision: str, threshold: float, task: Task) -> jax.Array:
    """Classes (...,) from +-1 outputs (..., n_classes) over every class (class 0 included).

    ``threshold``: the most active event output's class, or 0 if every event output is below
    ``threshold``; ``class``: the most active of all outputs; ``wta``: the same, for locations.
    """
    if decision == "threshold":
        events = outputs[..., 1:]
        best = jnp.argmax(events, axis=-1).astype(jnp.int32) + 1
        return jnp.where(jnp.max(events, axis=-1) < threshold, 0, best)
    return jnp.argmax(outputs, axis=-1).astype(jnp.int32)


class Layout(NamedTuple):
    """Sub-blocks and splits (static numpy data, hashable as tuples)."""
    starts: tuple[int, ...]          # sub-block starts, and the sequence length
    fold: tuple[int, ...]            # outer fold of each sub-block
    n_folds: int
    inner: tuple[tuple[int, int], ...]  # (outer fold, left-out sub-block) of each inner split
    washout: int

    @property
    def n_blocks(self) -> int:
        return len(self.fold)

    def left_out(self, block: int) -> list[int]:
        """The inner splits that leave sub-block ``block`` out (one per other outer fold)."""
        return [i for i, (_, b) in enumerate(self.inner) if b == block]

    def padded_blocks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(sample (B, L), splits (B, k - 1), fold (B,)): the sub-blocks' samples padded to one
        length (``chunks.block_samples``), the inner splits that leave each sub-block out, and
        its outer fold."""
        splits = np.array([self.left_out(j) for j in range(self.n_blocks)], np.int32)
        return block_samples(self.starts), splits, np.asarray(self.fold, np.int32)

    def bounds(self) -> list[int]:
        """Start of each outer fold, and the sequence length."""
        return [self.starts[j] for j in range(self.n_blocks) if j == 0 or self.fold[j] != self.fold[j - 1]] \
            + [self.starts[-1]]

    def weights(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(paper (k, B, 2), outer (k, B, 2), inner (I, B, 2)) 0/1 weights of the [head, body]
        sums of each sub-block in each split's training set."""
        fold, b = np.array(self.fold), self.n_blocks

        def washed(train: np.ndarray) -> np.ndarray:
            head = train & np.concatenate([[True], train[:-1]])     # the previous block trains too
            return np.stack([head, train], axis=-1).astype(np.float64)

        paper = np.stack([np.repeat((fold != k)[:, None], 2, axis=1) for k in range(self.n_folds)]).astype(float)
        outer = np.stack([washed(fold != k) for k in range(self.n_folds)])
        inner = np.stack([washed((fold != k) & (np.arange(b) != j)) for k, j in self.inner])
        return paper, outer, inner


def grouped_bounds(n: int, n_folds: int, starts: tuple[int, ...] = (0,)) -> list[int]:
    """Outer fold bounds of ``n`` samples made of trajectories starting at ``starts``: with at
    least ``n_folds`` trajectories each fold holds whole ones (the trajectory boundaries
    nearest to equal folds), otherwise contiguous folds of samples (``fold_bounds``)."""
    contiguous = fold_bounds(n, n_folds)          # checks n_folds >= 2 and n >= n_folds
    starts = sorted(set(int(s) for s in starts) | {0})
    if starts[-1] >= n:
        raise ReservoirConfigError(f"trajectory start {starts[-1]}: outside the {n} samples")
    if len(starts) < n_folds:
        return contiguous
    edges = np.array(starts[1:] + [n])
    bounds = [0]
    for k in range(1, n_folds):
        # the nearest trajectory end to k n / folds that leaves a trajectory for each later fold
        allowed = edges[(edges > bounds[-1]) & (np.arange(len(edges)) < len(edges) - (n_folds - k))]
        bounds.append(int(allowed[np.argmin(np.abs(allowed - k * n / n_folds))]))
    return bounds + [n]


def resets_of(n: int, starts: tuple[int, ...]) -> np.ndarray | None:
    """(n,) bool, true where a trajectory starts (``harvest``'s ``resets``); None for one."""
    if set(int(s) for s in starts) <= {0}:
        return None
    out = np.zeros(n, bool)
    out[np.asarray(starts, np.int64)] = True
    return out


def chunk_resets(n: int, starts: tuple[int, ...], spans: list[tuple[int, int]], size: int) -> list:
    """Per chunk ``(a, b)`` of a sequence of ``n`` samples (each padded to ``size``), what
    ``harvest`` takes as its ``resets``, on the device: the chunk's lanes (several
    trajectories in a chunk: they are harvested side by side), its reset flags, or None."""
    return [jax.tree.map(jnp.asarray, r) for r in lanes.for_chunks(resets_of(n, starts), spans, size)]


def make_layout(n: int, n_folds: int, inner_folds: int, washout: int, bounds: list[int] | None = None) -> Layout:
    """Sub-blocks of ``n`` samples for ``n_folds`` outer folds (``bounds``, by default
    contiguous and equal) and at least ``inner_folds`` inner folds per outer fold."""
    bounds = fold_bounds(n, n_folds) if bounds is None else bounds
    per_fold = -(-inner_folds // (n_folds - 1))
    starts, fold = [], []
    for k in range(n_folds):
        a, b = bounds[k], bounds[k + 1]
        starts += [a + i * (b - a) // per_fold for i in range(per_fold)]
        fold += [k] * per_fold
    starts.append(n)
    shortest = min(b - a for a, b in zip(starts[:-1], starts[1:]))
    if shortest <= washout:
        raise ReservoirConfigError(f"{n} samples: sub-blocks of {shortest} samples for {n_folds} folds x "
                                   f"{per_fold} inner blocks leave nothing after a washout of {washout}: "
                                   "give fewer inner folds or folds, a shorter washout, or the paper's readout")
    inner = tuple((k, j) for k in range(n_folds) for j in range(len(fold)) if fold[j] != k)
    return Layout(tuple(starts), tuple(fold), n_folds, inner, washout)


def _split_sums(weights: jax.Array, heads: FoldStatistics, bodies: FoldStatistics) -> FoldStatistics:
    """Sums (splits, ...) of the blocks' [head, body] sums (B, ...) under weights (splits, B, 2)."""
    return jax.tree.map(lambda h, b: jnp.tensordot(weights[..., 0], h, 1) + jnp.tensordot(weights[..., 1], b, 1),
                        heads, bodies)


def _pm1_cross(stats: FoldStatistics) -> jax.Array:
    """Z^T Y for +-1 targets over every class: 2 Z^T 1_class - Z^T 1."""
    return 2.0 * stats.positives - stats.gram[..., :, -1:]


def _paper_cross(stats: FoldStatistics, task: Task) -> jax.Array:
    """Z^T Y for the fisher targets (eq. 4) of the paper's outputs (events 1.., or all classes)."""
    cols = slice(task.first_class, None)
    p, q = fisher_values(stats.n_plus[..., cols], stats.n)
    return stats.gram[..., :, -1:] * q[..., None, :] + stats.positives[..., cols] * (p - q)[..., None, :]


def split_fits(heads: FoldStatistics, bodies: FoldStatistics, hyper, *, layout: Layout, task: Task,
               readout: Readout, vectorize: bool):
    """From the sub-blocks' [head, body] sums (B, ...) of one reservoir: the paper readouts (k,
    F, n_outputs; fisher targets, the hyperparameters' ridge, whole training folds), the inner
    splits' +-1 fits at every ridge (I, R, F, C) and the outer training sums (k, ...)."""
    paper_w, outer_w, inner_w = (jnp.asarray(x) for x in layout.weights())
    paper_stats = _split_sums(paper_w, heads, bodies)
    paper_readouts = _each(lambda st: solve_readout(st.gram, _paper_cross(st, task), hyper.ridge),
                           paper_stats, vectorize)
    ridges = jnp.asarray(readout.ridges, jnp.float64)
    inner_fits = _each(lambda st: _each(lambda r: solve_readout(st.gram, _pm1_cross(st), r), ridges, vectorize),
                       _split_sums(inner_w, heads, bodies), vectorize)
    return paper_readouts, inner_fits, _split_sums(outer_w, heads, bodies)


def _decide_all(out, task: Task, readout: Readout):
    """Classes (..., D, T) of every decision rule from outputs (..., T, C)."""
    return jnp.stack([decide(out, d, t, task) for d, t in readout.decisions(task)], axis=-2)


def with_bias(states: jax.Array) -> jax.Array:
    """[states, 1] in float64: the readout's features (T, N + 1)."""
    return jnp.concatenate([states, jnp.ones_like(states[:, :1])], axis=-1).astype(jnp.float64)


def inner_wrong(z, cls, position, fits, *, task: Task, readout: Readout):
    """Errors (rows, candidates) of the inner fits (rows, R, F, C) that leave a sub-block out,
    on its samples ``z`` (T, F), ``cls`` (T,) at ``position`` (T,) within it (those of its head
    not scored), and the number scored. Candidate = ridge * D + decision."""
    scored = (cls >= 0) & (position >= readout.washout)
    pred = _decide_all(jnp.einsum("tf,irfo->irto", z, fits), task, readout)       # (rows, R, D, T)
    pred = pred.reshape(fits.shape[0], -1, len(cls))
    wrong = ((pred != cls[None, None, :]) & scored[None, None, :]).sum(-1).astype(jnp.int32)
    return wrong, scored.sum().astype(jnp.int32)


def choose(inner_err: jax.Array, outer_stats: FoldStatistics, *, task: Task, readout: Readout, vectorize: bool):
    """Per outer fold the candidate with the least pooled inner error (ties: the later one, i.e.
    the larger ridge): (chosen (k,), its ridge's +-1 fits on the outer training sums (k, F, C))."""
    n_cand = inner_err.shape[-1]
    chosen = n_cand - 1 - jnp.argmin(inner_err[:, ::-1], axis=-1)
    ridge = jnp.asarray(readout.ridges, jnp.float64)[chosen // len(readout.decisions(task))]
    fits = _each(lambda a: solve_readout(a[0].gram, _pm1_cross(a[0]), a[1]), (outer_stats, ridge), vectorize)
    return chosen, fits


def chosen_confusion(z, cls, fold, fits, chosen, *, task: Task, readout: Readout):
    """Counts (k, 2, C, C) [outer fold, train/test, true, predicted] of the samples ``z``, ``cls``
    of a sub-block of outer fold ``fold`` under each outer fold's chosen fit and decision."""
    c, k = task.n_classes, fits.shape[0]
    decision = chosen % len(readout.decisions(task))
    out = jnp.einsum("tf,kfo->kto", z, fits)
    pred = jnp.take_along_axis(_decide_all(out, task, readout), decision[:, None, None], axis=1)[:, 0]   # (k, T)
    cell = jnp.where(cls >= 0, cls * c, c * c)[None, :] + pred
    counts = jax.vmap(lambda i: jnp.bincount(i, length=c * c + c))(cell)[:, :c * c].reshape(k, c, c)
    test = (jnp.arange(k) == fold)[:, None, None]
    return jnp.stack([jnp.where(test, 0, counts), jnp.where(test, counts, 0)], axis=1).astype(jnp.int32)


def _one(res, hyper, u, classes, resets, *, layout: Layout, task: Task, readout: Readout, vectorize: bool):
    """Everything for one (grid point, reservoir) on one harvest held in memory: both readouts'
    confusion counts (``nested_chunked`` computes the same in passes over chunks). The
    sub-blocks, padded to one length (padding: zero states of class -1, which count nowhere),
    are mapped over: a loop written out per sub-block compiled 0.35 s more per sub-block."""
    states, _ = harvest(res, hyper, u, resets=resets)        # resets: flags or lanes (``chunk_resets``)
    all_classes = Task(task.n_classes, reject=False)         # indicators over every class
    sample, splits, folds = layout.padded_blocks()
    w = layout.washout
    s, cls = padded_rows(states, sample), padded_rows(classes, sample, -1)                  # (B, L, N), (B, L)
    heads = jax.vmap(lambda a, c: block_statistics(a[:w], c[:w], all_classes))(s, cls)
    bodies = jax.vmap(lambda a, c: block_statistics(a[w:], c[w:], all_classes))(s, cls)
    paper_readouts, inner_fits, outer_stats = split_fits(heads, bodies, hyper, layout=layout, task=task,
                                                         readout=readout, vectorize=vectorize)

    # the selected readout: +-1 targets. The inner splits are fitted at every ridge and
    # scored with every decision on the sub-block they leave out; then each outer fold is
    # fitted and scored once, with the candidate its inner folds chose.
    def scores(block):
        a, c, rows, fold = block
        wrong, scored = inner_wrong(with_bias(a), c, jnp.arange(c.shape[0]), inner_fits[rows], task=task,
                                    readout=readout)
        return wrong, scored, block_confusion(a, c, fold, paper_readouts, task)

    wrong, scored, paper_conf = jax.lax.map(scores, (s, cls, jnp.asarray(splits), jnp.asarray(folds)))
    k = layout.n_folds
    n_cand = len(readout.ridges) * len(readout.decisions(task))
    split_fold = jnp.asarray(np.array(layout.inner, np.int32)[splits][..., 0].ravel())     # (B (k - 1),)
    inner_err = jnp.zeros((k, n_cand), jnp.int32).at[split_fold].add(wrong.reshape(-1, n_cand))
    inner_n = jnp.zeros((k,), jnp.int32).at[split_fold].add(jnp.repeat(scored, splits.shape[1]))
    chosen, sel_readouts = choose(inner_err, outer_stats, task=task, readout=readout, vectorize=vectorize)
    chosen_conf = jax.lax.map(
        lambda block: chosen_confusion(with_bias(block[0]), block[1], block[2], sel_readouts, chosen, task=task,
                                       readout=readout), (s, cls, jnp.asarray(folds)))
    return (paper_conf.sum(0, dtype=jnp.int32), chosen_conf.sum(0, dtype=jnp.int32), chosen, inner_err, inner_n,
            paper_readouts, sel_readouts)


class NestedResult(NamedTuple):
    """Both readouts' cross-validation, per grid point H, reservoir S and outer fold k."""
    paper_confusion: np.ndarray      # (H, S, k, 2, C, C) [train/test, true, predicted]
    confusion: np.ndarray            # (H, S, k, 2, C, C) of the selected candidate
    chosen: np.ndarray               # (H, S, k) index into ``candidates``
    inner_error: np.ndarray          # (H, S, k, candidates) inner-fold errors (counts)
    inner_samples: np.ndarray        # (H, S, k) samples scored in the inner folds
    paper_readouts: np.ndarray       # (H, S, k, N + 1, n_outputs)
    readouts: np.ndarray             # (H, S, k, N + 1, n_classes) of the selected candidate
    candidates: list                 # [{"ridge", "decision", "threshold"}]
    layout: Layout
    reservoir_chosen: np.ndarray | None = None   # (H, S, k) index into ``reservoir_candidates``
    reservoir_candidates: list | None = None     # per grid point: [{"input_scaling", "leak_rate"}]


@lru_cache(maxsize=32)
def _program(mesh, layout: Layout, task: Task, readout: Readout, vectorize: bool):
    fn = partial(_one, layout=layout, task=task, readout=readout, vectorize=vectorize)

    def batch(res, grid, u, classes, resets):
        # grid points one after another: vmapped, the inner fits of every point would be in
        # memory at once (points x seeds x inner splits x ridges x (N + 1)^2 float64)
        return _each(lambda h: _each(lambda r: fn(r, h, u, classes, resets), res, vectorize), grid, False)

    s, r, hs = jax.sharding.PartitionSpec("seeds"), jax.sharding.PartitionSpec(), \
        jax.sharding.PartitionSpec(None, "seeds")
    return jax.jit(jax.shard_map(batch, mesh=mesh, in_specs=(s, r, r, r, r), out_specs=(hs,) * 7,
                                 check_vma=False))


def _expand(grid: Hyperparameters, readout: Readout) -> tuple[Hyperparameters, list, list, list]:
    """The harvested points: per grid point its reservoir candidates, then (when they do not
    hold it) the point itself for the paper's readout. Returns (points, rows of each grid
    point's candidates' indices, index of each grid point's own values, each grid point's
    candidates)."""
    fields = Hyperparameters._fields
    values = [np.asarray(v, np.float32) for v in grid]
    points, rows, own, candidates = [], [], [], []
    for h in range(len(values[0])):
        point = Hyperparameters(*(float(v[h]) for v in values))
        cands = readout.reservoir_candidates(point)
        candidates.append(cands)
        idx = []
        for c in cands:
            idx.append(len(points))
            points.append(point._replace(**c))
        key = lambda q: (np.float32(q.input_scaling), np.float32(q.leak_rate))   # noqa: E731
        same = [i for i in idx if key(points[i]) == key(point)]
        if same:
            own.append(same[0])
        else:
            own.append(len(points))
            points.append(point)
        rows.append(idx)
    stacked = Hyperparameters(*(jnp.asarray(np.array([getattr(p, f) for p in points], np.float32))
                                for f in fields))
    return stacked, rows, own, candidates


def nested_cross_validate(reservoirs: Reservoir, hyper: Hyperparameters, inputs: np.ndarray,
                          classes: np.ndarray, task: Task, n_folds: int, readout: Readout = Readout(),
                          vectorize: bool | None = None, starts: tuple[int, ...] = (0,), chunk: int = CHUNK,
                          progress: Callable[[float], None] | None = None,
                          seeds_at_once: int | None = None) -> NestedResult:
    """Cross-validates the paper's readout and the nested-selected one (one harvest in
    memory, or three passes over chunks for a sequence longer than ``chunk``).

    Args:
      reservoirs: S reservoirs (leading seed axis); hyper: scalars or (H,) grid leaves (their
        ridge is the paper readout's; the selected readout's ridge comes from ``readout``, and
        so do its input scaling and leak rate when ``readout`` gives candidates for them).
      inputs: (T, n_inputs); classes: (T,) int in [-1, n_classes), -1 = unknown (ignored).
      n_folds: outer folds; readout: the candidates and the inner layout.
      starts: where each trajectory of a concatenation starts (its state starts from zero);
        with at least ``n_folds`` trajectories the outer folds hold whole trajectories
        (:func:`grouped_bounds`).
      chunk: a sequence of at most ``chunk`` samples is harvested at once, in one compiled
        call (memory grows with T x neurons per reservoir in flight); a longer one in three
        passes over chunks of that size (``nested_chunked``: memory bounded by the chunk).
      progress: called with a number of samples as the work proceeds (the calls add up to T).
      seeds_at_once: reservoirs computed together, split over at most that many devices;
        fewer bound the memory of large reservoirs (each one's sums and fits grow as
        neurons^2) at the cost of parallelism. None: all of them, or on a device that states
        its memory limit (a GPU) as many as fit it (``memory.fitting_group``; a sequence
        longer than ``chunk``: all). Each reservoir's arithmetic is its own: where the seeds
        are looped over (a CPU) the results do not depend on the groups; vmapped (an
        accelerator), a batch of another size may round the float32 harvest differently in
        its last bits (the same device and memory give the same groups, so the same bits).
    """
    if chunk < 1:
        raise ReservoirConfigError(f"chunk = {chunk!r}: must be >= 1")
    if seeds_at_once is not None and seeds_at_once < 1:
        raise ReservoirConfigError(f"seeds_at_once = {seeds_at_once!r}: must be >= 1")
    inputs, classes = check_inputs(reservoirs, inputs, classes, task)
    readout.validate(task)
    bounds = grouped_bounds(len(classes), n_folds, starts)
    layout = make_layout(len(classes), n_folds, readout.inner_folds, readout.washout, bounds)
    grid = as_grid(hyper)
    points, rows, own, res_candidates = _expand(grid, readout)
    n_seeds = reservoirs.w_unit.shape[0]
    vectorize = default_vectorize() if vectorize is None else vectorize
    in_memory = len(classes) <= chunk

    n = len(classes)
    resets = chunk_resets(n, starts, [(0, n)], n)[0] if in_memory else None     # planned once, for every group

    def args():                     # under x64: the classes are int64
        return points, jnp.asarray(inputs), jnp.asarray(classes), resets

    def group_of(first: int, size: int):
        mesh = seed_mesh(size)      # a group never padded beyond its size
        return mesh, *shard_seeds(jax.tree.map(lambda x: x[first:first + size], reservoirs), mesh)

    group, compiled = n_seeds if seeds_at_once is None else min(seeds_at_once, n_seeds), None
    budget = device_budget() if seeds_at_once is None and in_memory else None
    if budget is not None:          # as many reservoirs at once as the device's memory holds

        def compile_for(size: int):
            mesh, part, _ = group_of(0, size)
            with jax.enable_x64(True):
                return _program(mesh, layout, task, readout, vectorize).lower(part, *args()).compile()

        group, compiled = fitting_group(compile_for, n_seeds, budget,
                                        f"neurons = {reservoirs.w_unit.shape[-1]} on {len(classes)} samples")
    outs = []
    for first in range(0, n_seeds, group):
        size = min(group, n_seeds - first)
        mesh, part, n_part = group_of(first, size)
        with jax.enable_x64(True):
            if in_memory:
                program = compiled if compiled is not None and size == group else \
                    _program(mesh, layout, task, readout, vectorize)
                out = program(part, *args())
                if progress:
                    progress(len(classes) * n_part / n_seeds)
            else:
                from .nested_chunked import chunked_nested
                share = None if progress is None else (lambda m: progress(m * n_part / n_seeds))
                out = chunked_nested(mesh, part, points, inputs, classes, starts, layout, task, readout,
                                     vectorize, chunk, share)
        outs.append([np.asarray(x)[:, :n_part] for x in out])
    paper_conf, conf, chosen, inner_err, inner_n, paper_w, sel_w = (np.concatenate(x, axis=1) for x in zip(*outs))
    # per grid point, (seed, fold): the reservoir candidate whose chosen readout candidate has
    # the least pooled inner error (ties: the earlier candidate)
    best = np.take_along_axis(inner_err, chosen[..., None], axis=-1)[..., 0]       # (P, S, k)
    picks = np.stack([np.argmin(best[r], axis=0) for r in rows])                    # (H, S, k)
    index = np.stack([np.asarray(r)[p] for r, p in zip(rows, picks)])              # (H, S, k) -> P

    def gather(x):
        s_idx, k_idx = np.meshgrid(np.arange(x.shape[1]), np.arange(x.shape[2]), indexing="ij")
        return x[index, s_idx[None], k_idx[None]]

    own = np.asarray(own)
    weights = reservoirs.w_unit.shape[-1] + 1
    paper_train = len(classes) - max(np.diff(bounds))
    chosen_h = gather(chosen)
    if not warn_underdetermined(paper_train, weights, np.asarray(grid.ridge)):
        chosen_ridges = np.asarray([c["ridge"] for c in readout.candidates(task)])[chosen_h]
        warn_underdetermined(paper_train - layout.washout * layout.n_blocks, weights, chosen_ridges)
    return NestedResult(paper_conf[own].astype(np.int64), gather(conf).astype(np.int64), chosen_h,
                        gather(inner_err), gather(inner_n), paper_w[own], gather(sel_w),
                        readout.candidates(task), layout, picks, res_candidates)


def selected_point(result: NestedResult, hyper: Hyperparameters, point: int, seed: int, fold: int
                   ) -> Hyperparameters:
    """The hyperparameters (scalars) that (``seed``, ``fold``) of grid ``point`` was scored with."""
    grid = as_grid(hyper)
    base = Hyperparameters(*(float(np.asarray(v)[point]) for v in grid))
    if result.reservoir_chosen is None:
        return base
    return base._replace(**result.reservoir_candidates[point][int(result.reservoir_chosen[point, seed, fold])])


def group_seeds(points) -> dict:
    """Reservoir indices by their (scalar) hyperparameters, in order of first appearance:
    the reservoirs of one group are harvested together (one compiled program)."""
    out: dict = {}
    for s, point in enumerate(points):
        out.setdefault(point, []).append(s)
    return out


def fold_outputs(result: NestedResult, reservoirs: Reservoir, hyper: Hyperparameters, inputs: np.ndarray,
                 task: Task, point: int, fold: int, starts: tuple[int, ...] = (0,)) -> tuple[np.ndarray, np.ndarray]:
    """Outputs (S, T, n_classes) and classes (S, T) of outer fold ``fold``'s selected readouts
    (each reservoir at the hyperparameters and decision it chose) over all of ``inputs``."""
    from .crossval import predict

    n_seeds = result.readouts.shape[1]
    out = np.zeros((n_seeds, len(inputs), result.readouts.shape[-1]), np.float64)
    points = [selected_point(result, hyper, point, s, fold) for s in range(n_seeds)]
    for h, seeds in group_seeds(points).items():
        picked = jax.tree.map(lambda x: x[np.asarray(seeds)], reservoirs)
        out[seeds], _ = predict(picked, h, inputs, result.readouts[point, seeds, fold], Task(task.n_classes, False),
                                starts)
    picks = [result.candidates[int(i)] for i in result.chosen[point, :, fold]]
    classes = np.stack([np.asarray(decide(o, p["decision"], p["threshold"], task)) for o, p in zip(out, picks)])
    return out, classes


def selected_predictions(result: NestedResult, reservoirs: Reservoir, hyper: Hyperparameters,
                         inputs: np.ndarray, task: Task, point: int = 0, starts: tuple[int, ...] = (0,)
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Cross-validated outputs (S, T, n_classes) and classes (S, T) of the selected readout at
    grid point ``point``: each sample scored by its outer fold's readout and decision."""
    bounds = result.layout.bounds()
    parts = [fold_outputs(result, reservoirs, hyper, inputs, task, point, k, starts)
             for k in range(result.layout.n_folds)]
    return (np.concatenate([o[:, a:b] for (o, _), a, b in zip(parts, bounds[:-1], bounds[1:])], axis=1),
            np.concatenate([c[:, a:b] for (_, c), a, b in zip(parts, bounds[:-1], bounds[1:])], axis=1))


def held_out_predictions(result: NestedResult, reservoirs: Reservoir, hyper: Hyperparameters,
                         inputs: np.ndarray, task: Task, point: int = 0, starts: tuple[int, ...] = (0,)
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Classes (k, S, T) that each outer fold's selected readout (with its hyperparameters and
    decision) and each outer fold's paper readout give on other trajectories ``inputs``,
    never seen by any fit: (selected, paper)."""
    from .crossval import predict

    base = Hyperparameters(*(float(np.asarray(v)[point]) for v in as_grid(hyper)))
    selected = np.stack([fold_outputs(result, reservoirs, hyper, inputs, task, point, k, starts)[1]
                         for k in range(result.layout.n_folds)]).astype(np.int64)
    paper = np.stack([predict(reservoirs, base, inputs, result.paper_readouts[point, :, k], task, starts)[1]
                      for k in range(result.layout.n_folds)]).astype(np.int64)
    return selected, paper


def paper_predictions(result: NestedResult, reservoirs: Reservoir, hyper: Hyperparameters,
                      inputs: np.ndarray, task: Task, point: int = 0, starts: tuple[int, ...] = (0,)
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Cross-validated outputs (S, T, n_outputs) and classes (S, T) of the paper's readout."""
    from .crossval import cv_predictions
    return cv_predictions(reservoirs, hyper, inputs, result.paper_readouts[point], task, result.layout.n_folds,
                          starts, result.layout.bounds())


__all__ = ["Readout", "NestedResult", "Layout", "decide", "grouped_bounds", "make_layout", "nested_cross_validate",
           "selected_predictions", "selected_point", "paper_predictions", "held_out_predictions"]
