"""Trained baselines (``recurrent``: GRU, LSTM, MLP) cross-validated on the reservoir's folds.

The same outer folds as the reservoir's (``crossval.fold_bounds``: contiguous blocks) and the
same inputs. Within each outer training set the last ``validation`` share of its samples (in
time order) is the inner validation split; every candidate (hidden size x learning rate x
weight decay) is trained on the rest with full-batch AdamW (optax, gradient norm clipped)
on the masked cross-entropy of the whole sequence, and stopped early on the validation
error (the parameters of its best epoch kept; training ends ``patience`` epochs after the
last improvement, or at ``max_epochs``). Per (seed, outer fold) the candidate with the least
validation error is chosen (ties: the earlier candidate, i.e. the smaller network), refitted
from the same initialisation on the whole outer training set for the epochs early stopping
chose, and scored on the outer test fold. No label of a test fold enters a fit or a
choice; its inputs, like the reservoir's, flow through the recurrence (the network runs
over the whole sequence). Inputs are standardised with the outer training set's mean and
standard deviation.

The budget: 32 candidates by default, as many fits as the reservoir's nested selection
scores on its inner folds (8 ridges x 4 input scalings in ``rcnav reproduce``; its decision rules on top are free).
The models are split over the devices (``crossval.seed_mesh``: on a CPU one per core, as
``rcnav train`` asks XLA for); on accelerators they are vmapped, on a CPU each device runs
its models one after another (``crossval.default_vectorize``), each stopping at its own epoch.
"""

from __future__ import annotations

from functools import lru_cache, partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.sharding import PartitionSpec as P

from .config import ReservoirConfigError
from .crossval import _each, check_sequence, default_vectorize, fold_bounds, seed_mesh
from .readout import Task
from .recurrent import KINDS, init_params, logits


class Training(NamedTuple):
    """How a baseline is trained and chosen (static under ``jit``)."""
    hidden: tuple[int, ...] = (32, 64, 128, 256)
    learning_rates: tuple[float, ...] = (1e-3, 3e-3, 1e-2, 3e-2)
    weight_decays: tuple[float, ...] = (0.0, 1e-3)
    max_epochs: int = 400
    patience: int = 40
    validation: float = 0.2      # share of each outer training set held out for early stopping and choice
    clip: float = 1.0            # global gradient-norm clip

    def candidates(self) -> list[dict]:
        """Every (hidden, learning_rate, weight_decay) tried, in choice order (ties: earlier)."""
        return [{"hidden": h, "learning_rate": lr, "weight_decay": wd}
                for h in self.hidden for lr in self.learning_rates for wd in self.weight_decays]

    def validate(self) -> "Training":
        def bad(field, value, rule):
            raise ReservoirConfigError(f"{field} = {value!r}: {rule}")
        if not self.hidden or any(not isinstance(h, (int, np.integer)) or h < 1 for h in self.hidden):
            bad("hidden", self.hidden, "must be a non-empty tuple of integers >= 1")
        if not self.learning_rates or any(not (np.isfinite(v) and v > 0) for v in self.learning_rates):
            bad("learning_rates", self.learning_rates, "must be a non-empty tuple of finite values > 0")
        if not self.weight_decays or any(not (np.isfinite(v) and v >= 0) for v in self.weight_decays):
            bad("weight_decays", self.weight_decays, "must be a non-empty tuple of finite values >= 0")
        for field in ("max_epochs", "patience"):
            value = getattr(self, field)
            if not isinstance(value, (int, np.integer)) or value < 1:
                bad(field, value, "must be an integer >= 1")
        if not 0.0 < self.validation < 1.0:
            bad("validation", self.validation, "must lie in (0, 1)")
        if not (np.isfinite(self.clip) and self.clip > 0):
            bad("clip", self.clip, "must be finite and > 0")
        return self


class BaselineResult(NamedTuple):
    kind: str
    candidates: list[dict]       # Training.candidates()
    confusion: np.ndarray        # (S, k, 2, C, C) [seed, outer fold, train/test, true, predicted]
    chosen: np.ndarray           # (S, k) index into candidates
    epochs: np.ndarray           # (S, k) epochs of the chosen candidate (early stopping)
    validation_error: np.ndarray  # (S, k, G) each candidate's best validation error
    predicted: np.ndarray        # (S, T) each sample predicted by its test fold's model (-1: unknown class)


