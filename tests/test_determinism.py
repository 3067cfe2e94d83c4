"""Determinism audit: the same command twice gives byte-identical stores (C backend and MJX
batch) and identical error tables (the second run's programs loaded from JAX's compilation
cache, the first's compiled); training split over several JAX devices (its own
subprocess) gives the error table of one device. Across backends the agreement within
the stated tolerance is tests/test_mjx_equals_c.py's."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.slow, pytest.mark.subprocess]   # not in the fast subset (-m 'not slow')


def digest(path: Path) -> dict:
    return {str(f.relative_to(path)): hashlib.sha256(f.read_bytes()).hexdigest()
            for f in sorted(path.rglob("*")) if f.is_file()}


def rcnav(*args, env=None):
    run = subprocess.run([sys.executable, "-m", "rcnav.analysis.cli", *args], capture_output=True, text=True,
                         env={**os.environ, **(env or {})})
    assert run.returncode == 0, run.stderr
    return run


@pytest.mark.parametrize("backend", ["c", pytest.param("mjx", marks=pytest.mark.mjx)])
def test_same_command_same_bytes(tmp_path, backend):
    args = ["generate", "--world", "corridor_blink", "--steps", "600", "--chunk-steps", "200", "--seed", "11",
            "--batch", "2", "--backend", backend, "--full-rate", "--quiet"]
    # C: the first run compiles into an empty cache of its own, the second loads from it (MJX
    # keeps the suite's cache: test_mjx_batch_split_over_devices_agrees_with_one_device reuses it)
    env = {"JAX_COMPILATION_CACHE_DIR": str(tmp_path / "cache")} if backend == "c" else None
    rcnav(*args, "--out", str(tmp_path / "a"), env=env)
    if env:
        assert any((tmp_path / "cache").iterdir())
    rcnav(*args, "--out", str(tmp_path / "b"), env=env)
    a, b = digest(tmp_path / "a"), digest(tmp_path / "b")
    assert len(a) > 20 and a == b


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    out = tmp_path_factory.mktemp("det") / "s.zarr"
    rcnav("generate", "--world", "corridor_blink", "--steps", "20000", "--out", str(out), "--quiet")
    return out


TRAIN = ["train", "--task", "events", "--seeds", "4", "--neurons", "30", "--folds", "3", "--quiet"]


@pytest.fixture(scope="module")
def one_device_training(store, tmp_path_factory):
    """The same training twice: compiled into an empty cache of its own, then loaded from it."""
    out = tmp_path_factory.mktemp("train1")
    env = {"XLA_FLAGS": "--xla_force_host_platform_device_count=1", "JAX_COMPILATION_CACHE_DIR": str(out / "cache")}
    rcnav(*TRAIN, "--data", str(store), "--out", str(out / "a"), env=env)
    assert any((out / "cache").iterdir())
    rcnav(*TRAIN, "--data", str(store), "--out", str(out / "b"), env=env)
    return out


def test_same_training_same_tables(one_device_training):
    out = one_device_training
    for table in ("errors.csv", "summary.csv", "confusion.npz", "predictions.npz"):
        assert (out / "a" / table).read_bytes() == (out / "b" / table).read_bytes(), table


def test_seeds_split_over_devices_give_the_same_table(store, tmp_path, one_device_training):
    """4 reservoirs on 1, 2 and 4 XLA CPU devices: the same errors per seed."""
    import csv

    tables = {1: list(csv.DictReader(open(one_device_training / "a" / "errors.csv")))}
    for devices in (2, 4):
        out = tmp_path / f"d{devices}"
        rcnav(*TRAIN, "--data", str(store), "--out", str(out),
              env={"XLA_FLAGS": f"--xla_force_host_platform_device_count={devices}"})
        tables[devices] = list(csv.DictReader(open(out / "errors.csv")))
    for devices in (2, 4):
        assert len(tables[devices]) == len(tables[1])
        for one, many in zip(tables[1], tables[devices]):
            for key, value in one.items():
                try:
                    assert float(many[key]) == pytest.approx(float(value), abs=1e-6), (devices, key)
                except ValueError:
                    assert many[key] == value


@pytest.mark.mjx
def test_mjx_batch_split_over_devices_agrees_with_one_device(tmp_path):
    """The batch axis sharded over 2 XLA CPU devices (own subprocesses): every store within
    float32 rounding of the one-device run (not bitwise: the per-device batch differs)."""
    import numpy as np

    from rcnav.sim.dataset import open_dataset

    # the one-device run is test_same_command_same_bytes' MJX command: its compiled program
    # comes from the persistent cache when that test ran first
    args = ["generate", "--world", "corridor_blink", "--steps", "600", "--chunk-steps", "200", "--seed", "11",
            "--batch", "2", "--backend", "mjx", "--full-rate", "--quiet"]
    for devices in (1, 2):
        # the sharded run compiles into a cache of its own: one chunk program for its 3 chunks
        # (the carry keeps its sharding from chunk to chunk; a replicated leaf compiled another)
        rcnav(*args, "--out", str(tmp_path / f"d{devices}"),
              env={} if devices == 1 else {"XLA_FLAGS": f"--xla_force_host_platform_device_count={devices}",
                                           "JAX_COMPILATION_CACHE_DIR": str(tmp_path / "cache2")})
    assert len(list((tmp_path / "cache2").glob("jit__chunk-*-cache"))) == 1
    for seed in (11, 12):
        for group in ("resampled", "full"):
            one = open_dataset(tmp_path / "d1" / f"corridor_blink_seed{seed}.zarr", group)
            two = open_dataset(tmp_path / "d2" / f"corridor_blink_seed{seed}.zarr", group)
            for name, value in one.arrays.items():
                assert np.allclose(two[name], value, atol=1e-5), (seed, group, name)
