"""The short Python API: a world, a rollout in memory, a dataset, a trained reservoir, Table 1.

Each function is a thin front over the parts that ``rcnav`` the command line runs too
(``sim``, ``analysis.train``, ``analysis.reproduce``), so the API and the CLI cannot
drift apart. Heavy imports (MuJoCo, JAX) happen on first use.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal, NamedTuple

from rcnav.kinds import Backend, BackendChoice, Task

import numpy as np



class Rollout(NamedTuple):
    """One rollout (or a batch: a leading batch axis on every array) held in memory.

    ``resampled``: the samples the reservoir sees (``inputs`` (T, 35), ``event``,
    ``location``, ``pose``, ...; the store's ``resampled`` group); ``full``: the same
    records at the control rate, or None unless asked for.
    """
    resampled: dict[str, np.ndarray]
    full: dict[str, np.ndarray] | None

    def __getitem__(self, name):          # run["inputs"]; run[0] still gives a field
        return self.resampled[name] if isinstance(name, str) else tuple.__getitem__(self, name)


def load_world(world):
    """A shipped world by name (``rcnav.world_names()``), or a world TOML file by path,
    or a ``WorldSpec`` as is."""
    from rcnav.mjcf import WorldSpec, load_world as load

    return world if isinstance(world, WorldSpec) else load(str(world))


def _config(world, steps: int, seed: int, full_rate: bool, overrides: dict):
    from rcnav.sim.config import RolloutConfig

    name = world if isinstance(world, (str, Path)) else world.name
    return RolloutConfig(world=str(name), steps=steps, seed=seed, full_rate=full_rate, **overrides)


def _concat(chunks: list[dict], axis: int) -> dict:
    return {k: np.concatenate([c[k] for c in chunks], axis=axis) for k in chunks[0]}


def rollout(world="maze64", steps: int = 36_000, seed: int = 0, *, batch: int | None = None,
            backend: Backend = "c", full_rate: bool = False, **config) -> Rollout:
    """Rolls the robot out in ``world`` for ``steps`` control steps, in memory (no store).

    ``batch``: that many rollouts, seeds ``seed .. seed + batch - 1``, stacked on a leading
    axis (``backend="mjx"`` runs them as one vmapped program, ``"c"`` in lockstep in this process);
    the same seed gives the same readings as ``rcnav generate`` writes. Other keywords are
    ``RolloutConfig`` fields (``noise``, ``kidnap``, ``resample_factor``, ``controller``, ...).
    """
    from rcnav.sim.world import make_world

    spec = load_world(world)
    cfg = _config(world, steps, seed, full_rate, config)
    sim_world = make_world(spec, cfg.resample_factor)
    cfg.validate(len(spec.location_points))
    if backend == "mjx":
        from rcnav.sim.backend_mjx import rollout_mjx as run
    elif backend == "c":
        from rcnav.sim.backend_c import rollout_c_batch as run
    else:
        from rcnav.sim.config import ConfigError
        raise ConfigError(f"backend = {backend!r}: must be 'c' or 'mjx'")
    chunks = list(run(sim_world, cfg, batch or 1))
    resampled = _concat([c.resampled for c in chunks], axis=1)
    full = _concat([c.full for c in chunks], axis=1) if full_rate else None
    if batch is None:
        resampled = {k: v[0] for k, v in resampled.items()}
        full = None if full is None else {k: v[0] for k, v in full.items()}
    return Rollout(resampled, full)


def generate(world, out, steps: int = 180_000, seed: int = 0, *, batch: int | None = None,
             backend: BackendChoice = "auto", overwrite: bool = False, progress: bool = False,
             **config):
    """Writes a rollout to the Zarr store ``out`` (the path returned), as ``rcnav generate``;
    with ``batch`` (or ``backend="mjx"``), that many stores (seeds ``seed ..``) into the folder
    ``out``, their paths returned. Full-rate data is kept for one rollout, not in a batch,
    as on the command line (``full_rate=`` decides)."""
    from rcnav.sim.generate import generate as one, generate_batch

    if not isinstance(world, (str, Path)):
        from rcnav.sim.config import ConfigError
        raise ConfigError("generate: world must be a shipped world's name or a world file's path (the store "
                          "records it, so that `rcnav check` and resumes can rebuild the world)")
    cfg = _config(world, steps, seed, config.pop("full_rate", batch is None), config)
    if batch is None and backend in ("c", "auto"):
        return one(cfg, out, overwrite=overwrite, progress=progress)
    return generate_batch(cfg, out, batch or 1, backend=backend, overwrite=overwrite, progress=progress)


def open_dataset(path, group: Literal["resampled", "full"] = "resampled"):
    """A store's arrays (``Dataset``: ``ds["inputs"]``, ``ds.attrs``, ``ds.to_xarray()``)."""
    from rcnav.sim.dataset import open_dataset as opened

    return opened(path, group)


def _task_data(data, task: Task, n_classes: int | None, washout: int | None):
    from rcnav.analysis.train import TASKS, TaskData, TrainError, load_trajectories

    if isinstance(data, TaskData):
        return data
    if isinstance(data, (str, Path)) or (isinstance(data, (list, tuple)) and data
                                         and all(isinstance(d, (str, Path)) for d in data)):
        return load_trajectories(data, task, washout)
    if task not in TASKS:
        raise TrainError(f"task = {task!r}: must be one of {', '.join(TASKS)}")
    inputs, classes = data
    inputs, classes = np.asarray(inputs, np.float32), np.asarray(classes, np.int64)
    if inputs.ndim != 2 or classes.shape != inputs.shape[:1]:
        raise TrainError(f"inputs {inputs.shape} and classes {classes.shape}: must be (T, n) and (T,)")
    n = int(n_classes if n_classes is not None else classes.max(initial=0) + 1)
    return TaskData(inputs, classes, n, task == "events")


def _store_set(data, store_paths) -> set:
    """The resolved store paths ``data`` names (empty for arrays)."""
    if isinstance(data, (str, Path)) or (isinstance(data, (list, tuple)) and data
                                         and all(isinstance(d, (str, Path)) for d in data)):
        return {p.resolve() for p in store_paths(data)}
    return set()


def train(data, task: Task = "location", *, n_classes: int | None = None, progress: bool = False,
          trajectory_washout: int | None = None, held_out=None, **config):
    """Cross-validates reservoirs on a store (a path), several stores (a list of paths, a
    folder or a glob: one trajectory each, the reservoir restarted from zero at each, the
    first ``trajectory_washout`` samples of each left out, the folds made of whole
    trajectories when there are enough) or on arrays ``(inputs, classes)``; ``held_out``
    (stores, in the same forms, none of them in ``data``) are scored apart by each fold's
    models (``TrainResult.held_out_error()``; with held-out stores the washout defaults to
    ``TRAJECTORY_WASHOUT`` for all, the training store too),
    as ``rcnav train`` does: by default 30 reservoirs of the paper's hyperparameters with
    the nested-CV readout (``readout="paper"`` for the paper's exact method). Other keywords
    are ``TrainConfig`` fields (``seeds``, ``folds``, ``neurons``, ``spectral_radius``, ...).

    Returns a ``TrainResult``: ``.test_error`` / ``.train_error`` (grid points, seeds), the
    confusion counts, the readout choices and seed 0's cross-validated predictions.
    Events: class 0 is "no event" and classes 1..n the events (a store's ``event`` array).
    """
    from rcnav.analysis.train import TrainConfig, train as run

    cfg = TrainConfig(task=task, **config)
    cfg.validate()
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(unit="sample", desc="reservoirs").update
    from rcnav.analysis.train import TRAJECTORY_WASHOUT, TrainError, store_paths

    if held_out is not None:
        if trajectory_washout is None:          # several trajectories: one washout for all
            trajectory_washout = TRAJECTORY_WASHOUT
        if _store_set(data, store_paths) & _store_set(held_out, store_paths):
            raise TrainError("held_out: names a store that data names too (a trajectory both trained and held out)")
    data = _task_data(data, task, n_classes, trajectory_washout)
    held_out = None if held_out is None else _task_data(held_out, task, n_classes, trajectory_washout)
    return run(data, cfg, progress=bar, held_out=held_out)


def reproduce(out, scale=None, *, trajectories: int = 1, seeds: int | None = None, key: int = 0,
              progress: bool = False):
    """Runs the paper's experiments (datasets into ``out/data``, complete ones kept) and returns
    the ``Reproduction`` (``.table1()``: Table 1's rows as dicts); writes no report.
    ``scale``: ``rcnav.PAPER_SCALE`` (default), ``rcnav.QUICK_SCALE`` or a ``rcnav.Scale``."""
    from rcnav.analysis.experiments import PAPER_SCALE
    from rcnav.analysis.reproduce import run_reproduction

    return run_reproduction(out, scale or PAPER_SCALE, trajectories, seeds, progress, key)


def write_report(out, reproduction, *, videos: bool = False, progress: bool = False) -> dict:
    """Tables, figures, ``report.md`` (and with ``videos`` the videos) of a ``Reproduction``."""
    from rcnav.analysis.reproduce import write_reproduction

    return write_reproduction(out, reproduction, videos, progress)


def world_names() -> list[str]:
    """The shipped worlds (the paper's five first)."""
    from rcnav.mjcf import world_names as names

    return names()

