"""The culled MJX ray pass (``sim.rays_mjx``) against ``mjx.ray`` over every geom.

Random robot poses over each world's whole area (inside walls too, and beyond them),
obstacles anywhere on their patrol segments and targets in their places, each shown or
hidden at random (the candidate tables the backend uses, ``world_regions``), and, with
no regions given, mocap bodies anywhere at all: wherever ``mjx.ray`` hits a geom within
sensor range, the culled pass hits the same geom at the same distance, bit for bit;
where ``mjx.ray`` reads nothing in range, so does the culled pass.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from rcnav import mjcf
from rcnav.mjcf import constants as C
from rcnav.sim import readings
from rcnav.sim.mjx_import import load_mjx
from rcnav.sim.rays_mjx import CELL, RayCandidates, cast, world_regions
from rcnav.sim.world import make_world

pytestmark = [pytest.mark.slow, pytest.mark.mjx]   # not in the fast subset (-m 'not slow')

POSES = 600


def mocap_where_dynamics_put_them(world, rng, n):
    """(n, nmocap, 3) mocap positions: obstacles along their segments, targets in place,
    each visible or hidden below the floor."""
    ids, p = world.ids, world.params
    pos = np.zeros((n, world.model.nmocap, 3), np.float32)
    for k, mocap in enumerate(ids.obstacle_mocap):
        u = rng.uniform(0, 1, (n, 1))
        pos[:, mocap, :2] = p.obstacle_p0[k] + u * (p.obstacle_p1[k] - p.obstacle_p0[k])
        pos[:, mocap, 2] = np.where(rng.uniform(size=n) < 0.8, C.OBSTACLE_HALF_HEIGHT, C.HIDDEN_Z)
    for k, mocap in enumerate(ids.target_mocap):
        pos[:, mocap, :2] = p.target_xy[k]
        pos[:, mocap, 2] = np.where(rng.uniform(size=n) < 0.8, p.target_half, C.HIDDEN_Z)
    return pos


@pytest.mark.parametrize("name", mjcf.world_names())
def test_culled_rays_equal_mjx_ray(name):
    mjx = load_mjx()
    world = make_world(name)
    ids, p = world.ids, world.params
    reach = float(p.radius + p.sensor_range)
    tables = RayCandidates.build(world.model, ids.robot_body, reach, world_regions(world))
    anywhere = RayCandidates.build(world.model, ids.robot_body, reach)    # mocap always tested
    assert tables.max_candidates < world.model.ngeom
    m = mjx.put_model(world.model)
    rng = np.random.default_rng(1)
    lo = tables.origin - 0.5                                   # half a metre beyond the grid too
    hi = tables.origin + CELL * np.array(tables.shape) + 0.5
    xy = rng.uniform(lo, hi, (2 * POSES, 2)).astype(np.float32)
    heading = rng.uniform(-np.pi, np.pi, 2 * POSES).astype(np.float32)
    # first half: mocap bodies where their dynamics put them; second half: anywhere
    mocap = np.concatenate([
        mocap_where_dynamics_put_them(world, rng, POSES),
        rng.uniform(np.r_[lo, 0.05], np.r_[hi, 0.15], (POSES, world.model.nmocap, 3)).astype(np.float32)])
    data0 = mjx.make_data(m)

    def passes(xy, heading, mocap):
        qpos = data0.qpos.at[ids.qpos_adr].set(jnp.r_[xy, heading])
        d = mjx.kinematics(m, data0.replace(qpos=qpos, mocap_pos=mocap))
        direction = heading + p.ray_angles
        vec = jnp.stack([jnp.cos(direction), jnp.sin(direction), jnp.zeros_like(direction)], -1)
        pnt = jnp.array([xy[0], xy[1], p.radius])
        every = jax.vmap(lambda v: mjx.ray(m, d, pnt, v, tuple(C.RAY_GEOMGROUP.tolist()), True,
                                           ids.robot_body))(vec)
        return every, cast(tables, m, d, pnt, vec), cast(anywhere, m, d, pnt, vec)

    every, culled, culled_anywhere = jax.device_get(jax.jit(jax.vmap(passes))(xy, heading, mocap))
    for (dist_a, geom_a), (dist_b, geom_b), rows in [(every, culled, slice(0, POSES)),
                                                     (every, culled_anywhere, slice(None))]:
        dist_a, geom_a, dist_b, geom_b = dist_a[rows], geom_a[rows], dist_b[rows], geom_b[rows]
        seen_a = readings.in_range(np, p, dist_a, geom_a)
        seen_b = readings.in_range(np, p, dist_b, geom_b)
        assert seen_a.mean() > 0.2                      # the poses do see walls
        np.testing.assert_array_equal(seen_a, seen_b)
        np.testing.assert_array_equal(geom_a[seen_a], geom_b[seen_a])
        np.testing.assert_array_equal(dist_a[seen_a], dist_b[seen_a])


def test_mesh_in_ray_groups_is_refused():
    spec = mujoco.MjSpec()
    spec.add_mesh(name="rock", uservert=[0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1])
    spec.worldbody.add_geom(name="rock", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="rock",
                            group=C.GROUP_OBSTACLE)
    body = spec.worldbody.add_body(name="robot")
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.1, 0, 0], group=C.GROUP_ROBOT)
    model = spec.compile()
    with pytest.raises(ValueError, match="'rock'.*mesh"):
        RayCandidates.build(model, 1, 1.0)
