"""The linear readout (eqs. 2-3) on fisher-relabelled targets (eq. 4), and winner-take-all.

Readouts are fitted from normal equations. The states' Gram matrix is badly
conditioned (condition numbers near 1e8, smallest eigenvalues about 1e-6 of the mean
diagonal), and float32 sums of its products are not even positive semi-definite at that
scale (eigenvalues of -4e-6 of the mean diagonal were seen). So the float32 states are
promoted to float64, where their products are exact, and every sum and the solve are
float64 (callers trace these functions under ``jax.enable_x64(True)``; see
``crossval``). The solve is a Cholesky factorisation with a jitter of ``JITTER`` times
the mean diagonal (against smallest eigenvalues near 1e-6 of it, this moves
predictions by about 1e-7 relative); a singular Gram matrix (fewer training samples
than features, a neuron that never moves) makes that factorisation fail, and it is
then redone with ``FALLBACK_JITTER``. The tests compare predictions with
``numpy.linalg.lstsq``.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np
import jax
import jax.numpy as jnp

JITTER = 1e-13          # times the mean diagonal, always added
FALLBACK_JITTER = 1e-8  # when the factorisation with JITTER fails (a singular Gram matrix)


class UnderdeterminedWarning(UserWarning):
    """A readout fitted without regularisation on fewer than two samples per weight."""


def warn_underdetermined(train_samples: int, weights: int, ridges) -> bool:
    """Warns (one line) when a readout of ``weights`` weights per output is fitted with a
    ridge of 0 on fewer than ``2 * weights`` samples: such a fit (nearly) interpolates its
    training data, train error near 0 and test error near chance. Returns whether it warned."""
    if train_samples >= 2 * weights or not np.any(np.asarray(ridges) == 0):
        return False
    warnings.warn(f"readout fitted without regularisation on {train_samples} samples for {weights} weights "
                  f"per output (fewer than 2 per weight): expect train error near 0 and test error near "
                  f"chance; give a ridge > 0 or more data", UnderdeterminedWarning, stacklevel=3)
    return True


class Task(NamedTuple):
    """What the outputs mean (static under ``jit``).

    detection (``reject=True``): classes 0 .. n_classes - 1 with 0 = "no event"; one output
    per event class 1 .. n_classes - 1; no winner when every output is negative.
    classification (``reject=False``): one output per class, always one winner.
    """
    n_classes: int
    reject: bool

    @property
    def n_outputs(self) -> int:
        return self.n_classes - 1 if self.reject else self.n_classes

    @property
    def first_class(self) -> int:
        return 1 if self.reject else 0


def fisher_relabel(targets: jax.Array) -> jax.Array:
    """Eq. 4 on +-1 targets (T, n_outputs): each line rescaled so that it sums to zero.

    +1 becomes (n+ + n-) / n+, -1 becomes -(n+ + n-) / n-. A line without any +1 (or -1)
    keeps -1 (or +1): there is nothing to balance.
    """
    positive = targets > 0
    n_plus = positive.sum(axis=0)
    n_minus = positive.shape[0] - n_plus
    p, q = fisher_values(n_plus, n_plus + n_minus)
    return jnp.where(positive, p, q)


def fisher_values(n_plus: jax.Array, n: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The fisher target values (positive, negative) of lines with ``n_plus`` of ``n`` positives."""
    n_minus = n - n_plus
    p = jnp.where(n_plus > 0, n / jnp.maximum(n_plus, 1), 1.0)
    q = jnp.where(n_minus > 0, -n / jnp.maximum(n_minus, 1), -1.0)
    return p, q


class FoldStatistics(NamedTuple):
    """Sums over the samples of a block (a fold, or a chunk of one): the normal equations.

    Stacked over folds, every field gains a leading axis (k, ...).
    """
    gram: jax.Array        # (N + 1, N + 1)   sum of z z^T
    positives: jax.Array   # (N + 1, n_outputs) sum of z over the samples of each output's class
    n_plus: jax.Array      # (n_outputs,)      number of samples of each output's class
    n: jax.Array           # ()                number of samples


def output_indicator(classes: jax.Array, task: Task) -> jax.Array:
    """(T, n_outputs) float32: 1 where the sample's class is that output's class."""
    return jax.nn.one_hot(classes - task.first_class, task.n_outputs, dtype=jnp.float32)


