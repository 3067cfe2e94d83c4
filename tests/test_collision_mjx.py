"""``collision_mjx``: the culls as passes pick ``top_k``'s indices, and its collision is
``mjx.collision`` to the bit on robots pressing on walls and boxes."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rcnav.sim.backend_mjx import mjx_model
from rcnav.sim.collision_mjx import collision, smallest
from rcnav.sim.mjx_import import load_mjx
from test_mjx_movers import random_robots

pytestmark = pytest.mark.mjx

# NaNs of both signs, among them the two whose negation is the extreme integer key
EXTREME_NANS = np.array([0x7FFFFFFF, 0xFFFFFFFF, 0x7FC00001], np.uint32).view(np.float32)
SPECIAL = np.concatenate([np.array([0.0, -0.0, 1.0, -1.0, 0.5, np.inf, -np.inf, np.nan, -np.nan], np.float32),
                          EXTREME_NANS])


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_smallest_picks_top_k_indices_with_ties_zeros_and_nans(dtype):
    rng = np.random.default_rng(0)
    with jax.enable_x64(dtype == np.float64):
        for trial in range(24):
            n = int(rng.integers(2, 48))
            k = min(int(rng.integers(1, 20)), n)                      # past MAX_PASSES too
            if trial % 3 == 0:
                values = rng.choice(SPECIAL, n)                       # many ties, signed zeros, NaNs of both signs
            elif trial % 3 == 1:
                values = np.round(rng.normal(size=n), 1)             # ties among ordinary values
            else:
                values = rng.normal(size=n)
            values = jnp.asarray(values.astype(dtype))
            want = jax.lax.top_k(-values, k)[1]
            np.testing.assert_array_equal(np.asarray(jax.jit(smallest, static_argnums=1)(values, k)),
                                          np.asarray(want), err_msg=f"{values} k={k}")


@pytest.mark.slow
def test_collision_is_mjx_collision_to_the_bit(worlds):
    mjx = load_mjx()
    world = worlds("maze64_moving")
    model = mjx.put_model(mjx_model(world))
    qpos = random_robots(world, 512, seed=1)

    def both(q):
        d = mjx.make_data(model).replace(qpos=q)
        d = mjx.kinematics(model, d)
        return mjx.collision(model, d)._impl.contact, collision(model, d)._impl.contact

    want, got = jax.jit(jax.vmap(both))(qpos)
    assert int((np.asarray(want.dist) < 0).any(axis=1).sum()) > 20          # robots that touch something
    for (path, a), b in zip(jax.tree_util.tree_leaves_with_path(want), jax.tree.leaves(got)):
        np.testing.assert_array_equal(np.asarray(b), np.asarray(a), err_msg=jax.tree_util.keystr(path))

