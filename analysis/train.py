"""Training reservoirs on a store, or on several: ``rcnav train``.

The store's ``resampled`` inputs feed S reservoirs from one key; the labels of the task
(``event`` for ``events``, ``location`` for ``location``) are cross-validated over k
contiguous folds. Several stores are trajectories (``load_trajectories``): concatenated,
the reservoir restarted from zero at each, the first samples of each washed out, the folds
made of whole trajectories when there are enough; held-out stores are scored apart by each
fold's models. Written to the output folder:

- ``errors.csv``: one row per (grid point, seed, fold, split): the error and, for events,
  the error of always answering "no event", hit and false-alarm rates, and the samples;
- ``summary.json`` / ``summary.csv``: per grid point, mean and standard deviation over
  seeds of the train and test errors (a seed's error pools its k folds: every sample is
  tested once), and of the detection rates;
- ``confusion.npz``: the counts [grid point, seed, fold, train/test, true, predicted]
  (``confusion`` of the reported readout; with ``readout = "nested"`` also
  ``paper_confusion``, the paper's exact readout on the same folds);
- ``selection.csv`` (nested readout): per grid point, seed and outer fold the chosen ridge,
  decision and (with ``select_input_scaling``) input scaling, chosen on the training folds
  only, and its inner-fold error;
- ``predictions.npz``: seed 0's cross-validated class and outputs per sample at the first
  grid point (``rcnav render --predictions`` draws them), and ``starts``: where each store
  of the concatenation begins;
- with held-out stores, ``summary.json`` ``held_out`` (their test error, both readouts) and
  ``confusion.npz`` ``held_out_selected_confusion`` / ``held_out_paper_confusion`` (S, k, C, C).

Readouts: ``nested`` (the default) reports rcnav's selected readout (+-1 targets; ridge and,
for events, the decision chosen by nested cross-validation, ``reservoir.nested``) with the
paper's exact readout beside it; ``paper`` runs the paper's method alone (fisher targets,
the given ridge grid, "no event" when every output is negative).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from rcnav.reservoir.config import Architecture, Hyperparameters
from rcnav.kinds import Readout, Task, values
from rcnav.errors import RcnavError

TASKS = {"events": "event", "location": "location"}
READOUTS = values(Readout)


class TrainError(RcnavError, ValueError):
    """Bad input to training; the message names the option or store and the value."""


MAX_SEEDS = 10_000       # reservoirs trained at once (each holds its own weights and Gram matrix)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    task: Task = "events"
    seeds: int = 30
    folds: int = 3
    key: int = 0                         # the reservoirs come from jax.random.PRNGKey(key)
    neurons: int = Architecture().n_neurons
    # grids of hyperparameter values; the defaults are the paper's (reservoir.config)
    spectral_radius: tuple[float, ...] = (Hyperparameters().spectral_radius,)
    input_scaling: tuple[float, ...] = (Hyperparameters().input_scaling,)
    leak_rate: tuple[float, ...] = (Hyperparameters().leak_rate,)
    bias_input: tuple[float, ...] = (Hyperparameters().bias_input,)
    ridge: tuple[float, ...] | None = None   # paper: the grid (default 0); nested: the candidates
    chunk: int | None = None             # samples harvested at once (None: 4096 paper, 16384 nested)
    seeds_at_once: int | None = None     # nested and its --save refit: reservoirs computed together (None: all, or
    #                                      what fits a GPU)
    readout: Readout = "nested"
    inner_folds: int = 5                 # nested: inner folds per outer fold, at least
    washout: int = 5                     # nested: samples after each sub-block boundary left out
    # nested: input scalings the selected readout chooses from on the training folds (each one
    # more harvest); None keeps the grid's. The paper's readout stays at the grid's values.
    select_input_scaling: tuple[float, ...] | None = None

    def validate(self) -> "TrainConfig":
        if self.task not in TASKS:
            raise TrainError(f"task = {self.task!r}: must be one of {', '.join(TASKS)}")
        if not 1 <= self.seeds <= MAX_SEEDS:
            raise TrainError(f"seeds = {self.seeds}: must be in [1, {MAX_SEEDS}]")
        if self.folds < 2:
            raise TrainError(f"folds = {self.folds}: must be >= 2")
        if self.chunk is not None and self.chunk < 1:
            raise TrainError(f"chunk = {self.chunk}: must be >= 1")
        if self.seeds_at_once is not None and self.seeds_at_once < 1:
            raise TrainError(f"seeds_at_once = {self.seeds_at_once}: must be >= 1")
        if self.seeds_at_once is not None and self.readout == "paper":
            raise TrainError(f"seeds_at_once = {self.seeds_at_once}: applies to the nested selection only "
                             "(readout = 'paper' computes every reservoir together)")
        if self.readout not in READOUTS:
            raise TrainError(f"readout = {self.readout!r}: must be one of {', '.join(READOUTS)}")
        self.architecture()
        self.grid()
        self.nested_readout()
        return self

    def nested_readout(self):
        """The candidates of the nested selection (its ridge grid from ``ridge`` if given)."""
        from rcnav.reservoir.nested import RIDGES, Readout
        from rcnav import reservoir as R
        scalings = None if self.select_input_scaling is None else tuple(self.select_input_scaling)
        readout = Readout(ridges=tuple(self.ridge) if self.ridge is not None else RIDGES,
                          inner_folds=self.inner_folds, washout=self.washout, input_scalings=scalings)
        try:
            return readout.validate(R.Task(2, reject=self.task == "events"))
        except R.ReservoirConfigError as exc:
            raise TrainError(str(exc)) from None

    def architecture(self):
        from rcnav import reservoir as R
        try:
            return R.validate_architecture(R.Architecture(n_neurons=self.neurons))
        except R.ReservoirConfigError as exc:
            raise TrainError(str(exc)) from None

    def grid(self):
        """The hyperparameter grid (outer product of the value lists); with the nested readout
        the ridge is not a grid axis (the paper's readout beside it keeps ridge 0)."""
        from rcnav import reservoir as R
        ridge = (0.0,) if self.readout == "nested" or self.ridge is None else self.ridge
        try:
            return R.hyperparameter_grid(spectral_radius=self.spectral_radius, input_scaling=self.input_scaling,
                                         leak_rate=self.leak_rate, bias_input=self.bias_input, ridge=ridge)
        except R.ReservoirConfigError as exc:
            raise TrainError(str(exc)) from None


class TaskData(NamedTuple):
    inputs: np.ndarray     # (T, n_inputs) float32
    classes: np.ndarray    # (T,) int, -1 = unknown
    n_classes: int
    reject: bool           # events: class 0 is "no event"
    starts: tuple = (0,)   # the sample at which each trajectory starts (several stores)


def _natural(path: Path) -> list:
    """Sort key: numbers in a name compare as numbers (seed2 before seed10)."""
    import re
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", str(path))]


def store_paths(data) -> list[Path]:
    """The stores ``--data`` names: a store, a folder of stores, a glob, or a list of these; each
    folder's and glob's stores in natural order (``..._seed2`` before ``..._seed10``), a store
    named twice taken once."""
    import glob

    items = [data] if isinstance(data, (str, Path)) else list(data)
    out: list[Path] = []
    for item in items:
        text = str(item)
        if any(ch in text for ch in "*?["):
            matched = sorted(glob.glob(text), key=_natural)
            if not matched:
                raise TrainError(f"--data {text!r}: matches no store")
            out += [Path(m) for m in matched]
        else:
            path = Path(text)
            # a folder of stores (a batch); anything else is one store, checked when opened
            inside = sorted((p for p in path.iterdir() if (p / "zarr.json").exists()), key=_natural) \
                if path.is_dir() and not (path / "zarr.json").exists() else []
            out += inside or [path]
    seen: set = set()
    unique = []
    for p in out:
        if p.resolve() not in seen:
            seen.add(p.resolve())
            unique.append(p)
    return unique


TRAJECTORY_WASHOUT = 20   # samples at the start of each of several trajectories left out (2 s of travel x 10)


def load_trajectories(data, task: str, washout: int | None = None) -> TaskData:
    """The stores ``data`` names (``store_paths``), each a trajectory, concatenated: the
    reservoir starts from the zero state at each one (``TaskData.starts``), and the labels
    of its first ``washout`` samples are unknown (-1: left out of every fit and score;
    default 0 for one store, as the paper, and ``TRAJECTORY_WASHOUT`` for several, where
    the reservoir's transient from the zero state would otherwise recur at every start).
    The stores must share the world's classes."""
    paths = store_paths(data)
    if washout is None:
        washout = 0 if len(paths) == 1 else TRAJECTORY_WASHOUT
    if not isinstance(washout, (int, np.integer)) or isinstance(washout, bool) or washout < 0:
        raise TrainError(f"trajectory_washout = {washout!r}: must be an integer >= 0 (samples)")
    washout = int(washout)
    parts = [load_task_data(p, task) for p in paths]
    for p, part in zip(paths[1:], parts[1:]):
        if part.n_classes != parts[0].n_classes or part.inputs.shape[1] != parts[0].inputs.shape[1]:
            raise TrainError(f"store {str(p)!r}: {part.n_classes} classes and {part.inputs.shape[1]} inputs; "
                             f"{str(paths[0])!r} has {parts[0].n_classes} and {parts[0].inputs.shape[1]}: "
                             "stores of one training must come from one world")
    starts = tuple(int(x) for x in np.cumsum([0] + [len(q.classes) for q in parts[:-1]]))
    classes = []
    for p, part in zip(paths, parts):
        if len(part.classes) <= washout:
            raise TrainError(f"store {str(p)!r}: {len(part.classes)} samples, none left after a washout of {washout}")
        c = part.classes.copy()
        c[:washout] = -1
        classes.append(c)
    return TaskData(np.concatenate([q.inputs for q in parts]), np.concatenate(classes), parts[0].n_classes,
                    parts[0].reject, starts)


def load_task_data(store: str | Path, task: str) -> TaskData:
    """The inputs and the labels of ``task`` in a store, checked."""
    from rcnav.sim.dataset import open_dataset

    data = open_dataset(store)
    label = TASKS[task]
    if "inputs" not in data.arrays:
        raise TrainError(f"store {str(store)!r}: has no 'inputs' array")
    if label not in data.arrays:
        raise TrainError(f"store {str(store)!r}: has no {label!r} labels, so it cannot train task {task!r}")
    classes = np.asarray(data[label]).astype(np.int64)
    if task == "events":
        n_classes = int(data.attrs.get("n_events", max(int(classes.max(initial=0)), 0))) + 1
        if n_classes < 2:
            raise TrainError(f"store {str(store)!r}: its world has no events, so it cannot train task 'events'")
        low = 0
    else:
        n_classes = int(data.attrs.get("n_locations", int(classes.max(initial=-1)) + 1))
        if n_classes < 2:
            raise TrainError(f"store {str(store)!r}: fewer than 2 locations, so it cannot train task 'location'")
        low = -1
    bad = (classes < low) | (classes >= n_classes)
    if bad.any():
        i = int(np.argmax(bad))
        raise TrainError(f"store {str(store)!r}: {label}[{i}] = {classes[i]}: out of range "
                         f"[{low}, {n_classes - 1}]")
    return TaskData(np.asarray(data["inputs"], np.float32), classes, n_classes, task == "events")


class TrainResult(NamedTuple):
    grid: object                  # reservoir.Hyperparameters with (H,) leaves
    confusion: np.ndarray         # (H, S, k, 2, C, C) of the reported readout
    paper_confusion: np.ndarray | None   # nested: the paper's readout on the same folds
    selection: list[dict] | None  # nested: the chosen candidate per (grid point, seed, fold)
    reject: bool
    predictions: dict             # cross-validated outputs and classes at grid point 0
    paper_predicted: np.ndarray | None = None   # nested: the paper readout's classes, (P, T)
    # held-out trajectories (``train(held_out=...)``): readout -> (S, k, C, C) counts of each
    # outer fold's model on trajectories no fit saw ("selected", "paper"), grid point 0
    held_out: dict | None = None
    model: object = None          # ``train(model=True)``: the reported readout refitted on all samples

    def held_out_error(self, readout: str = "selected") -> np.ndarray | None:
        """(seeds,) error on the held-out trajectories, mean over the outer folds' models."""
        from rcnav.reservoir.metrics import error_rate

        if self.held_out is None:
            return None
        return np.nanmean(error_rate(self.held_out[readout]), axis=1)

    def error(self, split: str = "test", readout: str = "reported") -> np.ndarray:
        """(grid points, seeds) error pooled over the folds; ``readout="paper"``: the paper's
        readout trained beside the nested one (None with ``readout="paper"`` training)."""
        from rcnav.reservoir.metrics import error_rate

        confusion = self.confusion if readout == "reported" else self.paper_confusion
        if confusion is None:
            return None
        return error_rate(confusion.sum(axis=2)[:, :, ("train", "test").index(split)])

    @property
    def test_error(self) -> np.ndarray:
        return self.error("test")

    @property
    def train_error(self) -> np.ndarray:
        return self.error("train")


def train(data: TaskData, config: TrainConfig, progress=None, prediction_seeds: int = 1,
          held_out: TaskData | None = None, model: bool = False) -> TrainResult:
    """Cross-validates ``config.seeds`` reservoirs with the configured readout.

    The one training path of ``rcnav train``, ``rcnav reproduce`` and the Python API.
    ``prediction_seeds``: reservoirs whose per-sample cross-validated predictions are kept
    (``predicted`` (P, T), ``outputs`` (P, T, n); P = 1 keeps seed 0's as (T,), (T, n)).
    ``held_out``: trajectories scored apart (nested readout): each outer fold's models, fitted
    and chosen on ``data`` alone, predict them (``TrainResult.held_out``). ``model``: also
    refit the reported readout on all samples (``reservoir.model``: the selected readout with
    each reservoir's most frequent choice, or the paper's at grid point 0) as
    ``TrainResult.model``, for ``rcnav train --save`` and ``rcnav predict``.
    """
    from rcnav.reservoir.model import paper_model, selected_model

    import jax

    from rcnav import reservoir as R
    from rcnav.reservoir.chunks import CHUNK
    from rcnav.reservoir.crossval import DEFAULT_CHUNK
    from rcnav.reservoir.nested import nested_cross_validate, paper_predictions, selected_predictions

    config.validate()
    inputs, classes, n_classes, reject, starts = data
    if (len(starts) > 1 or held_out is not None) and config.readout == "paper":
        raise TrainError("readout = 'paper' trains one store and scores no held-out one; with several "
                         "(trajectories) or held_out use the default 'nested', whose results hold the paper's "
                         "readout beside the selected one")
    held = None
    arch, grid = config.architecture(), config.grid()
    reservoirs = R.make_reservoirs(jax.random.PRNGKey(config.key), config.seeds, inputs.shape[1], arch)
    task = R.Task(n_classes, reject)
    first = jax.tree.map(lambda x: x[:prediction_seeds], reservoirs)
    point = R.Hyperparameters(*(float(np.asarray(v)[0]) for v in grid))
    try:
        if config.readout == "paper":
            confusion, readouts = R.cross_validate(reservoirs, grid, inputs, classes, task, config.folds,
                                                   chunk=config.chunk or DEFAULT_CHUNK, progress=progress)
            outputs, predicted = R.cv_predictions(first, point, inputs, readouts[0, :prediction_seeds], task,
                                                  config.folds)
            paper, selection, paper_predicted = None, None, None
            fitted = paper_model(config.key, arch, point, config.seeds, inputs, classes, task, starts,
                                 chunk=config.chunk or CHUNK) if model else None
        else:
            result = nested_cross_validate(reservoirs, grid, inputs, classes, task, config.folds,
                                           config.nested_readout(), starts=starts, chunk=config.chunk or CHUNK,
                                           progress=progress, seeds_at_once=config.seeds_at_once)
            confusion, paper = result.confusion, result.paper_confusion
            picked = result._replace(readouts=result.readouts[:, :prediction_seeds],
                                     chosen=result.chosen[:, :prediction_seeds],
                                     paper_readouts=result.paper_readouts[:, :prediction_seeds])
            outputs, predicted = selected_predictions(picked, first, point, inputs, task, starts=starts)
            if reject:
                outputs = outputs[..., 1:]          # one output per event, as the paper's readout
            _, paper_predicted = paper_predictions(picked, first, point, inputs, task, starts=starts)
            selection = selection_rows(grid, result)
            if held_out is not None:
                held = _held_out_confusion(result, reservoirs, point, held_out, task)
            fitted = selected_model(result, config.key, arch, point, inputs, classes, task, starts,
                                    chunk=config.chunk or CHUNK, seeds_at_once=config.seeds_at_once) \
                if model else None
    except R.ReservoirConfigError as exc:
        raise TrainError(str(exc)) from None
    predictions = {"classes": classes, "predicted": predicted[0] if prediction_seeds == 1 else predicted,
                   "outputs": outputs[0] if prediction_seeds == 1 else outputs, "task": np.array(config.task),
                   "starts": np.asarray(starts, np.int64)}
    return TrainResult(grid, confusion, paper, selection, reject, predictions, paper_predicted, held, fitted)


def _held_out_confusion(result, reservoirs, point, held_out: TaskData, task) -> dict:
    """(S, k, C, C) confusion counts of each outer fold's selected and paper readouts on the
    held-out trajectories (their known samples)."""
    from rcnav.reservoir.nested import held_out_predictions

    if held_out.n_classes != task.n_classes or held_out.inputs.shape[1] != reservoirs.w_in.shape[-1] - 1:
        raise TrainError(f"held-out stores: {held_out.n_classes} classes and {held_out.inputs.shape[1]} inputs; "
                         f"the training stores have {task.n_classes} and {reservoirs.w_in.shape[-1] - 1}")
    selected, paper = held_out_predictions(result, reservoirs, point, held_out.inputs, task, starts=held_out.starts)
    known, c = held_out.classes >= 0, task.n_classes
    out = {}
    for name, predicted in (("selected", selected), ("paper", paper)):
        cells = held_out.classes[known][None, None, :] * c + predicted[:, :, known]          # (k, S, T)
        counts = np.apply_along_axis(lambda x: np.bincount(x, minlength=c * c), -1, cells)
        out[name] = counts.reshape(counts.shape[:2] + (c, c)).transpose(1, 0, 2, 3)        # (S, k, C, C)
    return out


def selection_rows(grid, result) -> list[dict]:
    """One row per (grid point, seed, outer fold): the chosen candidate and its inner error."""
    points = _grid_rows(grid)
    rows = []
    h, s, k = result.chosen.shape
    for i in range(h):
        for seed in range(s):
            for fold in range(k):
                c = int(result.chosen[i, seed, fold])
                n = int(result.inner_samples[i, seed, fold])
                values = {f: v for f, v in points[i].items() if f != "ridge"}
                if result.reservoir_chosen is not None:
                    picked = result.reservoir_candidates[i][int(result.reservoir_chosen[i, seed, fold])]
                    values.update({f: float(f"{v:.7g}") for f, v in picked.items()})
                rows.append({**values, "seed": seed, "fold": fold, **result.candidates[c],
                             "inner_error": float(result.inner_error[i, seed, fold, c]) / max(n, 1),
                             "inner_samples": n})
    return rows


def _grid_rows(grid) -> list[dict]:
    fields = grid._fields
    return [{f: float(f"{np.asarray(getattr(grid, f))[i]:.7g}") for f in fields}   # float32 -> as typed
            for i in range(len(np.asarray(grid.spectral_radius)))]


def summarise(grid, confusion: np.ndarray, reject: bool) -> tuple[list[dict], list[dict]]:
    """(per-fold rows, per-grid-point summary rows)."""
    from rcnav.reservoir.metrics import rates

    points = _grid_rows(grid)
    per_fold = rates(confusion, reject)                        # (H, S, k, 2)
    pooled = rates(confusion.sum(axis=2), reject)              # (H, S, 2)
    samples = confusion.sum(axis=(-2, -1))
    rows = []
    h, s, k, _ = samples.shape
    for i in range(h):
        for seed in range(s):
            for fold in range(k):
                for split, name in enumerate(("train", "test")):
                    row = {**points[i], "seed": seed, "fold": fold, "split": name,
                           "samples": int(samples[i, seed, fold, split])}
                    row.update({m: float(v[i, seed, fold, split]) for m, v in per_fold.items()})
                    rows.append(row)
    summary = []
    for i in range(h):
        row = {**points[i], "seeds": s, "folds": k}
        for m, v in pooled.items():
            for split, name in enumerate(("train", "test")):
                row[f"{name}_{m}_mean"] = float(np.nanmean(v[i, :, split]))
                row[f"{name}_{m}_std"] = float(np.nanstd(v[i, :, split]))
        summary.append(row)
    return rows, summary


def csv_text(rows: list[dict]) -> str:
    """Rows of equal keys as CSV text (header from the first row)."""
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    return out.getvalue()


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def write_results(out: str | Path, store, config: TrainConfig, result: TrainResult, held_out=None) -> list[dict]:
    """Writes the files listed in the module docstring; returns the summary rows (with the
    paper readout's figures as ``paper_*`` columns when the readout is nested)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows, summary = summarise(result.grid, result.confusion, result.reject)
    if result.paper_confusion is not None:
        _, paper = summarise(result.grid, result.paper_confusion, result.reject)
        summary = [{**row, **{f"paper_{k}": v for k, v in p.items() if k.startswith(("train_", "test_"))}}
                   for row, p in zip(summary, paper)]
        _write_atomic(out / "selection.csv", csv_text(result.selection).encode())
    _write_atomic(out / "errors.csv", csv_text(rows).encode())
    _write_atomic(out / "summary.csv", csv_text(summary).encode())
    meta = {"store": str(store) if isinstance(store, (str, Path)) else [str(p) for p in store],
            "config": dataclasses.asdict(config), "summary": summary, "selection": result.selection}
    if result.held_out is not None:
        meta["held_out"] = {"stores": [str(p) for p in held_out or []],
                            **{f"{r}_test_error_{m}": float(getattr(np, m)(result.held_out_error(r)))
                               for r in ("selected", "paper") for m in ("mean", "std")}}
    _write_atomic(out / "summary.json", json.dumps(meta, indent=1).encode())
    buf = io.BytesIO()
    extra = {} if result.paper_confusion is None else {"paper_confusion": result.paper_confusion}
    if result.held_out is not None:
        extra.update({f"held_out_{r}_confusion": v for r, v in result.held_out.items()})
    np.savez_compressed(buf, confusion=result.confusion, **extra)
    _write_atomic(out / "confusion.npz", buf.getvalue())
    buf = io.BytesIO()
    np.savez_compressed(buf, **result.predictions)
    _write_atomic(out / "predictions.npz", buf.getvalue())
    return summary
