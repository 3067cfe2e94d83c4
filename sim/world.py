"""A world ready to simulate: spec, compiled model, ids and parameter arrays."""

from __future__ import annotations

import dataclasses

import mujoco

from rcnav import mjcf
from rcnav.mjcf.spec import WorldSpec

from .params import WorldParams, world_params


@dataclasses.dataclass(frozen=True)
class SimWorld:
    spec: WorldSpec
    model: mujoco.MjModel
    ids: mjcf.ModelIds
    params: WorldParams


def make_world(world: str | WorldSpec, resample_factor: int = 100) -> SimWorld:
    """Builds and compiles a world from its name, file path or spec."""
    spec = mjcf.load_world(world) if isinstance(world, str) else world
    model = mjcf.compile_model(spec, rangefinders=False)   # rays come from one own pass per step
    ids = mjcf.model_ids(model)
    return SimWorld(spec, model, ids, world_params(spec, ids, resample_factor))