class _Masks(NamedTuple):        # per outer fold, (k, T) float32 weights and (k, n_inputs) statistics
    fit: np.ndarray              # training samples minus the validation split
    validation: np.ndarray
    train: np.ndarray            # the whole outer training set (the refit)
    test: np.ndarray
    mean: np.ndarray
    scale: np.ndarray


def fold_masks(inputs: np.ndarray, classes: np.ndarray, n_folds: int, validation: float) -> _Masks:
    """The outer folds (``fold_bounds``), each training set's validation split (its last
    ``validation`` share of known samples in time order) and its input statistics."""
    n = len(classes)
    bounds = fold_bounds(n, n_folds)
    known = classes >= 0
    fit, val, train, test, mean, scale = [], [], [], [], [], []
    for k in range(n_folds):
        in_test = np.zeros(n, bool)
        in_test[bounds[k]:bounds[k + 1]] = True
        tr = known & ~in_test
        idx = np.flatnonzero(tr)
        n_val = int(round(validation * len(idx)))
        if n_val < 1 or n_val >= len(idx):
            raise ReservoirConfigError(f"validation = {validation!r}: leaves {len(idx) - n_val} fit and {n_val} "
                                       f"validation samples of fold {k}'s {len(idx)} training samples")
        v = np.zeros(n, bool)
        v[idx[-n_val:]] = True
        x = inputs[tr].astype(np.float64)
        sd = x.std(axis=0)
        fit.append(tr & ~v), val.append(v), train.append(tr), test.append(in_test & known)
        mean.append(x.mean(axis=0)), scale.append(np.where(sd > 1e-8, sd, 1.0))
    f32 = lambda xs: np.stack(xs).astype(np.float32)   # noqa: E731
    return _Masks(f32(fit), f32(val), f32(train), f32(test), f32(mean), f32(scale))


def _optimizer(clip, learning_rate, weight_decay):
    return optax.chain(optax.clip_by_global_norm(clip),
                       optax.inject_hyperparams(optax.adamw)(learning_rate=learning_rate, weight_decay=weight_decay))


def _loss(params, kind, x, y, restart, weight):
    out = logits(params, kind, x, restart)
    ce = optax.softmax_cross_entropy_with_integer_labels(out, jnp.maximum(y, 0))
    return jnp.sum(ce * weight) / jnp.maximum(jnp.sum(weight), 1.0), out


def _early_stopped(model, *, kind, shape, training, x, y, restart):
    """One candidate trained on its fit weights, stopped on its validation weights.
    Returns (best validation error, epochs of the best parameters)."""
    key, lr, wd, fit, val, mean, scale = model
    xs = (x - mean) / scale
    params = init_params(key, kind, *shape)
    opt = _optimizer(training.clip, lr, wd)
    grad = jax.value_and_grad(_loss, has_aux=True)

    def body(carry):
        p, state, best_err, best_epoch, epoch = carry
        (_, out), g = grad(p, kind, xs, y, restart, fit)
        err = jnp.sum((jnp.argmax(out, axis=-1) != y) * val) / jnp.sum(val)   # error of p (epoch updates)
        better = err < best_err
        updates, state = opt.update(g, state, p)
        return (optax.apply_updates(p, updates), state, jnp.where(better, err, best_err),
                jnp.where(better, epoch, best_epoch), epoch + 1)

    def cond(carry):
        _, _, _, best_epoch, epoch = carry
        return (epoch <= training.max_epochs) & (epoch - best_epoch <= training.patience)

    init = (params, opt.init(params), jnp.asarray(jnp.inf, jnp.float32), jnp.asarray(0), jnp.asarray(0))
    _, _, best_err, best_epoch, _ = jax.lax.while_loop(cond, body, init)
    return best_err, best_epoch


