"""Generating a labelled dataset: rollout -> resampling -> Zarr store."""

from __future__ import annotations

import dataclasses
import json
from importlib import metadata
from pathlib import Path

from tqdm import tqdm

from .backend_c import rollout_c
from .config import RolloutConfig
from .store import StoreWriter
from .world import SimWorld, make_world

VERSIONED = ("rcnav", "mujoco", "mujoco-mjx", "jax", "numpy", "zarr", "dm-control")


def versions() -> dict[str, str]:
    out = {}
    for name in VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def store_attrs(world: SimWorld, config: RolloutConfig, backend: str) -> dict:
    spec = json.loads(json.dumps(dataclasses.asdict(world.spec)))
    return {"config": config.to_dict(), "world": spec, "seed": config.seed, "backend": backend,
            "versions": versions(),
            "n_locations": len(world.spec.location_points), "n_events": len(world.spec.events)}


def generate(config: RolloutConfig, out: str | Path, *, overwrite: bool = False,
             progress: bool = True, world: SimWorld | None = None) -> Path:
    """Runs one rollout with the C backend and writes it to the store ``out``.

    Returns:
      The store path.
    """
    world = world or make_world(config.world, config.resample_factor)
    config.validate(len(world.spec.location_points))
    p = world.params
    dims = {"input": 35, "ray": 17, "pose_component": 3, "obstacle": p.obstacle_p0.shape[0], "obstacle_state": 3,
            "target": p.target_xy.shape[0]}
    writer = StoreWriter(out, steps=config.steps, chunk_steps=config.chunk_steps,
                         factor=config.resample_factor, dims=dims,
                         attrs=store_attrs(world, config, "c"), full_rate=config.full_rate,
                         overwrite=overwrite)
    try:
        with tqdm(total=config.steps, unit="step", unit_scale=True, disable=not progress,
                  desc=f"{world.spec.name} seed {config.seed}") as bar:
            for chunk in rollout_c(world, config):
                writer.write_chunk(chunk.index, chunk.resampled, chunk.full if config.full_rate else None)
                bar.update(chunk.full["pose"].shape[0])
        writer.finish()
    except BaseException:
        writer.abort()
        raise
    return Path(out)
