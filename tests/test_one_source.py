"""The step functions are one source of truth: the same code runs on numpy (C backend)
and under jax.jit (MJX backend) and agrees within float32 tolerance."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rcnav.sim import agent as A
from rcnav.sim.controller import ControllerParams
from rcnav.sim.params import host_params
from rcnav.sim.resample import resample_records


@pytest.mark.parametrize("name", ["corridor_blink", "maze64_moving", "ring"])
def test_agent_step_numpy_equals_jax(worlds, name):
    if name == "ring":        # walls with an island: the explorer's side switches are on
        from rcnav.mjcf.mazes import HAND_MAZES, maze_spec
        from rcnav.sim.world import make_world
        w = make_world(maze_spec("ring", HAND_MAZES["ring"]))
        c = ControllerParams(switch_steps=2.0, circling_steps=5.0, circling_deg=10.0)   # switches often
    else:
        w = worlds(name)
        c = ControllerParams()
    hp, jp = host_params(w.params), jax.tree.map(jnp.asarray, w.params)
    rng = np.random.default_rng(0)
    k = w.params.obstacle_p0.shape[0]

    @jax.jit
    def jax_step(state, pose, dist, geom, touch, n_dist, n_wander, n_switch, uniform):
        state, target_mocap, obstacle_mocap = A.world_step(jnp, jp, state, pose[:2], uniform)
        return A.agent_step(jnp, jp, c, state, pose, dist, geom, touch, n_dist, n_wander, n_switch, obstacle_mocap)

    state_np = A.initial_state(np, hp, np.array(w.spec.start_point))
    state_jx = A.initial_state(jnp, jp, jnp.array(w.spec.start_point))
    sides = set()
    for _ in range(20):
        x, y = w.spec.start_point
        pose = np.array([x + rng.normal(0, 0.05), y + rng.normal(0, 0.05), rng.uniform(-3, 3)])
        dist = rng.uniform(0.1, 2.0, 17)
        geom = rng.integers(-1, w.model.ngeom, 17).astype(np.int32)
        touch = rng.uniform(0, 1, 17) * (rng.random(17) < 0.2)
        n_dist, n_wander, n_switch, uniform = rng.normal(size=17), rng.normal(), rng.random(), rng.random(k)
        s1, tm, om = A.world_step(np, hp, state_np, pose[:2], uniform)
        s1, qv1, wh1, rec1 = A.agent_step(np, hp, c, s1, pose, dist, geom, touch, n_dist, n_wander, n_switch, om)
        s2, qv2, wh2, rec2 = jax_step(state_jx, *(jnp.asarray(v, jnp.float32 if np.asarray(v).dtype.kind == "f"
                                                               else None)
                                                   for v in (pose, dist, geom, touch, n_dist, n_wander, n_switch,
                                                             uniform)))
        np.testing.assert_allclose(np.asarray(qv2), qv1, rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(np.asarray(wh2), wh1, rtol=1e-4, atol=1e-5)
        for a, b in zip(rec1, rec2):
            np.testing.assert_allclose(np.asarray(b, np.float64), np.asarray(a, np.float64), rtol=1e-4, atol=1e-5)
        for f in ("wander", "wall_memory", "side", "turned", "lane"):
            np.testing.assert_allclose(np.asarray(getattr(s2, f), np.float64), np.asarray(getattr(s1, f), np.float64),
                                       rtol=1e-4, atol=1e-4, err_msg=f)
        sides.add(float(s1.side))
        state_np, state_jx = s1, s2
    assert name != "ring" or sides == {1.0, -1.0}      # both followers were exercised


def test_resampling_numpy_equals_jax():
    rng = np.random.default_rng(2)
    full = {"distance": rng.random((400, 17)).astype(np.float32), "colour": rng.random((400, 17)).astype(np.float32),
            "contact": (rng.random((400, 17)) < 0.1).astype(np.uint8), "steering": rng.random(400).astype(np.float32),
            "pose": rng.random((400, 3)).astype(np.float32), "location": rng.integers(-1, 64, 400).astype(np.int16),
            "event": rng.integers(0, 5, 400).astype(np.int8), "obstacles": rng.random((400, 2, 3)).astype(np.float32),
            "targets": rng.integers(0, 2, (400, 2)).astype(np.uint8)}
    a = resample_records(np, full, 100, 64, 4)
    b = jax.jit(lambda f: resample_records(jnp, f, 100, 64, 4))(full)
    for key in a:
        np.testing.assert_allclose(np.asarray(b[key]), a[key], rtol=1e-5, atol=1e-6, err_msg=key)


@pytest.mark.parametrize("name", ["corridor_blink", "maze64_moving"])
def test_leading_batch_axes_equal_a_vmap_in_jax(worlds, name):
    # the same functions take a batch axis in jax.numpy too (the C backend's lockstep path uses
    # it with numpy): a (B, ...) call equals vmapping the one-robot call
    w = worlds(name)
    jp, c = jax.tree.map(jnp.asarray, w.params), ControllerParams()
    rng = np.random.default_rng(1)
    b, k = 4, w.params.obstacle_p0.shape[0]
    x, y = w.spec.start_point
    pose = jnp.asarray(np.stack([[x + rng.normal(0, 0.05), y + rng.normal(0, 0.05), rng.uniform(-3, 3)]
                                 for _ in range(b)]), jnp.float32)
    draws = [jnp.asarray(v, jnp.float32) for v in (rng.uniform(0.1, 2.0, (b, 17)), rng.uniform(0, 1, (b, 17)),
                                                    rng.normal(size=(b, 17)), rng.normal(size=b), rng.random(b),
                                                    rng.random((b, k)))]
    dist, touch, n_dist, n_wander, n_switch, uniform = draws
    geom = jnp.asarray(rng.integers(-1, w.model.ngeom, (b, 17)), jnp.int32)

    def one(state, pose, dist, geom, touch, n_dist, n_wander, n_switch, uniform):
        state, _, obstacle_mocap = A.world_step(jnp, jp, state, pose[..., :2], uniform)
        return A.agent_step(jnp, jp, c, state, pose, dist, geom, touch, n_dist, n_wander, n_switch, obstacle_mocap)

    state = A.initial_state(jnp, jp, pose[:, :2])
    batched = jax.jit(one)(state, pose, dist, geom, touch, n_dist, n_wander, n_switch, uniform)
    mapped = jax.jit(jax.vmap(one))(state, pose, dist, geom, touch, n_dist, n_wander, n_switch, uniform)
    for a, m in zip(jax.tree.leaves(batched), jax.tree.leaves(mapped)):
        assert a.shape == m.shape
        np.testing.assert_allclose(np.asarray(a, np.float64), np.asarray(m, np.float64), rtol=1e-6, atol=1e-6)