def _refit(model, *, kind, shape, training, x, y, restart):
    """One chosen candidate trained from the same initialisation on the whole outer training
    set for its early-stopping epochs; returns its predictions (T,) over the sequence."""
    key, lr, wd, train, epochs, mean, scale = model
    xs = (x - mean) / scale
    params = init_params(key, kind, *shape)
    opt = _optimizer(training.clip, lr, wd)
    grad = jax.grad(lambda p: _loss(p, kind, xs, y, restart, train)[0])

    def body(carry):
        p, state, epoch = carry
        updates, state = opt.update(grad(p), state, p)
        return optax.apply_updates(p, updates), state, epoch + 1

    p, _, _ = jax.lax.while_loop(lambda c: c[2] < epochs, body, (params, opt.init(params), jnp.asarray(0)))
    return jnp.argmax(logits(p, kind, xs, restart), axis=-1).astype(jnp.int32)


@lru_cache(maxsize=32)
def _program(fn, kind, shape, training, vectorize, mesh):
    """``fn`` over a leading axis of models split over the mesh's devices (one after another
    on each CPU device, vmapped on an accelerator)."""
    def run(models, x, y, restart):
        return _each(partial(fn, kind=kind, shape=shape, training=training, x=x, y=y, restart=restart),
                     models, vectorize)
    m, r = P("seeds"), P()
    return jax.jit(jax.shard_map(run, mesh=mesh, in_specs=(m, r, r, r), out_specs=m, check_vma=False))


