"""Trajectories harvested side by side (``reservoir.lanes``): the packing, and the states
against a float64 NumPy loop that runs each trajectory alone from the zero state."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rcnav import reservoir as R
from rcnav.reservoir import lanes as L
from rcnav.reservoir.chunks import padded, spans
from rcnav.reservoir.nested import chunk_resets

from test_reservoir import N_IN, numpy_esn, smooth_inputs


@pytest.fixture(autouse=True)
def strict_ranks():
    with jax.numpy_rank_promotion("raise"):
        yield


def flags(n, starts):
    out = np.zeros(n, bool)
    out[list(starts)] = True
    return out


@pytest.mark.parametrize("n, starts, size", [
    (300, (0, 40, 41, 42, 170), 300),       # unequal, one-sample trajectories, whole sequence
    (300, (0, 40, 41, 42, 170), 64),        # the same in chunks: trajectories continue across chunks
    (320, tuple(range(0, 320, 40)), 96),    # a batch dataset's equal trajectories, chunks cut them
    (300, (0, 64, 100), 64),                # a trajectory starting at a chunk's first sample
])
def test_packing_holds_every_sample_once_in_order(n, starts, size):
    cut = spans(n, size)
    plans = L.plan(flags(n, starts), cut, size)
    assert plans is not None
    assert len({p.take.shape for p in plans}) == 1           # one compiled shape for every chunk
    for (a, b), p in zip(cut, plans):
        width, lanes = p.take.shape
        real = p.take < size
        # each sample of the chunk in exactly one lane step, and ``put`` points back at it
        np.testing.assert_array_equal(np.sort(p.take[real]), np.arange(b - a))
        np.testing.assert_array_equal(p.take.reshape(-1)[p.put[:b - a]], np.arange(b - a))
        assert np.all(p.put[b - a:] == width * lanes)            # padding: the zero state
        # a lane runs forward through its samples, with a reset exactly at each trajectory start
        chunk_flags = flags(n, starts)[a:b]
        for lane in range(lanes):
            t = p.take[real[:, lane], lane]
            steps = np.flatnonzero(real[:, lane])
            assert np.all(np.diff(steps) == 1) and (len(steps) == 0 or steps[0] == 0)
            jumps = np.flatnonzero(np.diff(t) != 1) + 1
            assert np.all(chunk_flags[t[jumps]])                 # a new segment starts a trajectory
            assert np.all(p.reset[steps[jumps], lane])           # ... and drops the state it finds
            if lane > 0 and len(t):
                assert p.reset[0, lane]                          # only lane 0 takes the carried state
            inside = np.setdiff1d(np.arange(1, len(t)), jumps)
            np.testing.assert_array_equal(p.reset[steps[inside], lane], chunk_flags[t[inside]])
        assert p.take[0, 0] == 0 and p.reset[0, 0] == chunk_flags[0]   # the carried state enters lane 0


def test_one_trajectory_keeps_the_one_scan_harvest():
    assert L.plan(None, [(0, 100)], 100) is None
    assert L.plan(flags(100, (0,)), [(0, 50), (50, 100)], 50) is None
    resets = chunk_resets(100, (0, 50), [(0, 50), (50, 100)], 50)       # one trajectory per chunk
    assert all(not isinstance(r, L.Lanes) for r in resets)


@pytest.mark.parametrize("size", [500, 97])
def test_lanes_equal_each_trajectory_alone_in_float64(size):
    n, starts = 500, (0, 120, 121, 260, 400)
    u = smooth_inputs(n, 4)
    res = jax.tree.map(lambda x: x[0], R.make_reservoirs(jax.random.PRNGKey(5), 1, N_IN))
    hyper = R.Hyperparameters(spectral_radius=0.9, input_scaling=1.5, leak_rate=0.6, bias_input=0.2)
    bounds = list(starts) + [n]
    w = np.asarray(res.w_unit, np.float64) * hyper.spectral_radius
    ref = np.concatenate([numpy_esn(res.w_in, w, u[a:b], hyper.leak_rate, hyper.input_scaling, hyper.bias_input)
                          for a, b in zip(bounds[:-1], bounds[1:])])
    one_scan, _ = R.harvest(res, hyper, jnp.asarray(u), resets=jnp.asarray(flags(n, starts)))
    cut = spans(n, size)
    got, x = [], jnp.zeros((res.w_unit.shape[0],), jnp.float32)
    harvest = jax.jit(lambda u, x, rs: R.harvest(res, hyper, u, x, resets=rs)[0])
    for (a, b), rs in zip(cut, chunk_resets(n, starts, cut, size)):
        assert isinstance(rs, L.Lanes)
        states = harvest(jnp.asarray(padded(u, a, b, size)), x, rs)
        x = states[b - a - 1]
        got.append(np.asarray(states)[:b - a])
        assert np.all(np.asarray(states)[b - a:] == 0)            # padding rows: zero states
    got = np.concatenate(got)
    np.testing.assert_allclose(got, ref, atol=2e-5)
    np.testing.assert_allclose(got, np.asarray(one_scan), atol=1e-6)
