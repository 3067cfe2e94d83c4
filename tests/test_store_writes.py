"""A store created from a copied layout, its chunk writes run together on zarr's event
loop, gives the files of zarr's own creation and one-array-at-a-time writes, byte for byte."""

from pathlib import Path

import numpy as np
import pytest
import zarr

from rcnav.sim.schema import dims
from rcnav.sim import store as store_module
from rcnav.sim.store import StoreWriter

STEPS, CHUNK, FACTOR = 600, 200, 10


def chunk_data(writer: StoreWriter, index: int, rng) -> tuple[dict, dict]:
    """Random rows of every array of ``writer`` for chunk ``index`` (integer arrays get integers)."""
    out = {"resampled": {}, "full": {}}
    for (group, name), array in writer.arrays.items():
        rows = CHUNK // FACTOR if group == "resampled" else CHUNK
        values = rng.normal(size=(rows,) + array.shape[1:]) * 100
        out[group][name] = values.astype(array.dtype)
    return out["resampled"], out["full"]


def array_files(root: Path) -> dict[str, bytes]:
    return {str(f.relative_to(root)): f.read_bytes() for group in ("resampled", "full")
            for f in sorted((root / group).rglob("*")) if f.is_file()}


@pytest.mark.parametrize("obstacles, targets", [(11, 0), (0, 3)])
def test_chunk_writes_equal_zarrs_plain_writes(tmp_path, monkeypatch, obstacles, targets):
    kwargs = dict(steps=STEPS, chunk_steps=CHUNK, factor=FACTOR, dims=dims(obstacles, targets),
                  attrs={"test": True}, full_rate=True)
    monkeypatch.setattr(store_module, "_LAYOUTS", {})
    StoreWriter(tmp_path / "first.zarr", **{**kwargs, "attrs": {"first": 1}}).abort()   # zarr creates the layout
    with monkeypatch.context() as m:                                    # a copy of it, not zarr's creation
        m.setattr(store_module, "_new_arrays", lambda *a: pytest.fail("the layout was not copied"))
        ours = StoreWriter(tmp_path / "ours.zarr", **kwargs)
    monkeypatch.setattr(store_module, "_LAYOUTS", {})
    plain = StoreWriter(tmp_path / "plain.zarr", **kwargs)             # zarr's own creation
    assert (tmp_path / "ours.zarr/zarr.json").read_bytes() == (tmp_path / "plain.zarr/zarr.json").read_bytes()
    assert array_files(tmp_path / "ours.zarr") == array_files(tmp_path / "plain.zarr")
    rng = np.random.default_rng(0)
    written = {}
    for index in range(STEPS // CHUNK):
        resampled, full = chunk_data(ours, index, rng)
        ours.write_chunk(index, resampled, full, carry={"x": np.arange(3)})
        for (group, name), array in plain.arrays.items():       # zarr's own path, array by array
            rows = CHUNK // FACTOR if group == "resampled" else CHUNK
            data = (resampled if group == "resampled" else full)[name]
            array[index * rows:(index + 1) * rows] = data
            written.setdefault((group, name), []).append(data)
        plain.committed += CHUNK
    ours.finish()
    plain.abort()
    files = array_files(tmp_path / "ours.zarr")
    assert files == array_files(tmp_path / "plain.zarr")
    chunk_files = [k for k in files if not k.endswith("zarr.json")]
    empty = "obstacles" if obstacles == 0 else "targets"
    assert not [k for k in chunk_files if f"/{empty}/" in k]      # an empty dimension has no chunks
    filled = {(k.split("/")[0], k.split("/")[1]) for k in chunk_files}
    assert filled == {key for key, array in ours.arrays.items() if array.size}
    assert len(filled) == len(ours.arrays) - 2                     # the empty array of both groups
    store = zarr.open_group(tmp_path / "ours.zarr", mode="r")
    for (group, name), parts in written.items():
        assert np.array_equal(store[f"{group}/{name}"][:], np.concatenate(parts)), (group, name)
