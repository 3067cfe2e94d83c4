"""The MJX ray pass over the geoms within sensor range of the robot (a broad phase for rays).

``mjx.ray`` tests every geom of the model against every ray: 17 rays x 42 geoms each step
in ``maze64``, about half of the whole step on a GPU. A ray can only give a reading from
a geom closer than ``radius + sensor range`` to the chassis centre (``readings.in_range``),
so each robot position needs only the static geoms near it. :class:`RayCandidates`
tabulates them once per world on a grid of robot positions; :func:`cast` then runs
``mjx.ray``'s own per-geom intersection functions (``ray_geom``), frame mapping, filters and
argmin over the static candidates of the robot's cell plus every geom that can move
(mocap obstacles and targets).

The readings equal ``mjx.ray``'s wherever a hit is within range (the nearest in-range geom
is always a candidate); beyond range, both read "nothing". ``tests/test_rays_mjx.py``
checks this against ``mjx.ray`` over random poses of every world.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjcf import constants as C

from .mjx_import import load_mjx

CELL = 0.1      # [m] side of a grid cell of robot positions
MARGIN = 0.01   # [m] added to the reach, against rounding at the cell boundaries
# the geom types mjx.ray intersects (it skips the others silently: cylinders, height fields)
RAY_TYPES = (mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE,
             mujoco.mjtGeom.mjGEOM_ELLIPSOID, mujoco.mjtGeom.mjGEOM_BOX)


def _visible(model: mujoco.MjModel, robot_body: int) -> np.ndarray:
    """The geoms ``mjx.ray`` would test for our rays (geom group, robot excluded, a type
    it intersects); a visible mesh is refused (its intersection needs the whole model)."""
    group = C.RAY_GEOMGROUP.astype(bool)[np.clip(model.geom_group, 0, mujoco.mjNGROUP - 1)]
    visible = group & (model.geom_bodyid != robot_body)
    meshes = np.nonzero(visible & (model.geom_type == mujoco.mjtGeom.mjGEOM_MESH))[0]
    if meshes.size:
        raise ValueError(f"geom {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(meshes[0]))!r}: "
                         "a mesh in a ray-visible group; the MJX ray pass takes primitives only")
    return visible & np.isin(model.geom_type, RAY_TYPES)


def _aabb_half(model: mujoco.MjModel, data: mujoco.MjData, g: int) -> np.ndarray:
    """Half extents of a conservative world-aligned box around geom ``g`` (x, y)."""
    if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
        return (np.abs(data.geom_xmat[g].reshape(3, 3)) @ model.geom_size[g])[:2]
    return np.full(2, model.geom_rbound[g])


@dataclasses.dataclass(frozen=True)
class RayCandidates:
    """Static candidate geoms per grid cell of robot positions, per geom type, and the
    geoms that can move (always tested)."""
    origin: np.ndarray        # (2,) world xy of the grid's corner
    shape: tuple[int, int]    # cells along x, y
    static: dict              # geom type -> (cells, K) int32 geom ids, -1 = padding
    dynamic: dict             # geom type -> (n,) int32 geom ids

    @classmethod
    def build(cls, model: mujoco.MjModel, robot_body: int, reach: float) -> "RayCandidates":
        """``reach``: the farthest distance from the ray origin that gives a reading."""
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        visible = _visible(model, robot_body)
        welded = model.body_weldid[model.geom_bodyid] == 0
        static_ids = np.nonzero(visible & welded)[0]
        dynamic_ids = np.nonzero(visible & ~welded)[0]
        reach = reach + MARGIN
        if static_ids.size:
            centre = data.geom_xpos[static_ids, :2]
            half = np.stack([_aabb_half(model, data, g) for g in static_ids])
            lo = (centre - half).min(0) - reach
            hi = (centre + half).max(0) + reach
        else:
            lo = hi = np.zeros(2)
        shape = tuple(int(n) for n in np.maximum(np.ceil((hi - lo) / CELL), 1))
        # gap between each cell's square and each geom's box, per axis, then Euclidean
        ix, iy = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
        cell_lo = lo + CELL * np.stack([ix.ravel(), iy.ravel()], -1)            # (cells, 2)
        static: dict = {}
        if static_ids.size:
            gap = np.maximum(0.0, np.maximum((centre - half)[None] - (cell_lo + CELL)[:, None],
                                             cell_lo[:, None] - (centre + half)[None]))
            near = np.hypot(gap[..., 0], gap[..., 1]) <= reach                 # (cells, geoms)
            for t in np.unique(model.geom_type[static_ids]):
                of_type = model.geom_type[static_ids] == t
                k = max(int(near[:, of_type].sum(1).max()), 1)
                table = np.full((near.shape[0], k), -1, np.int32)
                for c, row in enumerate(near[:, of_type]):
                    ids = static_ids[of_type][row]
                    table[c, :ids.size] = ids
                static[int(t)] = table
        dynamic = {int(t): dynamic_ids[model.geom_type[dynamic_ids] == t].astype(np.int32)
                   for t in np.unique(model.geom_type[dynamic_ids])}
        return cls(lo.astype(np.float64), shape, static, dynamic)

    @property
    def max_candidates(self) -> int:
        return sum(t.shape[1] for t in self.static.values()) + sum(d.size for d in self.dynamic.values())

    def cell(self, xy):
        """Flat index of the grid cell of a robot position (clipped to the grid: beyond
        it, no static geom is in reach, so any cell's candidates give the same readings)."""
        i = jnp.clip(jnp.floor((xy - self.origin) / CELL).astype(jnp.int32), 0,
                     jnp.array(self.shape, jnp.int32) - 1)
        return i[0] * self.shape[1] + i[1]


def cast(candidates: RayCandidates, m, d, pnt, vecs):
    """(distance, geom id) of each ray in ``vecs`` (R, 3) from ``pnt`` (3,), -1 where
    nothing is hit, tested against the candidate geoms of the cell of ``pnt``.

    ``mjx.ray``'s steps (its ``flg_static`` and ``bodyexclude`` are applied by the
    candidate tables), restricted to the candidates: each geom's frame, its type's
    intersection function, the alpha filter, the nearest hit."""
    ray_geom = load_mjx()._src.ray.ray_geom       # mjx.ray's per-geom functions
    cell = candidates.cell(pnt[:2])
    groups = [(t, jnp.asarray(table)[cell]) for t, table in candidates.static.items()]
    groups += [(t, jnp.asarray(ids)) for t, ids in candidates.dynamic.items()]
    groups.sort(key=lambda g: g[0])        # mjx.ray's order of types (ties go to the first)
    dists, ids = [], []
    for geom_type, id_ in groups:
        safe = jnp.maximum(id_, 0)
        xmat, xpos, size = d.geom_xmat[safe], d.geom_xpos[safe], m.geom_size[safe]
        local_pnt = jax.vmap(lambda x, y: x.T @ (pnt - y))(xmat, xpos)          # (K, 3)
        local_vec = jax.vmap(lambda x: jax.vmap(lambda v: x.T @ v)(vecs))(xmat)  # (K, R, 3)
        dist = jax.vmap(lambda s, p, vs: jax.vmap(lambda v: ray_geom(s, p, v, geom_type))(vs))(
            size, local_pnt, local_vec)                                           # (K, R)
        shown = (m.geom_matid[safe] != -1) | (m.geom_rgba[safe, 3] != 0)
        shown &= (m.geom_matid[safe] == -1) | (m.mat_rgba[m.geom_matid[safe], 3] != 0)
        dists.append(jnp.where((shown & (id_ >= 0))[:, None], dist, jnp.inf))
        ids.append(id_)
    if not ids:
        return jnp.full(vecs.shape[0], -1.0), jnp.full(vecs.shape[0], -1, jnp.int32)
    dists, ids = jnp.concatenate(dists), jnp.concatenate(ids)                   # (K, R), (K,)
    nearest = jnp.argmin(dists, axis=0)
    best = jnp.take_along_axis(dists, nearest[None], 0)[0]
    hit = jnp.isfinite(best)
    return jnp.where(hit, best, -1.0), jnp.where(hit, ids[nearest], -1)
