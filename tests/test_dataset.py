"""Dataset stores: round trip, schema, determinism, commit markers, locks."""

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from rcnav.sim.backend_c import rollout_c
from rcnav.sim.config import RolloutConfig
from rcnav.sim.dataset import open_dataset
from rcnav.sim.generate import generate
from rcnav.sim.store import MARKER, StoreError, StoreExistsError, StoreLockedError, StoreWriter

CFG = RolloutConfig(world="corridor_blink", steps=3000, chunk_steps=1000, seed=3)


def digest(path: Path) -> dict:
    return {str(f.relative_to(path)): hashlib.sha256(f.read_bytes()).hexdigest()
            for f in sorted(path.rglob("*")) if f.is_file()}


@pytest.fixture(scope="module")
def store(tmp_path_factory, worlds):
    return generate(CFG, tmp_path_factory.mktemp("d") / "a.zarr", progress=False,
                    world=worlds("corridor_blink"))


def test_round_trip_matches_the_rollout(store, worlds):
    chunks = list(rollout_c(worlds("corridor_blink"), CFG))
    full = open_dataset(store, "full")
    res = open_dataset(store)
    for name in ("distance", "colour", "steering", "pose", "event", "location", "obstacles"):
        direct = np.concatenate([c.full[name] for c in chunks])
        assert np.array_equal(full[name], direct.astype(full[name].dtype)), name
        direct = np.concatenate([c.resampled[name] for c in chunks])
        assert np.array_equal(res[name], direct.astype(res[name].dtype)), name
    assert res["inputs"].shape == (30, 35) and full["inputs"].shape == (3000, 35)
    assert res["inputs"].min() >= 0 and res["inputs"].max() <= 1
    assert np.allclose(res["inputs"], np.concatenate([res["distance"], res["colour"],
                                                      res["steering"][:, None]], axis=1))
    assert np.allclose(res["inputs"][:2], full["inputs"].reshape(30, 100, 35).mean(axis=1)[:2], atol=1e-6)
    assert res.attrs["config"]["seed"] == 3 and res.attrs["backend"] == "c"
    assert "mujoco" in res.attrs["versions"]


def test_xarray_opens_it(store):
    ds = xr.open_zarr(store, group="resampled", consolidated=False)
    assert ds["inputs"].dims == ("time", "input")
    assert ds["distance"].dims == ("time", "ray")
    assert ds.sizes["time"] == 30
    assert open_dataset(store).to_xarray()["event"].dims == ("time",)


def test_same_seed_bit_identical_other_seed_not(store, tmp_path, worlds):
    again = generate(CFG, tmp_path / "b.zarr", progress=False, world=worlds("corridor_blink"))
    assert digest(again) == digest(store)
    other = generate(RolloutConfig(**{**CFG.__dict__, "seed": 4}), tmp_path / "c.zarr",
                     progress=False, world=worlds("corridor_blink"))
    assert digest(other) != digest(store)


def test_refuses_to_overwrite_and_keeps_the_store(store):
    before = digest(store)
    with pytest.raises(StoreExistsError, match="exists"):
        generate(CFG, store, progress=False)
    assert digest(store) == before


def writer(path, steps=300, overwrite=False):
    return StoreWriter(path, steps=steps, chunk_steps=100, factor=100,
                       dims={"input": 35, "ray": 17, "pose_component": 3, "obstacle": 0,
                             "obstacle_state": 3, "target": 0}, attrs={}, full_rate=False,
                       overwrite=overwrite)


def chunk(value):
    shapes = {"inputs": (1, 35), "distance": (1, 17), "colour": (1, 17), "contact": (1, 17),
              "steering": (1,), "pose": (1, 3), "location": (1,), "event": (1,),
              "obstacles": (1, 0, 3), "targets": (1, 0)}
    return {k: np.full(s, value) for k, s in shapes.items()}


@pytest.mark.subprocess
def test_partial_store_is_not_valid_and_second_writer_refused(tmp_path):
    w = writer(tmp_path / "p.zarr")
    w.write_chunk(0, chunk(0.5), None)
    # the same command resumes an incomplete store, but not while another writer holds it
    with pytest.raises(StoreLockedError, match="another process"):
        writer(tmp_path / "p.zarr")
    with pytest.raises(StoreLockedError, match="another process"):
        writer(tmp_path / "p.zarr", overwrite=True)
    code = ("import sys; sys.path.insert(0, %r); from test_dataset import writer; "
            "writer(%r, overwrite=True)" % (str(Path(__file__).parent), str(tmp_path / "p.zarr")))
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert other.returncode != 0 and "another process is writing it" in other.stderr
    with pytest.raises(StoreError, match="incomplete"):
        open_dataset(tmp_path / "p.zarr")
    part = open_dataset(tmp_path / "p.zarr", allow_partial=True)
    assert len(part) == 1 and not part.complete
    w.write_chunk(1, chunk(0.25), None)
    w.write_chunk(2, chunk(0.125), None)
    w.finish()
    assert open_dataset(tmp_path / "p.zarr")["steering"].tolist() == [0.5, 0.25, 0.125]


def test_tampered_chunk_is_detected(store, tmp_path):
    import shutil
    copy = tmp_path / "t.zarr"
    shutil.copytree(store, copy)
    chunk_file = next(f for f in (copy / "resampled" / "inputs" / "c").rglob("*") if f.is_file())
    data = bytearray(chunk_file.read_bytes())
    data[len(data) // 2] ^= 0xFF
    chunk_file.write_bytes(bytes(data))
    with pytest.raises(StoreError, match="corrupt"):
        open_dataset(copy)
    (copy / MARKER).write_text("{not json")
    with pytest.raises(StoreError, match="corrupt commit marker"):
        open_dataset(copy)
    os.remove(copy / MARKER)
    with pytest.raises(StoreError, match="no commit marker"):
        open_dataset(copy)
