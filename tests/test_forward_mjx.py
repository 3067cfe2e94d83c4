"""``forward_mjx``: the unrolled factor and solves against ``cho_factor``/``cho_solve`` and
float64 NumPy; the step's stages as MJX's to the bit with them off, within float32 rounding
with them on (rollouts: tests/test_solve_mjx.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rcnav.sim import forward_mjx
from rcnav.sim.backend_mjx import mjx_model
from rcnav.sim.mjx_import import load_mjx
from test_mjx_movers import random_robots

pytestmark = pytest.mark.mjx


@pytest.mark.parametrize("n", [1, 3, 6])
def test_cholesky_and_solve_against_jax_and_float64(n):
    rng = np.random.default_rng(n)
    g = rng.normal(size=(200, n, n))
    a = (g @ np.swapaxes(g, 1, 2) + 0.1 * np.eye(n)).astype(np.float32)
    b = rng.normal(size=(200, n)).astype(np.float32)
    u = np.asarray(jax.jit(jax.vmap(forward_mjx.cholesky))(a))
    want = np.asarray(jax.vmap(lambda x: jax.scipy.linalg.cho_factor(x)[0])(a))
    np.testing.assert_array_equal(np.tril(u, -1), 0)                       # upper, zeros below
    np.testing.assert_allclose(u, want, rtol=2e-5, atol=2e-5)
    np.testing.assert_allclose(np.swapaxes(u, 1, 2).astype(np.float64) @ u, a, rtol=1e-5, atol=1e-5)
    x = np.asarray(jax.jit(jax.vmap(forward_mjx.cho_solve))(u, b))
    exact = np.linalg.solve(a.astype(np.float64), b.astype(np.float64)[..., None])[..., 0]
    scale = np.abs(exact).max(axis=-1, keepdims=True) * np.linalg.cond(a.astype(np.float64))[:, None]
    assert (np.abs(x - exact) <= 1e-6 * scale + 1e-7).all()
    np.testing.assert_allclose(x, np.asarray(jax.vmap(lambda c, y: jax.scipy.linalg.cho_solve((c, False), y))(want, b)),
                               rtol=1e-3, atol=1e-4)


def test_cholesky_of_an_indefinite_matrix_is_nan():
    u = np.asarray(forward_mjx.cholesky(jnp.array([[1.0, 2.0], [2.0, 1.0]])))
    assert np.isnan(u[1, 1])


def _stages(model, d, mjx, stages):
    """A step's stages from ``stages`` (forward_mjx or mjx): (after the acceleration stage,
    after the integrator)."""
    d = stages.fwd_position(model, d)
    d = mjx.fwd_velocity(model, d)
    d = mjx.fwd_actuation(model, d)
    d = stages.fwd_acceleration(model, d)
    return d, stages.implicit(model, mjx.solve(model, d))


@pytest.mark.slow
@pytest.mark.parametrize("small", [False, True])
def test_stages_are_mjx_stages(worlds, monkeypatch, small):
    # 256 robots at random poses and velocities in maze64_moving, some pressing on walls
    mjx = load_mjx()
    monkeypatch.setattr(forward_mjx, "SMALL_FACTOR", small)
    world = worlds("maze64_moving")
    model = mjx.put_model(mjx_model(world))
    qpos, qvel = random_robots(world, 256, seed=2, velocities=True)

    def both(q, v):
        d = mjx.make_data(model).replace(qpos=q, qvel=v)
        return _stages(model, d, mjx, forward_mjx), _stages(model, d, mjx, mjx)

    got, want = jax.jit(jax.vmap(both))(qpos, qvel)
    assert int((np.asarray(want[0]._impl.contact.dist) < 0).any(axis=1).sum()) > 10   # robots touching
    for (path, a), b in zip(jax.tree_util.tree_leaves_with_path(want), jax.tree.leaves(got)):
        a, b, name = np.asarray(a), np.asarray(b), jax.tree_util.keystr(path)
        if small and np.issubdtype(a.dtype, np.floating):
            np.testing.assert_allclose(b, a, rtol=1e-4, atol=1e-5, err_msg=name)
        else:
            np.testing.assert_array_equal(b, a, err_msg=name)