def block_statistics(states: jax.Array, classes: jax.Array, task: Task) -> FoldStatistics:
    """Normal-equation sums (float64) of one block of samples; a negative class (unknown
    label, or padding) counts nowhere."""
    known = (classes >= 0).astype(jnp.float64)[:, None]
    z = jnp.concatenate([states.astype(jnp.float64), jnp.ones_like(known)], axis=-1) * known
    indicator = output_indicator(classes, task).astype(jnp.float64) * known
    return FoldStatistics(gram=z.T @ z, positives=z.T @ indicator, n_plus=indicator.sum(axis=0),
                          n=known.sum())


def add_statistics(a: FoldStatistics, b: FoldStatistics) -> FoldStatistics:
    return FoldStatistics(*(x + y for x, y in zip(a, b)))


def solve_readout(gram: jax.Array, cross: jax.Array, ridge) -> jax.Array:
    """W_out (N + 1, n_outputs) minimising ||Z W - Y||^2 + ridge ||W without bias row||^2."""
    size = gram.shape[-1]
    scale = jnp.trace(gram) / size
    penalty = jnp.diag(jnp.asarray(ridge, jnp.float64) * jnp.ones(size).at[-1].set(0.0))

    def solve(jitter):
        factor = jax.scipy.linalg.cho_factor(gram + penalty + jitter * scale * jnp.eye(size))
        return jax.scipy.linalg.cho_solve(factor, cross)

    w = solve(JITTER)
    return jax.lax.cond(jnp.all(jnp.isfinite(w)), lambda: w, lambda: solve(FALLBACK_JITTER))


def fit_sums(stats: FoldStatistics, ridge) -> jax.Array:
    """The readout (N + 1, n_outputs) from the sums of its training samples.

    The fisher targets use the class counts of those samples and enter the normal
    equations linearly: Z^T Y_fish = q sum(z) + (p - q) Z^T 1_class.
    """
    p, q = fisher_values(stats.n_plus, stats.n)
    cross = stats.gram[:, -1:] * q[None, :] + stats.positives * (p - q)[None, :]
    return solve_readout(stats.gram, cross, ridge)


def fit_folds(stats: FoldStatistics, ridge) -> jax.Array:
    """The readout of every fold, trained on the other folds: (k, N + 1, n_outputs).

    Training sums are the totals minus the held-out fold.
    """
    def one(k):
        return fit_sums(jax.tree.map(lambda x: x.sum(0) - x[k], stats), ridge)

    return jax.lax.map(one, jnp.arange(stats.gram.shape[0]))


def winner_take_all(outputs: jax.Array, task: Task) -> jax.Array:
    """Predicted class of each row of outputs (..., n_outputs).

    detection: the most active output's class, or 0 ("no event") if all outputs are negative;
    classification: always the most active output's class.
    """
    best = jnp.argmax(outputs, axis=-1).astype(jnp.int32) + task.first_class
    if task.reject:
        return jnp.where(jnp.max(outputs, axis=-1) < 0, 0, best)
    return best


def block_confusion(states: jax.Array, classes: jax.Array, fold, readouts: jax.Array,
                    task: Task) -> jax.Array:
    """Counts (k, 2, n_classes, n_classes) [readout, train/test, true, predicted] of a block
    of fold ``fold``: for readout ``j`` the block is test data if ``j == fold``, else training
    data. Samples of negative class count nowhere.
    """
    z = jnp.concatenate([states, jnp.ones_like(states[:, :1])], axis=-1).astype(jnp.float64)
    n_folds = readouts.shape[0]
    predicted = winner_take_all(jnp.einsum("tf,kfo->kto", z, readouts), task)      # (k, T)
    c = task.n_classes
    cell = jnp.where(classes >= 0, classes * c, c * c)[None, :] + predicted          # (k, T)
    counts = jax.vmap(lambda i: jnp.bincount(i, length=c * c + c))(cell)[:, :c * c]
    test = (jnp.arange(n_folds) == fold)[:, None, None, None]
    counts = counts.reshape(n_folds, 1, c, c).astype(jnp.int32)
    return jnp.concatenate([jnp.where(test, 0, counts), jnp.where(test, counts, 0)], axis=1)
