"""A trained readout as a value and a file: the reservoirs' key, their hyperparameters and
readouts, applied to new data.

A :class:`Model` holds S reservoirs (rebuilt from ``key``: ``make_reservoirs(PRNGKey(key),
S, n_inputs, arch)``), each with its own hyperparameters and a readout fitted on all the
training samples, and the rule that turns outputs into classes:

- ``paper``: fisher targets (eq. 4), the given ridge, winner-take-all with "no event" when
  every output is negative (the paper's exact method);
- ``selected``: +-1 targets over every class, each reservoir with the ridge, event decision
  and input scaling its outer folds chose most often in the nested cross-validation
  (``nested.NestedResult``; ties: the earliest outer fold's choice).

:func:`save_model` writes one ``.npz`` (the readouts and hyperparameters as arrays, the rest
as JSON in it); :func:`load_model` reads it back and refuses a file that is not one.
"""

from __future__ import annotations

import json
from collections import Counter
from functools import partial
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .chunks import CHUNK, chunk_size, padded, spans
from .config import Architecture, Hyperparameters, ReservoirConfigError
from .crossval import _each, _point, default_vectorize, make_reservoirs
from .network import Reservoir, harvest
from .readout import Task, add_statistics, block_statistics, fit_sums, solve_readout, winner_take_all

FORMAT = "rcnav-model-1"


class Model(NamedTuple):
    key: int                     # the reservoirs come from jax.random.PRNGKey(key)
    n_inputs: int
    arch: Architecture
    task: Task
    readout: str                 # "paper" or "selected"
    hyper: Hyperparameters       # (S,) leaves: each reservoir's values (ridge: its fit's)
    readouts: np.ndarray         # (S, N + 1, n_outputs) float64
    decisions: tuple = ()        # selected: per reservoir (decision, threshold)

    @property
    def seeds(self) -> int:
        return int(self.readouts.shape[0])

    def reservoirs(self) -> Reservoir:
        return make_reservoirs(jax.random.PRNGKey(self.key), self.seeds, self.n_inputs, self.arch)


@partial(jax.jit, static_argnames=("task", "vectorize"))
def _sums(res, hyper, x0, u, classes, resets, length, task, vectorize):
    """A chunk's normal-equation sums of a group of reservoirs at one hyperparameter point,
    and each one's state at the chunk's last sample."""
    def one(rx):
        states, _ = harvest(rx[0], hyper, u, rx[1], resets=resets)
        return states[length - 1], block_statistics(states, classes, task)
    return _each(one, (res, x0), vectorize)


@partial(jax.jit, static_argnames=("vectorize",))
def _outputs(res, hyper, x0, u, readouts, resets, length, vectorize):
    """A chunk's readout outputs (float64) of a group of reservoirs, each with its readout."""
    def one(rxw):
        states, _ = harvest(rxw[0], hyper, u, rxw[1], resets=resets)
        z = jnp.concatenate([states, jnp.ones_like(states[:, :1])], axis=-1).astype(jnp.float64)
        return states[length - 1], z @ rxw[2]
    return _each(one, (res, x0, readouts), vectorize)


@partial(jax.jit, static_argnames=("paper", "vectorize"))
def _fits(sums, ridge, paper: bool, vectorize: bool):
    """The readouts of a group's sums: fisher targets (the paper's) or +-1 targets over every
    class (the selected readout's, as the nested fits)."""
    from .nested import _pm1_cross

    solve = (lambda st: fit_sums(st, ridge)) if paper else (lambda st: solve_readout(st.gram, _pm1_cross(st), ridge))
    return _each(solve, sums, vectorize)


def _groups(res: Reservoir, hyper: Hyperparameters, inputs: np.ndarray, starts, chunk: int,
            seeds_at_once: int | None = None):
    """Yields (seeds, their reservoirs, their point, chunks) per group of reservoirs that share
    hyperparameters, at most ``seeds_at_once`` of them (harvested together: vmapped on
    accelerators, ``crossval._each``; fewer bound the memory of large reservoirs); chunks:
    (start, stop, inputs, resets) of ``chunk_size(T, chunk)`` samples (``chunks``: the last
    one padded), their trajectories side by side (``nested.chunk_resets``)."""
    from .nested import chunk_resets, group_seeds

    size = chunk_size(len(inputs), chunk)
    cut = spans(len(inputs), size)
    parts = [(a, b, jnp.asarray(padded(inputs, a, b, size), jnp.float32), rs)
             for (a, b), rs in zip(cut, chunk_resets(len(inputs), tuple(starts), cut, size))]
    points = [Hyperparameters(*(float(np.asarray(v)[s]) for v in hyper))
              for s in range(len(np.asarray(hyper.spectral_radius)))]
    for point, same in group_seeds(points).items():
        step = len(same) if seeds_at_once is None else seeds_at_once
        for first in range(0, len(same), step):
            seeds = np.asarray(same[first:first + step])
            yield seeds, jax.tree.map(lambda x: x[seeds], res), _point(point), parts


