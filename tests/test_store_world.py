"""Stores rebuild their world from their own attrs; an edited world file is detected and named."""

import dataclasses
import warnings
from pathlib import Path

import pytest

from rcnav import mjcf
from rcnav.mjcf.spec import spec_from_dict
from rcnav.sim.config import RolloutConfig
from rcnav.sim.dataset import WorldChangedWarning, open_dataset, store_world
from rcnav.sim.generate import generate


@pytest.mark.parametrize("name", ["corridor_blink", "maze64_moving", "corridor"])
def test_spec_round_trips_through_attrs(name):
    import json
    spec = mjcf.load_world(name)
    assert spec_from_dict(json.loads(json.dumps(dataclasses.asdict(spec)))) == spec


def test_store_keeps_its_world_when_the_file_changes(tmp_path):
    world = tmp_path / "corridor_copy.toml"
    text = (Path(mjcf.__file__).parent / "worlds" / "corridor.toml").read_text()
    world.write_text(text.replace('name = "corridor"', 'name = "corridor_copy"'))
    store = generate(RolloutConfig(world=str(world), steps=2000, seed=0, chunk_steps=1000), tmp_path / "s.zarr",
                     progress=False)
    data = open_dataset(store)
    with warnings.catch_warnings():
        warnings.simplefilter("error", WorldChangedWarning)
        original = store_world(data)                      # unchanged file: no warning
    assert original == mjcf.load_world(str(world))
    world.write_text(text.replace('name = "corridor"', 'name = "corridor_copy"')
                     .replace("duration = 3", "duration = 5"))
    with pytest.warns(WorldChangedWarning, match=r"s\.zarr.*corridor_copy\.toml.*'events'"):
        kept = store_world(data)
    assert kept == original and kept.events[0].duration == 3
    world.unlink()                                        # moved away: the store's copy, silently
    with warnings.catch_warnings():
        warnings.simplefilter("error", WorldChangedWarning)
        assert store_world(data) == original
