"""Fault injection: a full disk, a second writer, corrupt and tampered stores, a NaN in one
MJX batch element, SIGKILL of a batch with writer processes. Each is survived: a clear
error, nothing committed lost, a resume that ends byte-identical to an unbroken run, or
the fault named by ``rcnav check`` and refused by the loader."""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zarr

from rcnav.analysis.cli import main
from rcnav.sim.check import check_store
from rcnav.sim.config import RolloutConfig
from rcnav.sim.dataset import open_dataset
from rcnav.sim import store as store_module
from rcnav.sim.store import MARKER, StoreError, StoreWriteError, StoreWriter

pytestmark = pytest.mark.slow      # not in the fast subset (-m 'not slow')

GEN = ["generate", "--world", "corridor_blink", "--steps", "4000", "--chunk-steps", "1000", "--seed", "3",
       "--quiet"]


def digest(path: Path) -> dict:
    return {str(f.relative_to(path)): hashlib.sha256(f.read_bytes()).hexdigest()
            for f in sorted(path.rglob("*")) if f.is_file()}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "ref.zarr"
    assert main(GEN + ["--out", str(out)]) == 0
    return out


@contextlib.contextmanager
def disk_full(monkeypatch, chunk: int, after_writes: int):
    """Zarr's writes fail with ENOSPC from the ``after_writes``-th write of chunk ``chunk`` on."""
    real_set, real_chunk = zarr.storage.LocalStore.set, StoreWriter._stage
    state = {"chunk": -1, "writes": 0}

    def tracked(self, index, *args, **kwargs):
        state["chunk"], state["writes"] = index, 0
        return real_chunk(self, index, *args, **kwargs)

    async def failing(self, key, value):
        if state["chunk"] == chunk:
            state["writes"] += 1
            if state["writes"] >= after_writes:
                raise OSError(errno.ENOSPC, "No space left on device", key)
        return await real_set(self, key, value)

    monkeypatch.setattr(StoreWriter, "_stage", tracked)
    monkeypatch.setattr(zarr.storage.LocalStore, "set", failing)
    yield
    monkeypatch.setattr(zarr.storage.LocalStore, "set", real_set)
    monkeypatch.setattr(StoreWriter, "_stage", real_chunk)