def fit_model(key: int, arch: Architecture, hyper: Hyperparameters, inputs: np.ndarray, classes: np.ndarray,
              task: Task, readout: str = "paper", decisions: tuple = (), starts=(0,), chunk: int = CHUNK,
              seeds_at_once: int | None = None) -> Model:
    """Fits each reservoir's readout on all samples (classes -1 left out).

    ``hyper``: (S,) leaves, one point per reservoir (``ridge`` is its fit's); ``decisions``:
    the selected readout's (decision, threshold) per reservoir; ``chunk``: samples harvested
    at once; ``seeds_at_once``: reservoirs harvested together (default: all those of a point,
    vmapped on accelerators, one after another on a CPU). Memory grows with chunk x
    reservoirs at once x neurons; fewer at once give the same readouts on a CPU, and on an
    accelerator the same to the float32 rounding of a vmapped batch of another size. Each
    chunk's sums are added inside its compiled program.
    """
    if readout not in ("paper", "selected"):
        raise ReservoirConfigError(f"readout = {readout!r}: must be 'paper' or 'selected'")
    if chunk < 1:
        raise ReservoirConfigError(f"chunk = {chunk!r}: must be >= 1")
    if seeds_at_once is not None and seeds_at_once < 1:
        raise ReservoirConfigError(f"seeds_at_once = {seeds_at_once!r}: must be >= 1")
    hyper = Hyperparameters(*(np.asarray(v, np.float32).reshape(-1) for v in hyper))
    n_seeds = len(hyper.spectral_radius)
    if readout == "selected" and len(decisions) != n_seeds:
        raise ReservoirConfigError(f"decisions: {len(decisions)} given for {n_seeds} reservoirs")
    inputs = np.asarray(inputs, np.float32)
    res = make_reservoirs(jax.random.PRNGKey(key), n_seeds, inputs.shape[1], arch)
    classes = np.asarray(classes, np.int32)
    fit_task = task if readout == "paper" else Task(task.n_classes, reject=False)
    size, vectorize = chunk_size(len(inputs), chunk), default_vectorize()
    readouts = [None] * n_seeds
    with jax.enable_x64(True):
        for seeds, r, h, parts in _groups(res, hyper, inputs, starts, chunk, seeds_at_once):
            x, sums = jnp.zeros((len(seeds), arch.n_neurons), jnp.float32), None
            for a, b, u, rs in parts:
                x, st = _sums(r, h, x, u, jnp.asarray(padded(classes, a, b, size, -1)), rs, jnp.int32(b - a),
                              fit_task, vectorize)
                sums = st if sums is None else add_statistics(sums, st)
            for s, w in zip(seeds, np.asarray(_fits(sums, jnp.float64(h.ridge), readout == "paper", vectorize))):
                readouts[s] = w
    return Model(int(key), inputs.shape[1], arch, task, readout, hyper, np.stack(readouts),
                 tuple((str(d), float(t)) for d, t in decisions))


