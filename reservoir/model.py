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
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .chunks import CHUNK, chunk_size, padded, spans
from .config import Architecture, Hyperparameters, ReservoirConfigError
from .crossval import _point, make_reservoirs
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


@jax.jit
def _states(res, hyper, x0, u, resets, length):
    states, _ = harvest(res, hyper, u, x0, resets=resets)
    return states, states[length - 1]


def _harvest_each(res: Reservoir, hyper: Hyperparameters, inputs: np.ndarray, starts):
    """Yields (seed, start, stop, states (size, N)) for every reservoir at its own
    hyperparameters, the sequence in chunks of ``size = chunk_size(T, CHUNK)`` samples
    (``chunks``: the last one padded; its rows beyond ``stop - start`` are padding)."""
    from .nested import group_seeds, resets_of

    resets = resets_of(len(inputs), tuple(starts))
    size = chunk_size(len(inputs), CHUNK)
    parts = [(a, b, jnp.asarray(padded(inputs, a, b, size), jnp.float32),
              None if resets is None else jnp.asarray(padded(np.asarray(resets), a, b, size)))
             for a, b in spans(len(inputs), size)]
    points = [Hyperparameters(*(float(np.asarray(v)[s]) for v in hyper))
              for s in range(len(np.asarray(hyper.spectral_radius)))]
    for point, seeds in group_seeds(points).items():
        h = _point(point)
        for s in seeds:
            r = jax.tree.map(lambda x: x[s], res)
            x = jnp.zeros((r.w_unit.shape[0],), jnp.float32)
            for a, b, u, rs in parts:
                states, x = _states(r, h, x, u, rs, jnp.int32(b - a))
                yield s, a, b, states


def fit_model(key: int, arch: Architecture, hyper: Hyperparameters, inputs: np.ndarray, classes: np.ndarray,
              task: Task, readout: str = "paper", decisions: tuple = (), starts=(0,)) -> Model:
    """Fits each reservoir's readout on all samples (classes -1 left out).

    ``hyper``: (S,) leaves, one point per reservoir (``ridge`` is its fit's); ``decisions``:
    the selected readout's (decision, threshold) per reservoir.
    """
    from .nested import _pm1_cross

    if readout not in ("paper", "selected"):
        raise ReservoirConfigError(f"readout = {readout!r}: must be 'paper' or 'selected'")
    hyper = Hyperparameters(*(np.asarray(v, np.float32).reshape(-1) for v in hyper))
    n_seeds = len(hyper.spectral_radius)
    if readout == "selected" and len(decisions) != n_seeds:
        raise ReservoirConfigError(f"decisions: {len(decisions)} given for {n_seeds} reservoirs")
    inputs = np.asarray(inputs, np.float32)
    res = make_reservoirs(jax.random.PRNGKey(key), n_seeds, inputs.shape[1], arch)
    classes = np.asarray(classes, np.int32)
    size = chunk_size(len(inputs), CHUNK)
    every = Task(task.n_classes, reject=False)
    sums = [None] * n_seeds
    with jax.enable_x64(True):
        for s, a, b, states in _harvest_each(res, hyper, inputs, starts):
            st = block_statistics(states, jnp.asarray(padded(classes, a, b, size, -1)),
                                  task if readout == "paper" else every)
            sums[s] = st if sums[s] is None else add_statistics(sums[s], st)
        readouts = []
        for s, st in enumerate(sums):
            ridge = float(hyper.ridge[s])
            w = fit_sums(st, ridge) if readout == "paper" else \
                solve_readout(st.gram, _pm1_cross(st), ridge)      # +-1 targets, as the nested fits
            readouts.append(np.asarray(w))
    return Model(int(key), inputs.shape[1], arch, task, readout, hyper, np.stack(readouts),
                 tuple((str(d), float(t)) for d, t in decisions))


def predict_model(model: Model, inputs: np.ndarray, starts=(0,)) -> tuple[np.ndarray, np.ndarray]:
    """Outputs (S, T, n_outputs) and classes (S, T) of every reservoir of ``model`` on
    ``inputs`` (each trajectory in ``starts`` from the zero state)."""
    from .nested import decide

    inputs = np.asarray(inputs, np.float32)
    if inputs.ndim != 2 or inputs.shape[1] != model.n_inputs:
        raise ReservoirConfigError(f"inputs of shape {inputs.shape}: the model takes (T, {model.n_inputs})")
    res = model.reservoirs()
    outputs = np.zeros((model.seeds, len(inputs), model.readouts.shape[-1]), np.float32)
    classes = np.zeros((model.seeds, len(inputs)), np.int64)
    with jax.enable_x64(True):
        for s, a, b, states in _harvest_each(res, model.hyper, inputs, starts):
            z = jnp.concatenate([states, jnp.ones_like(states[:, :1])], axis=-1).astype(jnp.float64)
            out = z @ jnp.asarray(model.readouts[s])
            outputs[s, a:b] = np.asarray(out, np.float32)[:b - a]
            if model.readout == "paper":
                cls = winner_take_all(out, model.task)
            else:
                decision, threshold = model.decisions[s]
                cls = decide(out, decision, threshold, model.task)
            classes[s, a:b] = np.asarray(cls)[:b - a]
    return outputs, classes


def selected_model(result, key: int, arch: Architecture, grid: Hyperparameters, inputs: np.ndarray,
                   classes: np.ndarray, task: Task, starts=(0,), point: int = 0) -> Model:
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
    return fit_model(key, arch, hyper, inputs, classes, task, "selected", tuple(decisions), starts)


def paper_model(key: int, arch: Architecture, point: Hyperparameters, seeds: int, inputs: np.ndarray,
                classes: np.ndarray, task: Task, starts=(0,)) -> Model:
    """The paper's readout of ``seeds`` reservoirs at one hyperparameter point, fitted on all samples."""
    hyper = Hyperparameters(*(np.full(seeds, v, np.float32) for v in point))
    return fit_model(key, arch, hyper, inputs, classes, task, "paper", (), starts)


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
