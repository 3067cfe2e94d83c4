"""Where the robot can go: the floor its body fits on, connected with its start.

The layout is resampled into ``k`` x ``k`` sub-cells per cell, ``k`` odd so that every cell
centre (starts, location points and targets sit there) is a sub-cell centre. A sub-cell is
open when the robot centred on it stays clear of every wall cell: its clearance (the
Euclidean distance transform of the wall mask, less half a sub-cell, since walls are whole
cells whose nearest sub-cell centre lies half a sub-cell inside) exceeds the robot's
radius. Along the grid axes the clearance is exact (a one-cell passage has exactly half a
cell); towards wall corners it is within half a sub-cell (``cell_size / 2k``). A robot that
exactly fills a passage touches both walls, so such a passage is closed. The open sub-cells
4-connected with the start's form the reachable floor. Obstacles are not counted: they
move or blink, and none is placed to wall a room off.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from .spec import WALL, WorldSpec

MAX_SUBCELLS = 2048        # per side of the resampled grid (k shrinks for big layouts, to 3)
TOLERANCE = 1e-9           # [m] clearance rounding: a robot exactly filling a passage stays "touching"


@dataclasses.dataclass(frozen=True)
class Reach:
    """The reachable floor of a world on its sub-cell grid."""
    open: np.ndarray           # (rows*k, cols*k) bool: the robot centred here touches no wall
    home: np.ndarray           # (rows*k, cols*k) bool: open and connected with the start
    k: int                     # sub-cells per cell and side (odd)
    cell_size: float
    rows: int

    def subcell(self, x: float, y: float) -> tuple[int, int]:
        """The sub-cell holding (x, y) (a cell centre is a sub-cell centre: no rounding at issue)."""
        h = self.cell_size / self.k
        i = self.rows * self.k - 1 - math.floor(y / h)
        return min(max(i, 0), self.open.shape[0] - 1), min(max(math.floor(x / h), 0), self.open.shape[1] - 1)

    def fits(self, x: float, y: float) -> bool:
        """The robot centred at (x, y) touches no wall."""
        return bool(self.open[self.subcell(x, y)])

    def enters(self, row: int, col: int) -> bool:
        """The robot's centre can reach some point of layout cell (row, col)."""
        k = self.k
        return bool(self.home[row * k:(row + 1) * k, col * k:(col + 1) * k].any())

    def within(self, x: float, y: float, radius: float) -> bool:
        """The robot's centre can come within ``radius`` of (x, y)."""
        h = self.cell_size / self.k
        i, j = self.subcell(x, y)
        n = int(math.ceil(radius / h)) + 1
        rows = np.arange(max(i - n, 0), min(i + n + 1, self.home.shape[0]))
        cols = np.arange(max(j - n, 0), min(j + n + 1, self.home.shape[1]))
        cy = (self.rows * self.k - 1 - rows + 0.5) * h          # sub-cell centres
        cx = (cols + 0.5) * h
        near = (cx[None, :] - x) ** 2 + (cy[:, None] - y) ** 2 <= radius ** 2
        return bool((self.home[np.ix_(rows, cols)] & near).any())


@functools.lru_cache(maxsize=64)
def reach(spec: WorldSpec) -> Reach:
    """The reachable floor of ``spec`` (cached per world)."""
    from scipy import ndimage

    walls = np.array([[ch == WALL for ch in line] for line in spec.layout])
    rows, cols = walls.shape
    k = int(max(3, min(9, MAX_SUBCELLS // max(rows, cols))))
    k -= 1 - k % 2                                     # odd
    h = spec.cell_size / k
    fine = np.repeat(np.repeat(walls, k, axis=0), k, axis=1)
    clearance = ndimage.distance_transform_edt(~fine) * h - h / 2
    open_ = clearance > spec.robot.radius + TOLERANCE
    components, _ = ndimage.label(open_)
    probe = Reach(open_, open_, k, spec.cell_size, rows)
    start = components[probe.subcell(*spec.start_point)]
    home = (components == start) if start else np.zeros_like(open_)
    for a in (open_, home):
        a.flags.writeable = False
    return Reach(open_, home, k, spec.cell_size, rows)