def predict_model(model: Model, inputs: np.ndarray, starts=(0,), chunk: int = CHUNK,
                  seeds_at_once: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Outputs (S, T, n_outputs) and classes (S, T) of every reservoir of ``model`` on
    ``inputs`` (each trajectory in ``starts`` from the zero state; ``chunk`` samples and at
    most ``seeds_at_once`` reservoirs at once, as ``fit_model``)."""
    from .nested import decide

    inputs = np.asarray(inputs, np.float32)
    if inputs.ndim != 2 or inputs.shape[1] != model.n_inputs:
        raise ReservoirConfigError(f"inputs of shape {inputs.shape}: the model takes (T, {model.n_inputs})")
    res = model.reservoirs()
    outputs = np.zeros((model.seeds, len(inputs), model.readouts.shape[-1]), np.float32)
    classes = np.zeros((model.seeds, len(inputs)), np.int64)
    with jax.enable_x64(True):
        for seeds, r, h, parts in _groups(res, model.hyper, inputs, starts, chunk, seeds_at_once):
            x, w = jnp.zeros((len(seeds), model.arch.n_neurons), jnp.float32), jnp.asarray(model.readouts[seeds])
            for a, b, u, rs in parts:
                x, out = _outputs(r, h, x, u, w, rs, jnp.int32(b - a), default_vectorize())
                for s, o in zip(seeds, out):
                    outputs[s, a:b] = np.asarray(o, np.float32)[:b - a]
                    if model.readout == "paper":
                        cls = winner_take_all(o, model.task)
                    else:
                        decision, threshold = model.decisions[s]
                        cls = decide(o, decision, threshold, model.task)
                    classes[s, a:b] = np.asarray(cls)[:b - a]
    return outputs, classes


def selected_model(result, key: int, arch: Architecture, grid: Hyperparameters, inputs: np.ndarray,
                   classes: np.ndarray, task: Task, starts=(0,), point: int = 0, chunk: int = CHUNK,
                   seeds_at_once: int | None = None) -> Model:
    """The selected readout of a nested cross-validation (``nested.NestedResult``) refitted on
    all samples: per reservoir the candidate (ridge, decision, input scaling, leak) its outer
    folds chose most often."""
    from .nested import selected_point

    n_seeds, n_folds = result.chosen.shape[1], result.chosen.shape[2]
    points, decisions = [], []
    for s in range(n_seeds):
        choices = [(int(result.chosen[point, s, k]), selected_point(result, grid, point, s, k))
                   for k in range(n_folds)]
        votes = Counter(choices)
        cand, h = max(choices, key=lambda c: votes[c])        # the first of the most frequent
        pick = result.candidates[cand]
        points.append(h._replace(ridge=pick["ridge"]))
        decisions.append((pick["decision"], pick["threshold"]))
    hyper = Hyperparameters(*(np.array([getattr(p, f) for p in points], np.float32) for f in Hyperparameters._fields))
    return fit_model(key, arch, hyper, inputs, classes, task, "selected", tuple(decisions), starts, chunk,
                     seeds_at_once)


def paper_model(key: int, arch: Architecture, point: Hyperparameters, seeds: int, inputs: np.ndarray,
                classes: np.ndarray, task: Task, starts=(0,), chunk: int = CHUNK) -> Model:
    """The paper's readout of ``seeds`` reservoirs at one hyperparameter point, fitted on all samples."""
    hyper = Hyperparameters(*(np.full(seeds, v, np.float32) for v in point))
    return fit_model(key, arch, hyper, inputs, classes, task, "paper", (), starts, chunk)


def save_model(path: str | Path, model: Model) -> Path:
    """Writes ``model`` to ``path`` (.npz), atomically."""
    import io
    import os

    path = Path(path)
    meta = {"format": FORMAT, "key": model.key, "n_inputs": model.n_inputs, "arch": model.arch._asdict(),
            "task": model.task._asdict(), "readout": model.readout, "decisions": [list(d) for d in model.decisions]}
    buf = io.BytesIO()
    np.savez_compressed(buf, meta=np.array(json.dumps(meta)), readouts=model.readouts,
                        **{f"hyper_{f}": np.asarray(v, np.float32) for f, v in model.hyper._asdict().items()})
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(buf.getvalue())
    os.replace(tmp, path)
    return path


def load_model(path: str | Path) -> Model:
    """The model saved at ``path`` by :func:`save_model`."""
    try:
        with np.load(path, allow_pickle=False) as f:
            meta = json.loads(str(f["meta"]))
            if meta.get("format") != FORMAT:
                raise ValueError(f"format {meta.get('format')!r}")
            hyper = Hyperparameters(*(f[f"hyper_{name}"] for name in Hyperparameters._fields))
            readouts = f["readouts"]
    except (OSError, KeyError, ValueError, json.JSONDecodeError) as exc:
        raise ReservoirConfigError(f"model {str(path)!r}: not an rcnav model file ({exc})") from None
    return Model(int(meta["key"]), int(meta["n_inputs"]), Architecture(**meta["arch"]), Task(**meta["task"]),
                 meta["readout"], hyper, readouts, tuple((d, float(t)) for d, t in meta["decisions"]))


__all__ = ["Model", "fit_model", "predict_model", "selected_model", "paper_model", "save_model", "load_model"]
