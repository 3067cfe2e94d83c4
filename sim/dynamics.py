"""Targets and dynamic obstacles (array-API code, shared by both backends; any leading batch
axes on the robot position and the state)."""

from __future__ import annotations

from rcnav.mjcf.constants import HIDDEN_Z, OBSTACLE_HALF_HEIGHT

from .params import WorldParams
from .xputil import clip


def box_gap(xp, xy, centre, half):
    """Distance from points to axis-aligned boxes (negative inside): (..., 1 or K, 2) -> (..., K)."""
    q = xp.abs(xy - centre) - half
    outside = xp.sqrt((xp.maximum(q, 0.0) ** 2).sum(axis=-1))
    return outside + xp.minimum(q.max(axis=-1), 0.0)


def target_step(xp, p: WorldParams, xy, timer):
    """Captures a visible target the robot reaches; a captured target is put back in its
    place after ``refractory_steps``. ``xy`` (..., 2); ``timer`` (..., nT) counts down; 0 means visible.

    Returns:
      (timer, mocap_pos): the new timers and the (..., nT, 3) positions of the target bodies.
    """
    if p.target_xy.shape[0] == 0:
        return timer, xp.zeros(xy.shape[:-1] + (0, 3), xp.float32)
    dist = xp.sqrt(((p.target_xy - xy[..., None, :]) ** 2).sum(axis=-1))
    captured = (timer == 0) & (dist < p.capture_radius)
    timer = xp.where(captured, p.refractory_steps, xp.maximum(timer - 1, 0)).astype(xp.int32)
    z = xp.where(timer == 0, p.target_half, HIDDEN_Z)     # a target box stands on the floor
    return timer, xp.concatenate([xp.broadcast_to(p.target_xy, z.shape + (2,)), z[..., None]], axis=-1)


def obstacle_step(xp, p: WorldParams, xy, s, direction, visible, uniform):
    """Moves the dynamic obstacles one step.

    Patrol obstacles go back and forth along p0-p1; one that would move towards the robot
    while the robot is within its clearance turns back instead (and waits if it cannot),
    so it never pushes the robot. Blink obstacles toggle with probability
    ``obstacle_toggle`` per step (exponential intervals) and never appear within their
    clearance of the robot.

    Args:
      xy: (..., 2) robot position. s: (..., K) position along the segment in [0, 1].
      direction: (..., K) +1 or -1. visible: (..., K) bool. uniform: (..., K) U(0, 1) draws.

    Returns:
      (s, direction, visible, mocap_pos (..., K, 3)).
    """
    if p.obstacle_p0.shape[0] == 0:
        return s, direction, visible, xp.zeros(xy.shape[:-1] + (0, 3), xp.float32)
    seg = p.obstacle_p1 - p.obstacle_p0
    xy = xy[..., None, :]                                  # (..., 1, 2) against (K, 2)
    centre = p.obstacle_p0 + s[..., None] * seg
    near = box_gap(xp, xy, centre, p.obstacle_half) - p.radius < p.obstacle_clearance
    towards = ((xy - centre) * seg).sum(axis=-1) * direction > 0
    direction = xp.where(near & towards, -direction, direction)
    blocked = near & (((xy - centre) * seg).sum(axis=-1) * direction > 0)
    moved = xp.where(blocked, s, s + direction * p.obstacle_step)
    direction = xp.where(moved > 1, -1.0, xp.where(moved < 0, 1.0, direction))
    s = xp.where(p.obstacle_blink, s, clip(xp, moved, 0.0, 1.0))
    toggled = xp.where(uniform < p.obstacle_toggle, ~visible, visible)
    visible = xp.where(p.obstacle_blink, toggled & (visible | ~near), True)
    centre = p.obstacle_p0 + s[..., None] * seg
    z = xp.where(visible, OBSTACLE_HALF_HEIGHT, HIDDEN_Z)
    return s, direction, visible, xp.concatenate([centre, z[..., None]], axis=-1)
