"""The shipped worlds, by name, and user world files, by path."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from .spec import SpecError, WorldSpec, load_world_file

PAPER_WORLDS = ("corridor", "corridor_blink", "maze64", "symmetric29", "maze64_moving")


def world_names() -> list[str]:
    """Names of the shipped worlds, the paper's five first."""
    found = sorted(p.name[:-5] for p in resources.files("rcnav.mjcf.worlds").iterdir() if p.name.endswith(".toml"))
    return [n for n in PAPER_WORLDS if n in found] + [n for n in found if n not in PAPER_WORLDS]


def load_world(name_or_path: str) -> WorldSpec:
    """A shipped world by name, or a world TOML file by path."""
    if not isinstance(name_or_path, str) or not name_or_path:
        raise SpecError(f"world = {name_or_path!r}: give a world name or a .toml path")
    if name_or_path in world_names():
        with resources.as_file(resources.files("rcnav.mjcf.worlds") / f"{name_or_path}.toml") as path:
            return load_world_file(path)
    if name_or_path.endswith(".toml") or "/" in name_or_path or Path(name_or_path).exists():
        return load_world_file(name_or_path)
    raise SpecError(f"world = {name_or_path!r}: unknown (known: {', '.join(world_names())}; "
                    "or give a path to a .toml world file)")
