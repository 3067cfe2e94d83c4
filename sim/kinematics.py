"""Differential-drive kinematics (array-API code, shared by both backends; any leading batch axes)."""

from __future__ import annotations

from .params import WorldParams
from .xputil import stack_last


def wheel_speeds(xp, p: WorldParams, turn_deg):
    """Wheel speeds (left, right) [m/s] that turn the heading by ``turn_deg`` in one step
    at the constant forward speed (axle = 2 radius)."""
    omega = xp.radians(turn_deg) / p.timestep
    return stack_last(xp, [p.speed - omega * p.radius, p.speed + omega * p.radius])


def base_velocity(xp, p: WorldParams, heading, wheels):
    """Planar base joint velocities (vx, vy, yaw rate) of the wheel speeds."""
    left, right = wheels[..., 0], wheels[..., 1]
    v = 0.5 * (left + right)
    omega = (right - left) / (2 * p.radius)
    return stack_last(xp, [v * xp.cos(heading), v * xp.sin(heading), omega])