def _run(models, x, y, restart, *, fn, kind, shape, training, vectorize):
    """The models (a tuple of arrays with a leading model axis) spread over the devices
    round-robin (neighbouring models, often of similar cost, land on different devices),
    padded by repeating the first; the results in the models' order."""
    n = len(models[0])
    mesh = seed_mesh(n)
    n_dev = mesh.devices.size
    total = -(-n // n_dev) * n_dev
    order = (np.arange(total) % n).reshape(-1, n_dev).T.ravel()       # device d: models d, d + n_dev, ...
    out = _program(fn, kind, shape, training, vectorize, mesh)(
        tuple(jnp.asarray(np.asarray(a)[order]) for a in models), x, y, restart)
    back = np.empty(n, np.int64)
    back[order[::-1]] = np.arange(total)[::-1]                          # the first copy of each model
    return jax.tree.map(lambda v: np.asarray(v)[back], out)


def model_keys(key: jax.Array, n_seeds: int, n_folds: int, n_candidates: int) -> jax.Array:
    """(S, k, G) initialisation keys: seed s, outer fold k, candidate g from
    ``fold_in(fold_in(fold_in(key, s), k), g)``, so adding seeds (or a hidden size, last) keeps the
    others' initialisations."""
    def one(s, k, g):
        return jax.random.fold_in(jax.random.fold_in(jax.random.fold_in(key, s), k), g)
    s, k, g = np.meshgrid(np.arange(n_seeds), np.arange(n_folds), np.arange(n_candidates), indexing="ij")
    return jax.vmap(one)(jnp.asarray(s.ravel()), jnp.asarray(k.ravel()), jnp.asarray(g.ravel())).reshape(
        n_seeds, n_folds, n_candidates, -1)


def cross_validate_trained(key: jax.Array, kind: str, inputs: np.ndarray, classes: np.ndarray, task: Task,
                           n_folds: int, seeds: int, training: Training = Training(), starts=(0,),
                           vectorize: bool | None = None, progress=None) -> BaselineResult:
    """Cross-validates ``seeds`` initialisations of a ``kind`` network (``recurrent.KINDS``)
    on the outer folds of the reservoir (see the module doc).

    Args:
      inputs: (T, n_inputs); classes: (T,) int, -1 = unknown (never fitted nor scored).
      task: the classes (``Task.n_classes``; for events class 0 is "no event", one more class
        of the network's softmax, as the reservoir's winner-take-all with a no-event class).
      starts: the sample at which each trajectory starts (the state restarts from zero).
      progress: called with the number of trainings done after each batch of them.
    """
    if kind not in KINDS:
        raise ReservoirConfigError(f"kind = {kind!r}: must be one of {', '.join(KINDS)}")
    if not isinstance(seeds, (int, np.integer)) or seeds < 1:
        raise ReservoirConfigError(f"seeds = {seeds!r}: must be an integer >= 1")
    training.validate()
    vectorize = default_vectorize() if vectorize is None else vectorize
    inputs, classes = check_sequence(inputs, classes, task)
    n, n_inputs = inputs.shape
    masks = fold_masks(inputs, classes, n_folds, training.validation)
    candidates = training.candidates()
    restart = np.zeros(n, bool)
    restart[list(starts)] = True
    x, y, r = jnp.asarray(inputs), jnp.asarray(classes.astype(np.int32)), jnp.asarray(restart)
    keys = model_keys(key, seeds, n_folds, len(candidates))
    val_err = np.zeros((seeds, n_folds, len(candidates)), np.float32)
    best_epochs = np.zeros((seeds, n_folds, len(candidates)), np.int64)
    s_idx, k_idx = (a.ravel() for a in np.meshgrid(np.arange(seeds), np.arange(n_folds), indexing="ij"))
    for hidden in training.hidden:
        group = [g for g, c in enumerate(candidates) if c["hidden"] == hidden]
        g_idx = np.repeat(np.asarray(group), len(s_idx))
        si, ki = np.tile(s_idx, len(group)), np.tile(k_idx, len(group))
        cand = [candidates[g] for g in g_idx]
        models = (keys[si, ki, g_idx], jnp.asarray([c["learning_rate"] for c in cand], jnp.float32),
                  jnp.asarray([c["weight_decay"] for c in cand], jnp.float32),
                  masks.fit[ki], masks.validation[ki], masks.mean[ki], masks.scale[ki])
        err, ep = _run(models, x, y, r, fn=_early_stopped, kind=kind, shape=(n_inputs, hidden, task.n_classes),
                       training=training, vectorize=vectorize)
        val_err[si, ki, g_idx], best_epochs[si, ki, g_idx] = np.asarray(err), np.asarray(ep)
        if progress is not None:
            progress(len(g_idx))
    chosen = np.argmin(val_err, axis=-1)           # the first of equal errors: the smaller network
    epochs = np.take_along_axis(best_epochs, chosen[..., None], -1)[..., 0]
    predicted_by_fold = np.zeros((seeds, n_folds, n), np.int32)
    for hidden in training.hidden:
        pick = np.asarray([candidates[g]["hidden"] == hidden for g in chosen.ravel()]).reshape(chosen.shape)
        si, ki = np.nonzero(pick)
        if not len(si):
            continue
        cand = [candidates[g] for g in chosen[si, ki]]
        models = (keys[si, ki, chosen[si, ki]], jnp.asarray([c["learning_rate"] for c in cand], jnp.float32),
                  jnp.asarray([c["weight_decay"] for c in cand], jnp.float32), masks.train[ki],
                  jnp.asarray(epochs[si, ki]), masks.mean[ki], masks.scale[ki])
        predicted_by_fold[si, ki] = np.asarray(_run(models, x, y, r, fn=_refit, kind=kind,
                                                    shape=(n_inputs, hidden, task.n_classes),
                                                    training=training, vectorize=vectorize))
        if progress is not None:
            progress(len(si))
    confusion = fold_confusion(predicted_by_fold, classes, masks, task.n_classes)
    test = masks.test.astype(bool)                                    # (k, T), disjoint
    predicted = np.where(classes >= 0, np.einsum("skt,kt->st", predicted_by_fold, test.astype(np.int32)), -1)
    return BaselineResult(kind, candidates, confusion, chosen, epochs, val_err, predicted.astype(np.int32))


def fold_confusion(predicted_by_fold: np.ndarray, classes: np.ndarray, masks: _Masks, n_classes: int) -> np.ndarray:
    """(S, k, 2, C, C) counts [train/test, true, predicted] of each fold's model on its outer
    training and test samples."""
    seeds, n_folds, _ = predicted_by_fold.shape
    out = np.zeros((seeds, n_folds, 2, n_classes, n_classes), np.int64)
    for k in range(n_folds):
        for split, mask in enumerate((masks.train[k], masks.test[k])):
            t = np.flatnonzero(mask)
            for s in range(seeds):
                np.add.at(out[s, k, split], (classes[t], predicted_by_fold[s, k, t]), 1)
    return out
