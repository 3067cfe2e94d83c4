"""MJX batches: the physics guard resets a broken element and only it; a batch killed
between commits resumes to stores byte-identical to an unbroken run; the step's index
updates are ``.at[].set`` without a scatter."""

import hashlib
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rcnav.sim.backend_mjx import MjxRollout, put
from rcnav.sim.config import RolloutConfig
from rcnav.sim.dataset import open_dataset
from rcnav.sim.generate import generate_batch, store_name
from rcnav.sim.store import StoreExistsError, StoreWriter, committed_steps

pytestmark = [pytest.mark.slow, pytest.mark.mjx]   # not in the fast subset (-m 'not slow')

CFG = RolloutConfig(world="corridor_blink", steps=400, chunk_steps=200, seed=3)


def digest(path: Path) -> dict:
    return {str(f.relative_to(path)): hashlib.sha256(f.read_bytes()).hexdigest()
            for f in sorted(path.rglob("*")) if f.is_file()}


@pytest.mark.parametrize("index", [[0, 1], [1, 2, 3], [4], [0, 2], [3, 1], []])
def test_put_is_at_set(index):
    x = jnp.arange(5 * 2, dtype=jnp.float32).reshape(5, 2)
    value = -jnp.ones((len(index), 2), jnp.float32) * (1 + jnp.arange(len(index)))[:, None]
    index = np.array(index, dtype=int)
    expected = x.at[index].set(value)
    np.testing.assert_array_equal(put(x, index, value), expected)
    batched = jax.vmap(lambda x: put(x, index, value))
    np.testing.assert_array_equal(batched(jnp.stack([x, 2 * x])), jnp.stack([expected, (2 * x).at[index].set(value)]))
    lowered = jax.jit(batched).lower(jnp.stack([x, x])).as_text()
    contiguous = len(index) == 0 or np.array_equal(index, np.arange(index[0], index[0] + len(index)))
    assert ("scatter" in lowered) == (not contiguous)


def test_put_refuses_duplicates():
    with pytest.raises(ValueError, match=r"index \[1, 1\]"):
        put(jnp.zeros(3), np.array([1, 1]), jnp.ones(2))


def test_guard_resets_only_the_broken_element(worlds):
    # batch 2, as generate_batch runs CFG in the other tests: the same compiled program
    runner = MjxRollout(worlds("corridor_blink"), CFG, batch=2)
    clean = runner.initial_carry()
    data, state = clean
    broken = (data.replace(qvel=data.qvel.at[1, 0].set(jnp.nan)), state)
    _, (full_c, res_c, resets_c) = runner.run_chunk(clean, 0, 200, full_rate=True)
    _, (full_b, res_b, resets_b) = runner.run_chunk(broken, 0, 200, full_rate=True)
    resets_b = np.asarray(resets_b)
    assert resets_b[1, 0] and resets_b.sum() == 1 and not np.asarray(resets_c).any()
    for name, value in jax.device_get(full_b).items():
        assert np.all(np.isfinite(value)), name
        clean_value = np.asarray(full_c[name])
        assert np.array_equal(value[0], clean_value[0]), name
        assert np.array_equal(value[1], clean_value[1]), name   # reset to the start it began from


def test_killed_batch_resumes_bit_identical(tmp_path, monkeypatch):
    reference = generate_batch(CFG, tmp_path / "ref", 2, backend="mjx", progress=False)
    out = tmp_path / "killed"
    real = StoreWriter._publish
    calls = []

    def dying(self):
        calls.append(self.path)
        if len(calls) == 2:          # store 0 has committed chunk 0, store 1 has not: one apart
            raise KeyboardInterrupt("killed")    # (as two writer processes killed between commits)
        return real(self)

    monkeypatch.setattr(StoreWriter, "_publish", dying)
    with pytest.raises(KeyboardInterrupt):
        generate_batch(CFG, out, 2, backend="mjx", progress=False)
    monkeypatch.setattr(StoreWriter, "_publish", real)
    assert [committed_steps(p) for p in sorted(out.iterdir())] == [CFG.chunk_steps, 0]
    assert [open_dataset(p, allow_partial=True).complete for p in sorted(out.iterdir())] == [False, False]
    paths = generate_batch(CFG, out, 2, backend="mjx", progress=False)
    for a, b in zip(paths, reference):
        assert digest(a) == digest(b)
        assert open_dataset(a).attrs["physics_resets"] == []


def test_writer_processes_write_the_same_bytes(tmp_path):
    """Stores written by worker processes (as on a GPU machine) equal those written here."""
    here = generate_batch(CFG, tmp_path / "here", 2, backend="mjx", progress=False, writers=0)
    workers = generate_batch(CFG, tmp_path / "workers", 2, backend="mjx", progress=False, writers=2)
    for a, b in zip(here, workers):
        assert digest(a) == digest(b)
        assert not list(b.glob("rcnav_carry_*")) and open_dataset(b).complete


def test_writer_process_error_reaches_the_caller(tmp_path):
    """A store a worker process cannot open fails the call with the store's own error."""
    out = tmp_path / "out"
    out.mkdir()
    stranger = out / store_name(CFG.world, CFG.seed + 1)
    stranger.mkdir()
    (stranger / "notes.txt").write_text("mine")
    with pytest.raises(StoreExistsError, match="cannot be resumed"):
        generate_batch(CFG, out, 2, backend="mjx", progress=False, writers=2)
    assert [p.name for p in stranger.iterdir()] == ["notes.txt"]