@pytest.mark.parametrize("after_writes", [1, 7])
def test_disk_full_mid_chunk_keeps_the_commits_and_resumes(tmp_path, reference, monkeypatch, capsys,
                                                           after_writes):
    out = tmp_path / "full.zarr"
    with disk_full(monkeypatch, chunk=2, after_writes=after_writes):
        assert main(GEN + ["--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("rcnav: error:") and "\n" not in err
    assert "disk full" in err and "chunk 2" in err and "2000 committed steps are kept" in err
    report = check_store(out)                  # only "incomplete": nothing committed is damaged
    assert len(report.problems) == 1 and "2000 of 4000 steps committed" in report.problems[0]
    assert main(GEN + ["--out", str(out)]) == 0
    assert digest(out) == digest(reference)


def test_disk_full_at_the_commit_marker_keeps_the_last_commit(tmp_path, reference, monkeypatch, capsys):
    out = tmp_path / "marker.zarr"
    real = StoreWriter._stage_marker

    def failing(self, committed, *args):
        if committed == 3000:    # the commit of chunk 2: half a temporary file
            (self.path / (MARKER + ".tmp")).write_text('{"committed_st')
            raise OSError(errno.ENOSPC, "No space left on device", str(self.path / MARKER))
        return real(self, committed, *args)

    monkeypatch.setattr(StoreWriter, "_stage_marker", failing)
    assert main(GEN + ["--out", str(out)]) == 2
    assert "disk full" in capsys.readouterr().err
    assert json.loads((out / MARKER).read_text())["committed_steps"] == 2000
    monkeypatch.setattr(StoreWriter, "_stage_marker", real)
    assert main(GEN + ["--out", str(out)]) == 0
    assert digest(out) == digest(reference)


@pytest.mark.parametrize("layout", ["zarr", "copied"])
def test_disk_full_while_creating_leaves_nothing(tmp_path, monkeypatch, capsys, request, layout):
    """Both ways a store is created: by zarr (a process's first store of a layout) and from
    the copied layout (the next ones: plain file writes)."""
    if layout == "zarr":
        monkeypatch.setattr(store_module, "_LAYOUTS", {})
    else:
        request.getfixturevalue("reference")          # a store of this layout made in this process

    async def failing(self, key, value):
        raise OSError(errno.ENOSPC, "No space left on device", key)

    def failing_bytes(self, data):
        raise OSError(errno.ENOSPC, "No space left on device", str(self))

    monkeypatch.setattr(zarr.storage.LocalStore, "set", failing)
    monkeypatch.setattr(Path, "write_bytes", failing_bytes)
    out = tmp_path / "new.zarr"
    assert main(GEN + ["--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "disk full" in err and err.count("\n") == 1
    assert not out.exists()


BATCH_CFG = RolloutConfig(world="corridor_blink", steps=400, chunk_steps=200, seed=3)


@pytest.fixture(scope="module")
def clean_batch(tmp_path_factory):
    from rcnav.sim.generate import generate_batch
    return generate_batch(BATCH_CFG, tmp_path_factory.mktemp("clean"), 2, backend="mjx", progress=False)


@pytest.mark.mjx
def test_disk_full_in_an_mjx_batch_resumes(tmp_path, monkeypatch, clean_batch):
    from rcnav.sim.generate import generate_batch

    cfg, reference = BATCH_CFG, clean_batch
    with disk_full(monkeypatch, chunk=1, after_writes=3):
        with pytest.raises(StoreWriteError, match="disk full.*200 committed steps are kept"):
            generate_batch(cfg, tmp_path / "b", 2, backend="mjx", progress=False, writers=0)
    paths = generate_batch(cfg, tmp_path / "b", 2, backend="mjx", progress=False, writers=0)
    for a, b in zip(paths, reference):
        assert digest(a) == digest(b)


@pytest.mark.subprocess
def test_a_second_writer_is_refused_and_changes_nothing(tmp_path, capsys):
    out = tmp_path / "busy.zarr"
    first = subprocess.Popen([sys.executable, "-m", "rcnav.analysis.cli", "generate", "--world", "corridor",
                              "--steps", "2000000", "--chunk-steps", "1000", "--out", str(out), "--quiet"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 120
        while not (out / MARKER).exists() and time.time() < deadline:
            time.sleep(0.05)
        for extra in ([], ["--overwrite"]):
            code = main(["generate", "--world", "corridor", "--steps", "2000000", "--chunk-steps", "1000",
                         "--out", str(out), "--quiet", *extra])
            err = capsys.readouterr().err
            assert code == 2 and "another process is writing it" in err and err.count("\n") == 1
        assert first.poll() is None          # the first writer goes on
    finally:
        first.kill()
        first.wait()
    assert check_store(out).problems[0].startswith("incomplete")


@pytest.fixture(scope="module")
def sound(tmp_path_factory):
    out = tmp_path_factory.mktemp("sound") / "s.zarr"
    assert main(["generate", "--world", "corridor_blink", "--steps", "3000", "--chunk-steps", "1000",
                 "--out", str(out), "--quiet"]) == 0
    assert check_store(out).ok
    return out


def _truncate(p: Path):
    chunk = p / "resampled/distance/c/1/0"
    chunk.write_bytes(chunk.read_bytes()[:40])


def _flip(p: Path):
    chunk = p / "full/pose/c/2/0"
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0xFF
    chunk.write_bytes(bytes(data))


def _delete(p: Path):
    (p / "resampled/event/c/0").unlink()


def _marker(p: Path):
    (p / MARKER).write_bytes(b"\x00\x9c garbage")


def _metadata(p: Path):
    (p / "resampled/inputs/zarr.json").write_text("{ not json")


def _values(p: Path, name, value):
    # a write through zarr: valid chunks and checksums, values no reader may trust
    array = zarr.open_array(zarr.storage.LocalStore(p), path=f"resampled/{name}", mode="r+")
    array[5] = value


@pytest.mark.parametrize("damage, problem, loader", [
    (_truncate, r"resampled/distance: chunk 1 \(rows 10-19\): cannot be decoded", True),
    (_flip, r"full/pose: chunk 2 .*cannot be decoded", True),
    (_delete, r"resampled/event: chunk file\(s\) missing for chunk\(s\) 0", True),
    (_marker, r"corrupt commit marker", True),
    (_metadata, r"resampled/inputs|cannot be read as Zarr", True),
    (lambda p: _values(p, "distance", np.nan), r"resampled/distance: non-finite value at row 5", False),
    (lambda p: _values(p, "location", 999), r"resampled/location: labels in \[.*999\], outside", False),
    (lambda p: _values(p, "colour", 7.0), r"resampled/colour: values in .*outside \[0, 1\]", False),
    (lambda p: (p / "rcnav_carry_000001.npz").write_bytes(b"x"), r"carry files are left", False),
])
def test_check_names_the_damage_and_the_loader_refuses_it(sound, tmp_path, capsys, damage, problem, loader):
    import re

    bad = tmp_path / "bad.zarr"
    shutil.copytree(sound, bad)
    damage(bad)
    report = check_store(bad)
    assert any(re.search(problem, p) for p in report.problems), report.problems
    assert main(["check", str(bad)]) == 1
    out = capsys.readouterr().out
    assert re.search(problem, out) and "Traceback" not in out
    if loader:
        with pytest.raises(StoreError):
            for group in ("resampled", "full"):
                open_dataset(bad, group)
        code = main(["train", "--data", str(bad), "--task", "location", "--seeds", "1", "--neurons", "8",
                     "--folds", "2", "--out", str(tmp_path / "t"), "--quiet"])
        err = capsys.readouterr().err
        assert code == 2 and err.startswith("rcnav: error:") and err.count("\n") == 1
        assert not (tmp_path / "t").exists()


@pytest.mark.mjx
def test_nan_in_one_batch_element_is_guarded_and_recorded(tmp_path, monkeypatch, clean_batch):
    import jax.numpy as jnp

    from rcnav.sim.backend_mjx import MjxRollout
    from rcnav.sim.generate import generate_batch

    cfg, clean = BATCH_CFG, clean_batch
    real = MjxRollout.initial_carry

    def poisoned(self):
        data, state = real(self)
        return data.replace(qvel=data.qvel.at[1, 0].set(jnp.nan)), state

    monkeypatch.setattr(MjxRollout, "initial_carry", poisoned)
    broken = generate_batch(cfg, tmp_path / "broken", 2, backend="mjx", progress=False)
    assert open_dataset(broken[1]).attrs["physics_resets"] == [0]
    for b in (0,):
        assert digest(broken[b]) == digest(clean[b])          # the others are unaffected
        assert open_dataset(broken[b]).attrs["physics_resets"] == []
    for path in broken:
        assert check_store(path).ok, check_store(path).problems   # no NaN reached any dataset
        data = open_dataset(path, "full")
        assert all(np.isfinite(v).all() for v in data.arrays.values() if v.dtype.kind == "f")


KILLED_BATCH = """
import sys
from rcnav.sim.config import RolloutConfig
from rcnav.sim.generate import generate_batch

if __name__ == "__main__":        # the writers are spawned processes: they import this file
    cfg = RolloutConfig(world="corridor_blink", steps=1200, chunk_steps=200, seed=5)
    generate_batch(cfg, sys.argv[1], 2, backend="mjx", progress=False, writers=2)
"""


@pytest.mark.subprocess
@pytest.mark.mjx
def test_sigkill_of_a_batch_with_writer_processes_resumes_bit_identical(tmp_path):
    from rcnav.sim.generate import store_name

    script = tmp_path / "batch.py"
    script.write_text(KILLED_BATCH)
    subprocess.run([sys.executable, str(script), str(tmp_path / "ref")], check=True, capture_output=True)
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, str(script), str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)

    def committed():
        try:
            return json.loads((out / store_name("corridor_blink", 5) / MARKER).read_text())["committed_steps"]
        except (OSError, ValueError, KeyError):
            return -1

    deadline = time.time() + 300
    while committed() < 400 and proc.poll() is None and time.time() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert 0 <= committed() < 1200, "the batch finished before it could be killed"
    time.sleep(1.0)                  # the orphaned writers see the closed pipe and stop
    subprocess.run([sys.executable, str(script), str(out)], check=True, capture_output=True)
    for seed in (5, 6):
        name = store_name("corridor_blink", seed)
        assert digest(out / name) == digest(tmp_path / "ref" / name), name
