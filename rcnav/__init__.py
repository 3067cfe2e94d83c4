"""rcnav: event detection and localisation with reservoirs in simulated robot navigation.

A reproduction of Antonelo et al. with MuJoCo (C and MJX backends) and JAX. In a few lines::

    import rcnav

    world = rcnav.load_world("maze64")                    # or a world TOML file's path
    run = rcnav.rollout(world, steps=36_000, seed=0)      # in memory: run["inputs"] (360, 35)
    store = rcnav.generate("maze64", "maze64.zarr")       # a checked, resumable Zarr store
    result = rcnav.train(store, task="location")          # 30 reservoirs, nested CV
    print(result.test_error.mean())

The subpackages: ``rcnav.mjcf`` (worlds and the robot as MJCF), ``rcnav.sim`` (rollouts,
stores), ``rcnav.reservoir`` (the ESN, readouts, cross-validation; knows no robot) and
``rcnav.analysis`` (training, the reproduction, figures, videos, the command line).
Names are loaded on first use, so ``import rcnav`` is cheap.
"""

from __future__ import annotations

import importlib

from .errors import RcnavError

__version__ = "0.1.0"

_LAZY = {
    # the short API
    "load_world": "rcnav.api", "rollout": "rcnav.api", "generate": "rcnav.api", "open_dataset": "rcnav.api",
    "train": "rcnav.api", "reproduce": "rcnav.api", "write_report": "rcnav.api", "world_names": "rcnav.api",
    "Rollout": "rcnav.api",
    # what its arguments and results are
    "WorldSpec": "rcnav.mjcf", "RolloutConfig": "rcnav.sim.config", "TrainConfig": "rcnav.analysis.train",
    "TrainResult": "rcnav.analysis.train", "Reproduction": "rcnav.analysis.reproduce",
    "Scale": "rcnav.analysis.experiments", "PAPER_SCALE": "rcnav.analysis.experiments",
    "QUICK_SCALE": "rcnav.analysis.experiments", "SMOKE_SCALE": "rcnav.analysis.experiments",
    "KidnapTest": "rcnav.analysis.experiments", "EXPERIMENTS": "rcnav.analysis.experiments",
}
_SUBPACKAGES = ("mjcf", "sim", "reservoir", "analysis")

__all__ = ["RcnavError", "__version__", *_LAZY, *_SUBPACKAGES]


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
    elif name in _SUBPACKAGES:
        value = importlib.import_module(f"rcnav.{name}")
    else:
        raise AttributeError(f"module 'rcnav' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
