"""The record schema is the one source: the step record, a rollout's arrays, the store layout
and the reservoir inputs all follow its rows."""

from __future__ import annotations

import numpy as np

from rcnav.sim import schema
from rcnav.sim.agent import StepRecord
from rcnav.sim.backend_c import rollout_c
from rcnav.sim.config import RolloutConfig
from rcnav.sim.store import ARRAYS


def test_step_record_and_store_layout_follow_the_schema():
    assert StepRecord._fields == schema.RECORDED
    assert list(ARRAYS) == list(schema.SCHEMA)
    assert schema.dims(11, 2)["input"] == 35                     # 17 distances, 17 colours, steering
    assert schema.input_columns("distance") == slice(0, 17)
    assert schema.input_columns("colour") == slice(17, 34) and schema.input_columns("steering") == slice(34, 35)


def test_a_rollout_records_every_row_with_its_dtype_and_shape(worlds):
    world = worlds("maze64_moving")
    cfg = RolloutConfig(world="maze64_moving", steps=400, chunk_steps=400, seed=3)
    (chunk,) = list(rollout_c(world, cfg))
    sizes = schema.dims(world.params.obstacle_p0.shape[0], world.params.target_xy.shape[0])
    assert list(chunk.full) == list(schema.RECORDED)
    assert list(chunk.resampled) == list(schema.SCHEMA)
    for name, field in schema.SCHEMA.items():
        shape = tuple(sizes[d] for d in field.dims)
        assert chunk.resampled[name].shape == (4,) + shape and chunk.resampled[name].dtype == field.resampled, name
        if field.full:
            assert chunk.full[name].shape == (400,) + shape and chunk.full[name].dtype == field.full, name
        if isinstance(field.bounds, tuple) and chunk.resampled[name].size:
            lo, hi = field.bounds
            assert lo <= chunk.resampled[name].min() and chunk.resampled[name].max() <= hi, name
    inputs = chunk.resampled["inputs"]
    for name in schema.INPUTS:
        np.testing.assert_array_equal(inputs[:, schema.input_columns(name)],
                                      chunk.resampled[name].reshape(len(inputs), -1))


def test_readme_and_store_attrs_describe_every_array_as_computed(tmp_path):
    """The README's dataset table and each array's Zarr attributes say what the schema says."""
    from pathlib import Path

    import zarr

    from rcnav.sim.generate import generate

    readme = (Path(__file__).parents[1] / "README.md").read_text()
    for name, field in schema.SCHEMA.items():
        row = next(line for line in readme.splitlines() if line.startswith(f"| `{name}` |"))
        assert f"| {field.meaning} |" in row, (name, row)
    assert schema.description("colour", "full") == schema.SCHEMA["colour"].meaning
    assert schema.description("colour", "resampled").startswith("the mean of each block of resample_factor steps")
    assert schema.description("location", "resampled").startswith("the block's most frequent value")
    path = generate(RolloutConfig(world="corridor", steps=200, chunk_steps=100, full_rate=True), tmp_path / "s.zarr",
                    progress=False)
    root = zarr.open_group(str(path), mode="r")
    for group in ("full", "resampled"):
        for name in root[group].array_keys():
            assert root[f"{group}/{name}"].attrs["description"] == schema.description(name, group), (group, name)


def test_an_imported_store_says_its_arrays_are_imported(tmp_path, capsys):
    import zarr

    from rcnav.analysis.cli import main

    np.savez(tmp_path / "a.npz", inputs=np.ones((10, 3), np.float32), event=np.zeros(10, int))
    assert main(["import", str(tmp_path / "a.npz"), "--out", str(tmp_path / "a.zarr")]) == 0
    root = zarr.open_group(str(tmp_path / "a.zarr"), mode="r")
    for name in ("inputs", "event"):
        assert root[f"resampled/{name}"].attrs["description"] == schema.description(name, "resampled", imported=True)
        assert root[f"resampled/{name}"].attrs["description"].startswith("as imported (rcnav import), not simulated")
