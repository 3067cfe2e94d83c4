"""The MJX ray pass over the geoms within sensor range of the robot (a broad phase for rays).

``mjx.ray`` tests every geom of the model against every ray: 17 rays x 42 geoms each step
in ``maze64``, about half of the whole step on a GPU. A ray can only give a reading from
a geom closer than ``radius + sensor range`` to the chassis centre (``readings.in_range``),
so each robot position needs only the geoms near it. :class:`RayCandidates` tabulates
them once per world on a grid of robot positions: the static geoms, and the mocap
obstacles and targets swept over the region their dynamics keep them in
(:func:`world_regions`); :func:`cast` then runs ``mjx.ray``'s own per-geom intersection
functions (``ray_geom``), frame mapping, filters and argmin over the candidates of the
robot's cell plus any geom that could be anywhere.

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

from rcnav.mjcf import constants as C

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
    """Candidate geoms per grid cell of robot positions, per geom type (the static geoms
    and those of bodies that move within a known region), and the geoms that can be
    anywhere (always tested)."""
    origin: np.ndarray        # (2,) world xy of the grid's corner
    shape: tuple[int, int]    # cells along x, y
    tabled: dict              # geom type -> (cells, K) int32 geom ids, -1 = padding
    always: dict              # geom type -> (n,) int32 geom ids tested from every cell

    @classmethod
    def build(cls, model: mujoco.MjModel, robot_body: int, reach: float,
              regions: dict[int, tuple] | None = None) -> "RayCandidates":
        """``reach``: the farthest distance from the ray origin that gives a reading.

        ``regions``: body id -> (lo, hi) xy corners of the box its origin stays in, for
        bodies that move by translation only (mocap obstacles along their patrol, targets
        in their place); their geoms join the per-cell tables, swept over that box. The
        geoms of other moving bodies are tested from every cell."""
        regions = regions or {}
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        visible = _visible(model, robot_body)
        body = model.geom_bodyid
        welded = model.body_weldid[body] == 0
        swept = np.isin(body, list(regions)) & ~welded
        tabled = np.nonzero(visible & (welded | swept))[0]
        anywhere = np.nonzero(visible & ~welded & ~swept)[0]
        reach = reach + MARGIN
        # each tabled geom's box: its centre's range (a point if static) grown by its extent
        box_lo, box_hi = [], []
        for g in tabled:
            centre, half = data.geom_xpos[g, :2], _aabb_half(model, data, g)
            if swept[g]:
                offset = centre - data.xpos[body[g], :2]
                lo, hi = (np.asarray(v, np.float64) + offset for v in regions[int(body[g])])
            else:
                lo = hi = centre
            box_lo.append(lo - half - MARGIN * swept[g])
            box_hi.append(hi + half + MARGIN * swept[g])
        box_lo, box_hi = np.array(box_lo).reshape(-1, 2), np.array(box_hi).reshape(-1, 2)
        if tabled.size:
            lo, hi = box_lo.min(0) - reach, box_hi.max(0) + reach
        else:
            lo = hi = np.zeros(2)
        shape = tuple(int(n) for n in np.maximum(np.ceil((hi - lo) / CELL), 1))
        # gap between each cell's square and each geom's box, per axis, then Euclidean
        ix, iy = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
        cell_lo = lo + CELL * np.stack([ix.ravel(), iy.ravel()], -1)            # (cells, 2)
        tables: dict = {}
        if tabled.size:
            gap = np.maximum(0.0, np.maximum(box_lo[None] - (cell_lo + CELL)[:, None],
                                             cell_lo[:, None] - box_hi[None]))
            near = np.hypot(gap[..., 0], gap[..., 1]) <= reach                 # (cells, geoms)
            for t in np.unique(model.geom_type[tabled]):
                of_type = model.geom_type[tabled] == t
                k = max(int(near[:, of_type].sum(1).max()), 1)
                table = np.full((near.shape[0], k), -1, np.int32)
                for c, row in enumerate(near[:, of_type]):
                    ids = tabled[of_type][row]
                    table[c, :ids.size] = ids
                tables[int(t)] = table
        always = {int(t): anywhere[model.geom_type[anywhere] == t].astype(np.int32)
                  for t in np.unique(model.geom_type[anywhere])}
        return cls(lo.astype(np.float64), shape, tables, always)

    @property
    def max_candidates(self) -> int:
        return sum(t.shape[1] for t in self.tabled.values()) + sum(a.size for a in self.always.values())

    def cell(self, xy):
        """Flat index of the grid cell of a robot position (clipped to the grid: beyond
        it, no tabled geom is in reach, so any cell's candidates give the same readings)."""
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
    groups = [(t, jnp.asarray(table)[cell]) for t, table in candidates.tabled.items()]
    groups += [(t, jnp.asarray(ids)) for t, ids in candidates.always.items()]
    groups.sort(key=lambda g: g[0])        # mjx.ray's order of types (ties go to the first)
    dists, ids = [], []
    for geom_type, id_ in groups:
        safe = jnp.maximum(id_, 0)
        xmat, xpos, size = d.geom_xmat[safe], d.geom_xpos[safe], m.geom_size[safe]
        local_pnt = jax.vmap(lambda x, y: x.T @ (pnt - y))(xmat, xpos)          # (K, 3)
        # x.T @ v of every geom and ray as products and sums (as a dot, a GPU ran it as a cuBLAS
        # matmul of (K 3, 3) x (3, R) per robot: 3.1 of maze64's 35.4 ns per env-step on an H200)
        local_vec = (xmat[:, None, :, :] * vecs[None, :, :, None]).sum(axis=2)    # (K, R, 3)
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


def world_regions(world) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """The regions of a world's mocap bodies for :meth:`RayCandidates.build`: a patrol
    obstacle's centre stays on its segment p0-p1, a blinking one at p0, a target at its
    place (``dynamics.obstacle_step`` / ``target_step``; hidden ones wait below the floor,
    out of every ray's way, at the same xy)."""
    model, ids, p = world.model, world.ids, world.params
    body_of_mocap = {int(model.body_mocapid[b]): b for b in range(model.nbody) if model.body_mocapid[b] >= 0}
    regions = {}
    for k, mocap in enumerate(ids.obstacle_mocap):
        ends = np.stack([p.obstacle_p0[k], p.obstacle_p1[k]]).astype(np.float64)
        regions[body_of_mocap[int(mocap)]] = (ends.min(0), ends.max(0))
    for k, mocap in enumerate(ids.target_mocap):
        xy = np.asarray(p.target_xy[k], np.float64)
        regions[body_of_mocap[int(mocap)]] = (xy, xy)
    return regions
