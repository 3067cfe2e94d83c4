"""C rollouts in lockstep (``backend_c.rollout_c_batch``): every rollout of a batch is bit-
identical to its seed run alone, resumes from its carry, and ``generate_batch`` writes the
same stores, byte for byte, whether a seed ran alone or in a group (also after an
interruption)."""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import numpy as np
import pytest

from rcnav.sim.backend_c import rollout_c, rollout_c_batch
from rcnav.sim.config import RolloutConfig
from rcnav.sim.store import committed_steps, is_complete
from rcnav.sim.generate import (LOCKSTEP, _generate_group, _write_batch, generate, generate_batch, lockstep_groups,
                                store_name)

WORLDS = ["corridor", "corridor_blink", "maze64", "symmetric29", "maze64_moving"]


def digest(path: Path) -> dict:
    return {str(f.relative_to(path)): hashlib.sha256(f.read_bytes()).hexdigest()
            for f in sorted(path.rglob("*")) if f.is_file()}


# maze64_moving (obstacles) in the fast subset, the other worlds and the random start in the whole suite
CASES = [(w, "paper") if w == "maze64_moving" else pytest.param(w, "paper", marks=pytest.mark.slow) for w in WORLDS]
CASES.append(pytest.param("maze64_moving", "random", marks=pytest.mark.slow))


@pytest.mark.parametrize("name,start", CASES)
def test_a_batch_in_lockstep_equals_each_seed_alone(worlds, name, start):
    world = worlds(name)
    kidnap = ((300, 2), (700, 0)) if len(world.spec.location_points) > 2 else ()
    config = RolloutConfig(world=name, steps=800, chunk_steps=400, seed=3, kidnap=kidnap, start=start)
    batch = list(rollout_c_batch(world, config, 3))
    for b in range(3):
        alone = list(rollout_c(world, dataclasses.replace(config, seed=3 + b)))
        for chunk, one in zip(batch, alone):
            for k, v in one.full.items():
                np.testing.assert_array_equal(chunk.full[k][b], v, err_msg=f"{k}, element {b}")
            for k, v in one.resampled.items():
                np.testing.assert_array_equal(chunk.resampled[k][b], v, err_msg=f"resampled {k}, element {b}")
            for k, v in one.carry.items():
                np.testing.assert_array_equal(chunk.carry[b][k], v, err_msg=f"carry {k}, element {b}")
    # continued from the carries after the first chunk: the second chunk again
    (resumed,) = list(rollout_c_batch(world, config, 3, start_chunk=1, carries=batch[0].carry))
    for part in ("full", "resampled"):
        for k, v in getattr(batch[1], part).items():
            np.testing.assert_array_equal(getattr(resumed, part)[k], v, err_msg=f"{part} {k}")
    for b in range(3):
        for k, v in batch[1].carry[b].items():
            np.testing.assert_array_equal(resumed.carry[b][k], v, err_msg=f"carry {k}")


def test_lockstep_groups_cover_the_batch_evenly():
    for batch in (2, 3, 5, 64, 65, 1000):
        for workers in (1, 2, 16):
            groups = lockstep_groups(batch, workers)
            assert [i for g in groups for i in g] == list(range(batch))
            sizes = [len(g) for g in groups]
            assert max(sizes) <= LOCKSTEP and max(sizes) - min(sizes) <= 1
            assert len(groups) >= min(batch, workers)


@pytest.mark.slow
@pytest.mark.subprocess
def test_generate_batch_writes_the_stores_of_single_runs(tmp_path):
    config = RolloutConfig(world="corridor_blink", steps=1200, chunk_steps=400, seed=5)
    generate_batch(config, tmp_path / "batch", 3, backend="c", progress=False)   # as many groups as cores
    paths = [tmp_path / "group" / store_name(config.world, 5 + b) for b in range(3)]
    _generate_group((config, paths, False))                        # one group of 3 in lockstep, any machine
    for b in range(3):
        name = store_name(config.world, 5 + b)
        alone = generate(dataclasses.replace(config, seed=5 + b), tmp_path / "alone" / name, progress=False)
        assert digest(tmp_path / "batch" / name) == digest(alone) == digest(paths[b])


@pytest.mark.slow
def test_a_regrouped_resume_runs_stores_of_unequal_progress_apart(worlds, tmp_path):
    # stores two chunks apart (two old groups, say, on a machine with other cores) in one new group
    config = RolloutConfig(world="corridor_blink", steps=1200, chunk_steps=400, seed=5)
    paths = [tmp_path / "a" / store_name(config.world, 5 + b) for b in range(3)]
    _generate_group((config, paths, False))
    again = [tmp_path / "b" / p.name for p in paths]

    def stop_at(chunk):
        def stop(index):
            if index == chunk:
                raise KeyboardInterrupt
        return stop

    world = worlds("corridor_blink")
    for path, seed, chunk in ((again[0], 5, 0), (again[1], 6, 2), (again[2], 7, 0)):
        with pytest.raises(KeyboardInterrupt):
            _write_batch(world, dataclasses.replace(config, seed=seed), [path], "c", False, False, 0,
                         on_chunk=stop_at(chunk))
    assert [committed_steps(p) for p in again] == [400, 1200, 400] and not is_complete(again[1])
    _generate_group((config, again, False))
    for p, q in zip(paths, again):
        assert digest(p) == digest(q)


@pytest.mark.slow
def test_an_interrupted_lockstep_group_resumes_byte_identical(worlds, tmp_path):
    world = worlds("corridor_blink")
    config = RolloutConfig(world="corridor_blink", steps=1200, chunk_steps=400, seed=5)
    paths = [tmp_path / "a" / store_name(config.world, 5 + b) for b in range(2)]
    _write_batch(world, config, paths, "c", overwrite=False, progress=False, writers=0)

    def stop(index):
        if index == 1:
            raise KeyboardInterrupt

    again = [tmp_path / "b" / p.name for p in paths]
    with pytest.raises(KeyboardInterrupt):
        _write_batch(world, config, again, "c", overwrite=False, progress=False, writers=0, on_chunk=stop)
    assert not any(is_complete(p) for p in again)
    _write_batch(world, config, again, "c", overwrite=False, progress=False, writers=0)
    for p, q in zip(paths, again):
        assert digest(p) == digest(q)


def test_reproduce_runs_the_trajectories_of_an_experiment_in_lockstep(tmp_path):
    from rcnav.analysis.experiments import QUICK_SCALE
    from rcnav.analysis.reproduce import generation_jobs, lockstep_jobs

    jobs = generation_jobs(tmp_path, QUICK_SCALE, 3)
    groups = lockstep_jobs(jobs)
    # one group per experiment (3 seeds each) and one of the kidnapping trajectory
    assert [len(c) for c, _ in groups] == [3] * 5 + [1]
    for configs, paths in groups:
        assert [c.seed for c in configs] == list(range(configs[0].seed, configs[0].seed + len(configs)))
        assert [p for _, p in jobs if p in paths] == paths
    # a seed already done splits its experiment's group, never joins two configs
    rest = [j for j in jobs if not (j[0].world == "maze64" and j[0].seed == 1 and not j[0].kidnap)]
    assert sorted(len(c) for c, _ in lockstep_jobs(rest)) == [1, 1, 1, 3, 3, 3, 3]
