"""``solve_mjx.step`` (the constraint solve only for the robots that need it) against
``mjx.step``: the same rollouts to the bit, through all three of its branches (no robot
unsolved, a few solved apart, more than its capacity: the whole batch), with MJX's inertia
factor; with ``forward_mjx``'s unrolled one, the same rollouts within float32 rounding."""

import jax
import numpy as np
import pytest

from rcnav.sim import forward_mjx, solve_mjx
from test_mjx_movers import STEPS, assert_rollouts_within_rounding, movers_world, run

pytestmark = [pytest.mark.slow, pytest.mark.mjx]   # not in the fast subset (-m 'not slow')

BATCH = 16


def test_compact_solve_is_mjx_step_to_the_bit(monkeypatch):
    # the solve's split alone, the inertia's factor as MJX's: to the bit; then with
    # forward_mjx's unrolled factor (the default): within float32 rounding
    monkeypatch.setattr(forward_mjx, "SMALL_FACTOR", False)
    monkeypatch.setattr(solve_mjx, "CAPACITY_FRACTION", 1 / 8)     # capacity 2 of 16: every branch runs
    branches = []
    plain = solve_mjx.branch

    def recorded(unsolved, capacity):                              # each step's branch, as it runs
        index = plain(unsolved, capacity)
        jax.debug.callback(lambda i: branches.append(int(i)), index)
        return index

    monkeypatch.setattr(solve_mjx, "branch", recorded)
    world = movers_world()
    assert solve_mjx.compacts(world.model) is False                # the world model keeps its sensor pass
    (chunks_c, carry_c), (chunks_w, carry_w) = (run(world, "geoms", seed=5, batch=BATCH, compact_solve=c)
                                                for c in (True, False))
    counts = np.bincount(branches, minlength=3)
    assert counts.sum() == STEPS and (counts > 20).all(), counts  # nobody, a few apart, the whole batch
    for (full_c, resets_c), (full_w, resets_w) in zip(chunks_c, chunks_w):
        np.testing.assert_array_equal(resets_c, resets_w)
        assert full_c.keys() == full_w.keys()
        for key in full_c:
            np.testing.assert_array_equal(full_c[key], full_w[key], err_msg=key)
    for a, b in zip(carry_c, carry_w):
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)

    monkeypatch.setattr(forward_mjx, "SMALL_FACTOR", True)
    chunks_s, _ = run(world, "geoms", seed=5, batch=BATCH, compact_solve=True)
    assert_rollouts_within_rounding(chunks_s, chunks_w)
