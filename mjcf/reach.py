"""Where the robot can go: the floor its body fits on, connected with its start.

The layout is resampled into ``k`` x ``k`` sub-cells per cell; a sub-cell is open when its
centre lies farther than the robot's radius from every wall cell (the Euclidean distance
transform of the wall mask, less half a sub-cell: walls are whole cells, so the nearest
wall sub-cell centre lies half a sub-cell inside the wall). The open sub-cells that
4-connect with the start's form the reachable floor. Passages narrower than the robot's
diameter are closed; distances are exact to about a sub-cell (``cell_size / k``).
Obstacles are not counted: they move or blink, and none is ever placed to wall a room off.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from .spec import WALL, WorldSpec

MAX_SUBCELLS = 2048        # per side of the resampled grid (k shrinks for big layouts)


@dataclasses.dataclass(frozen=True)
class Reach:
    """The reachable floor of a world on its sub-cell grid."""
    open: np.ndarray           # (rows*k, cols*k) bool: the robot's centre fits here
    home: np.ndarray           # (rows*k, cols*k) bool: open and connected with the start
    k: int                     # sub-cells per cell and side
    cell_size: float
    rows: int

    def subcell(self, x: float, y: float) -> tuple[int, int]:
        h = self.cell_size / self.k
        i = self.rows * self.k - 1 - int(y // h)
        return min(max(i, 0), self.open.shape[0] - 1), min(max(int(x // h), 0), self.open.shape[1] - 1)

    def fits(self, x: float, y: float) -> bool:
        """The robot centred at (x, y) touches no wall."""
        return bool(self.open[self.subcell(x, y)])

    def reaches(self, x: float, y: float) -> bool:
        """The robot can drive from its start to (x, y)."""
        return bool(self.home[self.subcell(x, y)])


@functools.lru_cache(maxsize=64)
def reach(spec: WorldSpec) -> Reach:
    """The reachable floor of ``spec`` (cached per world)."""
    from scipy import ndimage

    walls = np.array([[ch == WALL for ch in line] for line in spec.layout])
    rows, cols = walls.shape
    k = int(max(2, min(8, MAX_SUBCELLS // max(rows, cols))))
    h = spec.cell_size / k
    fine = np.repeat(np.repeat(walls, k, axis=0), k, axis=1)
    clearance = ndimage.distance_transform_edt(~fine) * h - h / 2
    open_ = clearance > spec.robot.radius
    components, _ = ndimage.label(open_)
    r = Reach(open_, open_, k, spec.cell_size, rows)
    start = components[r.subcell(*spec.start_point)]
    home = (components == start) if start else np.zeros_like(open_)
    for a in (open_, home):
        a.flags.writeable = False
    return Reach(open_, home, k, spec.cell_size, rows)
