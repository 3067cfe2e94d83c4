"""MJX against C MuJoCo on the same trajectory.

Closed loop, noise off, from the same start: the two backends run the same step
functions, so poses and all 51 readings agree until float32 rounding makes the
trajectories part. Over the first 500 steps (batch element 0 = seed 0) we require
poses within 1 mm, distances within 1e-3 and colour and contact readings equal on
at least 99.5 % of rays; the measured error is far smaller (about 1e-5 m here).
"""

import os

import numpy as np
import pytest

from rcnav import mjcf
from rcnav.sim.backend_c import rollout_c
from rcnav.sim.backend_mjx import MjxRollout, rollout_mjx
from rcnav.sim.config import RolloutConfig
from rcnav.sim.dataset import open_dataset
from rcnav.sim.generate import generate_batch, store_name

pytestmark = [pytest.mark.slow, pytest.mark.mjx]   # not in the fast subset (-m 'not slow')

STEPS = 500


# Each world costs about 2 minutes of MJX compilation on this 2-core CPU: the default run
# covers the two worlds with mocap bodies (blinking obstacle, patrols); RCNAV_ALL_WORLDS=1
# runs all five.
WORLDS = mjcf.world_names() if os.environ.get("RCNAV_ALL_WORLDS") else ["corridor_blink", "maze64_moving"]


@pytest.mark.parametrize("name", WORLDS)
def test_closed_loop_agreement(worlds, name):
    # corridor_blink from random starts (sim.start: every element at its seed's own pose, from
    # the same float32 numbers on both backends), the others from the paper's start
    from rcnav.sim.start import start_pose

    w = worlds(name)
    start = "random" if name == "corridor_blink" else "paper"
    cfg = RolloutConfig(world=name, steps=STEPS, chunk_steps=STEPS, noise=False, start=start)
    mjx_full = next(rollout_mjx(w, cfg, batch=2)).full
    c_full = next(rollout_c(w, cfg)).full
    for b in range(2):
        want = start_pose(w.spec, b, start)
        np.testing.assert_array_equal(mjx_full["pose"][b, 0], want.astype(np.float32))
    np.testing.assert_array_equal(c_full["pose"][0], start_pose(w.spec, 0, start))
    pose_err = np.abs(mjx_full["pose"][0] - c_full["pose"]).max()
    assert pose_err < 1e-3, pose_err
    assert np.abs(mjx_full["distance"][0] - c_full["distance"]).max() < 1e-3
    assert (mjx_full["colour"][0] == c_full["colour"]).mean() > 0.995
    assert (mjx_full["contact"][0] == c_full["contact"]).mean() > 0.995
    assert np.array_equal(mjx_full["location"][0], c_full["location"])
    assert np.array_equal(mjx_full["event"][0], c_full["event"])
    # element 1 runs seed 1: another wander noise, another trajectory
    assert np.abs(mjx_full["pose"][1] - mjx_full["pose"][0]).max() > 1e-3


def test_batch_stores_match_c(tmp_path, worlds):
    # Closed loop, float32 (MJX) and float64 (C) runs part at the first near-tie of a
    # discrete choice, sooner for some seeds than others (seed 5 of maze64_moving within
    # 100 steps, seen here). Seed 0 stays together for these 500 steps (as in the test
    # above), so element 0 is compared sample by sample; element 1 by its metadata.
    cfg = RolloutConfig(world="maze64_moving", steps=STEPS, chunk_steps=STEPS, seed=0, noise=False)
    paths = generate_batch(cfg, tmp_path, 2, backend="mjx", progress=False)
    assert [p.name for p in paths] == [store_name("maze64_moving", 0), store_name("maze64_moving", 1)]
    c_paths = generate_batch(cfg, tmp_path / "c", 2, backend="c", progress=False)
    for k, (a, b) in enumerate(zip(paths, c_paths)):
        da, db = open_dataset(a), open_dataset(b)
        assert da.attrs["backend"] == "mjx" and db.attrs["backend"] == "c"
        assert da.attrs["seed"] == db.attrs["seed"] == k
        assert da["inputs"].shape == db["inputs"].shape == (STEPS // 100, 35)
    da, db = open_dataset(paths[0]), open_dataset(c_paths[0])
    assert np.abs(da["inputs"] - db["inputs"]).max() < 1e-3
    assert np.array_equal(da["location"], db["location"])


@pytest.mark.parametrize("name", WORLDS)
def test_open_loop_same_steering_same_readings(worlds, name):
    """Open loop: one scripted steering sequence from the same start (it drives the robot
    into walls, so contacts are exercised). Until the first contact the backends agree to
    float32 rounding (1e-4 m); pressed against a wall, C MuJoCo (float64) and MJX (float32)
    resolve the soft contact slightly differently: over the 500 steps we state 1 cm on
    positions and 0.02 (3 cm) on 99 % of the distance readings; the rest are rays that
    graze an edge and hit a near face in one backend and a far one in the other (a jump
    of up to 0.44 was seen for a 2.6 mm pose difference). Contacts, colours: 98 % equal."""
    w = worlds(name)
    cfg = RolloutConfig(world=name, steps=STEPS, chunk_steps=STEPS, noise=False)
    steering = 6.0 * np.sin(np.arange(STEPS) / 35.0) + 1.5
    c_full = next(rollout_c(w, cfg, steering=steering)).full
    runner = MjxRollout(w, cfg, batch=1)
    _, (mjx_full, _, _) = runner.run_chunk(runner.initial_carry(), 0, STEPS, True, steering)
    mjx_full = {k: np.asarray(v)[0] for k, v in mjx_full.items()}
    assert np.allclose(mjx_full["steering"] * 30 - 15, steering, atol=1e-4)
    touching = np.flatnonzero(c_full["contact"].max(axis=1) | mjx_full["contact"].max(axis=1))
    first = touching[0] if len(touching) else STEPS
    assert first > 50
    pose_err = np.abs(mjx_full["pose"][:, :2] - c_full["pose"][:, :2]).max(axis=1)
    ray_err = np.abs(mjx_full["distance"] - c_full["distance"])
    dist_err = ray_err.max(axis=1)
    print(f"{name}: first contact at step {first}; before it pose {pose_err[:first].max():.1e} m, "
          f"distance {dist_err[:first].max():.1e}; after it pose {pose_err.max():.1e} m, "
          f"distance {dist_err.max():.1e}, {(ray_err > 0.02).mean():.2%} of readings beyond 0.02")
    assert pose_err[:first].max() < 1e-4 and dist_err[:first].max() < 1e-4
    assert pose_err.max() < 0.01 and (ray_err <= 0.02).mean() > 0.99
    assert (mjx_full["colour"] == c_full["colour"]).mean() > 0.98
    assert (mjx_full["contact"] == c_full["contact"]).mean() > 0.98

