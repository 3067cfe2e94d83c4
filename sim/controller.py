"""The reactive explorer (array-API code, shared by both backends).

Constant forward speed; each step the heading changes by an adjustment in
[-max_turn, +max_turn] degrees (paper sec. 3), the sum of:

- avoidance: repulsion from walls and obstacles closer than ``safe_distance``;
- front: a turn when walls or obstacles block the front (|angle| <= 22.5 deg), to the left
  unless the right side is open;
- right-wall following: keeps the right wall (seen by the -90 and -67.5 degree rays)
  parallel and at ``follow_distance`` from the rim, turning right round wall ends. In a maze without loops this tours every room; it is the
  explorer's systematic part. Obstacles are avoided, never followed.
- attraction: towards visible targets (replacing wall following while one is seen);
- wander: an Ornstein-Uhlenbeck process driven by explicit noise, so that the robot
  does not settle into one exact cycle.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from mjcf.constants import CLASS_OBSTACLE, CLASS_TARGET, CLASS_WALL

from .params import WorldParams
from .xputil import clip


_COS67, _SIN67 = math.cos(math.radians(67.5)), math.sin(math.radians(67.5))


class ControllerParams(NamedTuple):
    safe_distance: float = 0.12    # [m] from the rim
    avoid_gain: float = 20.0       # [deg/step]
    front_distance: float = 0.25   # [m]
    front_gain: float = 12.0       # [deg/step]
    follow_distance: float = 0.15  # [m] rim to the right wall
    follow_gain: float = 10.0      # [deg/step per m]
    follow_angle_gain: float = 0.1   # [deg/step per deg]
    follow_max: float = 1.2        # [deg/step]: turning radius >= 0.2 m round a wall end
    open_distance: float = 0.4     # [m] the right side counts as open beyond this
    lost_steps: int = 150          # steps without a right wall after which it counts as lost
    search_turn: float = 0.25      # [deg/step] right drift while the wall is lost
    target_gain: float = 0.3       # [deg/step per deg]
    wander_decay: float = 0.05     # OU rate per step
    wander_sigma: float = 0.15     # OU noise [deg/step]


def steer(xp, p: WorldParams, c: ControllerParams, distance, hit_class, wander, wall_memory,
          wander_noise):
    """One control decision.

    Args:
      distance: (17,) normalised distance readings. hit_class: (17,) classes seen.
      wander: () OU state [deg]. wall_memory: () int steps since the right wall was seen.
      wander_noise: () standard normal draw.

    Returns:
      (turn_deg, wander, wall_memory): the steering adjustment and the new states.
    """
    angle = p.ray_degrees
    metres = distance * p.sensor_range
    wall = hit_class == CLASS_WALL
    repulsive = wall | (hit_class == CLASS_OBSTACLE)
    push = repulsive * xp.maximum(1.0 - metres / c.safe_distance, 0.0)
    avoid = -c.avoid_gain * xp.dot(push * push, p.ray_sin)
    # masked readings: the sensor range where the ray sees no object of the kind
    front = (metres[6:11] + ~repulsive[6:11] * p.sensor_range).min()          # |angle| <= 22.5
    blocked = c.front_gain * xp.maximum(1.0 - front / c.front_distance, 0.0)
    # The right wall as the line through the hits of the -90 and -67.5 degree rays (from the
    # chassis centre; a ray that sees no wall reads as far away): its angle to the heading
    # (> 0: converging) and its distance from the centre.
    far = p.sensor_range + p.radius
    c90 = xp.where(wall[0], metres[0] + p.radius, far)
    c67 = xp.where(wall[2], metres[2] + p.radius, far)
    dx, dy = c67 * _COS67, c90 - c67 * _SIN67
    wall_angle = xp.degrees(xp.arctan2(dy, dx))
    wall_distance = c90 * dx / xp.sqrt(dx * dx + dy * dy)
    right_open = wall_distance - p.radius > c.open_distance
    # Steps since the right wall was last seen: round a wall end the robot turns right
    # sharply; having lost the wall for long it only drifts right, so that it does not
    # circle in open space but finds the next wall.
    wall_memory = xp.where(right_open, xp.minimum(wall_memory + 1, c.lost_steps), 0)
    following = wall_memory < c.lost_steps
    right_limit = xp.where(following, c.follow_max, c.search_turn)
    follow = clip(xp, c.follow_angle_gain * wall_angle
                  - c.follow_gain * (wall_distance - p.radius - c.follow_distance),
                  -right_limit, c.follow_max)
    # A blocked front turns the robot left, or right where the wall it follows has just
    # opened on the right (right-hand rule).
    blocked = xp.where(right_open & following, -blocked, blocked)
    target = hit_class == CLASS_TARGET
    n_target = target.sum()
    attract = c.target_gain * (target * angle).sum() / xp.maximum(n_target, 1)
    wander = (1.0 - c.wander_decay) * wander + c.wander_sigma * wander_noise
    turn = avoid + blocked + xp.where(n_target > 0, attract, follow) + wander
    return clip(xp, turn, -p.max_turn_deg, p.max_turn_deg), wander, wall_memory.astype(xp.int32)
