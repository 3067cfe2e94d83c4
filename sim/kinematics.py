"""Differential-drive kinematics (array-API code, shared by both backends)."""

from __future__ import annotations

from .params import WorldParams


def wheel_speeds(xp, p: WorldParams, turn_deg):
    """Wheel speeds (left, right) [m/s] that turn the heading by ``turn_deg`` in one step
    at the constant forward speed (axle = 2 radius)."""
    omega = xp.radians(turn_deg) / p.timestep
    return xp.array([p.speed - omega * p.radius, p.speed + omega * p.radius])


def base_velocity(xp, p: WorldParams, heading, wheels):
    """Planar base joint velocities (vx, vy, yaw rate) of the wheel speeds."""
    v = 0.5 * (wheels[0] + wheels[1])
    omega = (wheels[1] - wheels[0]) / (2 * p.radius)
    return xp.array([v * xp.cos(heading), v * xp.sin(heading), omega])
