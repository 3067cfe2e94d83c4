"""Labels of a pose: location point and events (array-API code, shared by both backends; any
leading batch axes on positions and state)."""

from __future__ import annotations

from .params import WorldParams
from .xputil import clip


def location_label(xp, p: WorldParams, xy):
    """Id of the nearest reachable location point (``mjcf.labels``), -1 where none."""
    ny, nx = p.label_grid.shape
    cell = clip(xp, (xy / p.label_resolution).astype(xp.int32), 0, xp.array([nx - 1, ny - 1]))
    return p.label_grid[cell[..., 1], cell[..., 0]]


def event_step(xp, p: WorldParams, prev_xy, xy, event_id, timer):
    """Detects trigger-line crossings and keeps the label for its duration.

    A line is crossed when the signed distance along its normal goes from < 0 to >= 0
    while the position projects onto the segment. The label is then the line's id for
    ``event_steps`` control steps, the crossing step included.

    Returns:
      (event_id, timer, label): the state to carry and this step's label (0 = none).
    """
    n_events = p.event_p0.shape[0]
    if n_events == 0:
        zero = xp.zeros(xy.shape[:-1], xp.int32)
        return zero, zero, zero
    seg = p.event_p1 - p.event_p0
    prev_xy, xy = prev_xy[..., None, :], xy[..., None, :]          # (..., 1, 2) against (E, 2)
    before = ((prev_xy - p.event_p0) * p.event_normal).sum(axis=-1)
    after = ((xy - p.event_p0) * p.event_normal).sum(axis=-1)
    t = ((xy - p.event_p0) * seg).sum(axis=-1) / (seg * seg).sum(axis=-1)
    crossed = (before < 0) & (after >= 0) & (t >= 0) & (t <= 1)
    new_id = xp.where(crossed, xp.arange(1, n_events + 1, dtype=xp.int32), 0).max(axis=-1)
    timer = xp.where(new_id > 0, p.event_steps[xp.maximum(new_id - 1, 0)],
                     xp.maximum(timer - 1, 0)).astype(xp.int32)
    event_id = xp.where(new_id > 0, new_id, event_id).astype(xp.int32)
    return event_id, timer, xp.where(timer > 0, event_id, 0).astype(xp.int32)
