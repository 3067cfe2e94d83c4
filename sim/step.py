"""One control step, written once for both backends (array-API code: numpy or jax.numpy).

The order of a step: the physics guard; a scheduled kidnapping; targets and obstacles
move (``agent.world_step``); they are placed and the kinematics updated; the 17 rays are
cast from the chassis centre; the touch sensors are read; readings, controller and labels
(``agent.agent_step``); the base velocity and the wheel controls are set and the physics
steps. What touches a simulator goes through a small adapter, :class:`Physics`: the C
MuJoCo one (``backend_c.CPhysics``, an ``MjData`` changed in place) and the MJX one
(``backend_mjx.MjxPhysics``, pure functions of an ``mjx.Data``, vmapped over a batch).

One physics-guard policy for both: a state that is not finite or moves faster than
``MAX_SPEED`` is put back to the start (physics and agent state) before it senses
anything, so no NaN reaches a record, and the step is reported as a reset.
"""

from __future__ import annotations

from typing import Any, NamedTuple

from . import agent as A
from .controller import ControllerParams
from .params import WorldParams
from .xputil import stack_last

MAX_SPEED = 100.0          # |qvel| beyond this counts as an exploding state


class StepInputs(NamedTuple):
    """What a step draws from outside its carry (with the batch's leading axes ``...``)."""
    distance_noise: Any     # (..., 17) standard normal
    wander_noise: Any       # (...) standard normal
    blink_uniform: Any      # (..., K) uniform
    switch_uniform: Any     # (...) uniform
    kidnap: Any             # () int: move the robot(s) to this location point first; -1 or None: stay
    scripted_turn: Any = None   # (...) steering [deg] replacing the controller's (open loop)


class Physics:
    """The simulator side of a step. ``data`` is the backend's physics state (``MjData`` or
    ``mjx.Data``: the reads are the same for both); a backend implements the rest."""

    ids: Any                                                   # mjcf.ModelIds of the robot

    def pose(self, data):                                      # (3,) x, y, heading
        return data.qpos[self.ids.qpos_adr]

    def position(self, data):                                  # the generalised positions
        return data.qpos

    def velocity(self, data):                                  # the generalised velocities
        return data.qvel

    def touch(self, data):                                     # (17,) touch sensor values
        return data.sensordata[self.ids.touch_adr]

    # what each backend implements
    def restart(self, data, state, ok):                        # (data, state) of the start where not ok
        raise NotImplementedError

    def move_to(self, data, xy, moved):                        # data with the robot at xy where moved
        raise NotImplementedError

    def place(self, data, target_mocap, obstacle_mocap):       # data with them placed, kinematics updated
        raise NotImplementedError

    def cast(self, data, origin, directions):                  # (distance from the origin, geom id; -1: none)
        raise NotImplementedError

    def advance(self, data, base_velocity, wheels):            # data after one physics step
        raise NotImplementedError


def healthy(xp, qpos, qvel):
    """The guard's test, per robot (leading axes kept): finite positions (their sum is
    finite) and every speed below ``MAX_SPEED`` (a NaN speed fails the comparison)."""
    return xp.isfinite(xp.sum(qpos, axis=-1)) & (xp.max(xp.abs(qvel), axis=-1) < MAX_SPEED)


def ray_frame(xp, p: WorldParams, pose):
    """Origin (..., 3) and unit directions (..., 17, 3) of the rays of robots at ``pose``
    (..., 3): from the chassis centre at sensor height, along each rangefinder site's axis
    (the one place both backends and the renderer take them from)."""
    direction = pose[..., 2, None] + p.ray_angles
    directions = stack_last(xp, [xp.cos(direction), xp.sin(direction), xp.zeros_like(direction)])
    origin = stack_last(xp, [pose[..., 0], pose[..., 1], xp.full_like(pose[..., 0], p.radius)])
    return origin, directions


def control_step(xp, sim: Physics, p: WorldParams, c: ControllerParams, points, data, state: A.AgentState,
                 inputs: StepInputs):
    """One control step of one robot, or of a batch in lockstep (leading axes on the pose,
    the state and the draws; ``sim`` reads and writes the batch's physics).

    Args:
      points: (L, 2) location points (kidnapping targets).

    Returns:
      (data, state, record (``agent.StepRecord``), reset: whether the guard restarted it).
    """
    ok = healthy(xp, sim.position(data), sim.velocity(data))
    data, state = sim.restart(data, state, ok)
    if inputs.kidnap is not None and points.shape[0]:      # None: no kidnapping in this run (C)
        kidnap = xp.asarray(inputs.kidnap)
        moved = kidnap >= 0
        pose = sim.pose(data)
        xy = xp.where(moved[..., None], points[xp.maximum(kidnap, 0)], pose[..., :2])
        data = sim.move_to(data, xy, moved)
        state = state._replace(prev_xy=xp.where(moved[..., None], xy, state.prev_xy))
    pose = sim.pose(data)
    state, target_mocap, obstacle_mocap = A.world_step(xp, p, state, pose[..., :2], inputs.blink_uniform)
    data = sim.place(data, target_mocap, obstacle_mocap)
    dist, geom = sim.cast(data, *ray_frame(xp, p, pose))
    state, qvel, wheels, record = A.agent_step(
        xp, p, c, state, pose, dist, geom, sim.touch(data), inputs.distance_noise, inputs.wander_noise,
        inputs.switch_uniform, obstacle_mocap, inputs.scripted_turn)
    data = sim.advance(data, qvel, wheels)
    return data, state, record, ~ok
