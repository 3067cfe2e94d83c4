"""MJCF of the robot and the worlds, built from text layouts plus metadata."""

import warnings

with warnings.catch_warnings():   # dm_control probes GLFW at import; we never open a window
    warnings.simplefilter("ignore")
    import dm_control.mjcf  # noqa: F401

from .registry import load_world, world_names  # noqa: E402
from .spec import SpecError, WorldSpec, load_world_file, parse_world  # noqa: E402
from .world import MOVERS, ModelIds, build_mjcf, compile_model, model_ids, to_xml  # noqa: E402

__all__ = ["MOVERS", "SpecError", "WorldSpec", "ModelIds", "build_mjcf", "compile_model", "load_world",
           "load_world_file", "model_ids", "parse_world", "to_xml", "world_names"]
