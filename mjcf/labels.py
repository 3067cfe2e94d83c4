"""Location labels: the nearest location point *reachable* from a position.

The floor is rasterised at ``cell_size / subdivisions``; a multi-source Dijkstra over
the 8-connected raster (scipy.sparse.csgraph) gives, for every raster cell, the
location point with the shortest path to it that does not cross a wall. The label of
a position is then a table look-up (``sim.labels.location_label``), cheap in both
backends. Wall cells get -1.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from .spec import WALL, WorldSpec


@dataclasses.dataclass(frozen=True)
class LabelGrid:
    """``label[iy, ix]`` is the location id of the raster cell whose lower-left corner is
    ``(ix * resolution, iy * resolution)`` (row 0 at the bottom); -1 on walls."""
    label: np.ndarray           # (ny, nx) int32
    distance: np.ndarray        # (ny, nx) geodesic distance to that point [m], inf on walls
    resolution: float


def _free_raster(spec: WorldSpec, subdivisions: int) -> np.ndarray:
    walls = np.array([[ch == WALL for ch in line] for line in spec.layout])[::-1]  # row 0 = bottom
    return ~np.repeat(np.repeat(walls, subdivisions, axis=0), subdivisions, axis=1)


def _raster_graph(free: np.ndarray):
    ny, nx = free.shape
    index = np.arange(ny * nx).reshape(ny, nx)
    rows, cols, weights = [], [], []
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        y0, y1 = max(0, -dy), ny - max(0, dy)
        x0, x1 = max(0, -dx), nx - max(0, dx)
        here = (slice(y0, y1), slice(x0, x1))
        there = (slice(y0 + dy, y1 + dy), slice(x0 + dx, x1 + dx))
        ok = free[here] & free[there]
        if dx and dy:   # no diagonal step past a wall corner
            ok &= free[y0 + dy:y1 + dy, x0:x1] & free[y0:y1, x0 + dx:x1 + dx]
        rows.append(index[here][ok])
        cols.append(index[there][ok])
        weights.append(np.full(ok.sum(), np.hypot(dx, dy)))
    n = ny * nx
    graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    return graph.tocsr(), index


def label_grid(spec: WorldSpec, subdivisions: int = 4) -> LabelGrid:
    """Computes the geodesic nearest-location-point raster of a world."""
    free = _free_raster(spec, subdivisions)
    res = spec.cell_size / subdivisions
    points = np.array(spec.location_points, float).reshape(-1, 2)
    if len(points) == 0:
        return LabelGrid(np.where(free, -1, -1).astype(np.int32), np.full(free.shape, np.inf), res)
    graph, index = _raster_graph(free)
    sources = [index[int(y / res), int(x / res)] for x, y in points]
    dist, _, source = dijkstra(graph, directed=False, indices=sources, min_only=True,
                               return_predecessors=True)
    lookup = {s: i for i, s in enumerate(sources)}
    label = np.array([lookup.get(s, -1) for s in source], np.int32).reshape(free.shape)
    label[~free] = -1
    dist = (dist * res).reshape(free.shape)
    dist[~free] = np.inf
    return LabelGrid(label, dist, res)


def geodesic_distances(spec: WorldSpec, subdivisions: int = 4) -> np.ndarray:
    """(n_points, n_points) shortest path lengths between location points [m]."""
    free = _free_raster(spec, subdivisions)
    res = spec.cell_size / subdivisions
    graph, index = _raster_graph(free)
    sources = [index[int(y / res), int(x / res)] for x, y in spec.location_points]
    dist = dijkstra(graph, directed=False, indices=sources)
    return dist[:, sources] * res
