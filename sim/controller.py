"""The reactive explorer (array-API code, shared by both backends).

Constant forward speed; each step the heading changes by an adjustment in
[-max_turn, +max_turn] degrees (paper sec. 3), the sum of:

- avoidance: repulsion from walls and obstacles closer than ``safe_distance``;
- front: a turn when walls or obstacles block the front (|angle| <= 22.5 deg), away from
  the followed side unless that side is open;
- wall following on one side (``side``: +1 right, -1 left): keeps the wall seen by the
  +-90 and +-67.5 degree rays of that side parallel and at ``follow_distance`` from the
  rim, turning round wall ends. In a maze without loops one side tours every room; it is
  the explorer's systematic part. An obstacle those rays see is part of the followed side
  (a box beside a wall is a bump in it), so that it never reads as an opening: read as one,
  a box on the followed side turned the robot towards it, round it and back into the pocket
  it came from (maze64_moving, trajectory seeds 0-4: 1.8-8.8 % of the samples loitered
  when it did, 0.6-2.3 % now; bench/results/exp5-5traj-quick-cpu2.md).
- side switches, only in worlds whose walls form islands (``WorldParams.side_switching``,
  from the layout; a loop-free world is toured completely by one side's wall), which make
  it cover worlds with loops and open rooms: (a) a follower
  that circles a wall component (an island) turns by -360 degrees per lap on its followed
  side; a leaky integral of its own steering (``turned``, time constant
  ``circling_steps``) below ``-circling_deg`` switches the side, so it leaves the island
  along the wall opposite; (b) at random, once per ``switch_steps`` steps on average
  (explicit uniform draws), the side flips and a new *lane* is drawn, an extra follow
  distance in [0, ``lane_max``): corridors between islands are reached, and in open rooms
  the robot sweeps a band at that distance from the walls (in corridors narrower than the
  lane it keeps to the far side), so the middle of a room is visited too.
- attraction: towards visible targets (replacing wall following while one is seen);
- wander: an Ornstein-Uhlenbeck process driven by explicit noise, so that the robot
  does not settle into one exact cycle.

It reads only its own sensors and steering, never the pose or the map (of its world it is told
one fact, fixed before the run: whether the walls form islands).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from rcnav.mjcf.constants import CLASS_OBSTACLE, CLASS_TARGET, CLASS_WALL

from .params import WorldParams
from .xputil import clip


_COS67, _SIN67 = math.cos(math.radians(67.5)), math.sin(math.radians(67.5))


class ControllerParams(NamedTuple):
    safe_distance: float = 0.12    # [m] from the rim
    avoid_gain: float = 20.0       # [deg/step]
    front_distance: float = 0.25   # [m]
    front_gain: float = 12.0       # [deg/step]
    follow_distance: float = 0.15  # [m] rim to the followed wall
    follow_gain: float = 10.0      # [deg/step per m]
    follow_angle_gain: float = 0.1   # [deg/step per deg]
    follow_max: float = 1.2        # [deg/step]: turning radius >= 0.2 m round a wall end
    open_distance: float = 0.4     # [m] the followed side counts as open beyond this
    lost_steps: int = 150          # steps without the followed wall after which it counts as lost
    search_turn: float = 0.25      # [deg/step] drift to the followed side while the wall is lost
    circling_steps: float = 2000.0  # time constant of the turn integral [steps]
    circling_deg: float = 300.0    # turn integral (on the followed side) that switches the side
    switch_steps: float = 20000.0  # mean steps between random side switches (0: none)
    lane_max: float = 0.2          # [m] largest extra follow distance drawn at a random switch
    target_gain: float = 0.3       # [deg/step per deg]
    wander_decay: float = 0.05     # OU rate per step
    wander_sigma: float = 0.15     # OU noise [deg/step]


class ExplorerState(NamedTuple):
    wander: object        # () OU state [deg]
    wall_memory: object   # () int32 steps since the followed wall was last seen
    side: object          # () float32 +1: right wall followed, -1: left
    turned: object        # () float32 leaky integral of the steering [deg]
    lane: object          # () float32 extra follow distance [m]


def initial_explorer(xp) -> ExplorerState:
    return ExplorerState(wander=xp.zeros((), xp.float32), wall_memory=xp.zeros((), xp.int32),
                         side=xp.ones((), xp.float32), turned=xp.zeros((), xp.float32),
                         lane=xp.zeros((), xp.float32))


def steer(xp, p: WorldParams, c: ControllerParams, distance, hit_class, s: ExplorerState,
          wander_noise, switch_uniform):
    """One control decision.

    Args (any leading batch axes ``...``, the same on every argument):
      distance: (..., 17) normalised distance readings. hit_class: (..., 17) classes seen.
      s: the explorer's state, each field (...).
      wander_noise: (...) standard normal draws. switch_uniform: (...) uniform [0, 1) draws.

    Returns:
      (turn_deg, state): the steering adjustment and the new state.
    """
    angle = p.ray_degrees
    metres = distance * p.sensor_range
    wall = hit_class == CLASS_WALL
    repulsive = wall | (hit_class == CLASS_OBSTACLE)
    push = repulsive * xp.maximum(1.0 - metres / c.safe_distance, 0.0)
    avoid = -c.avoid_gain * (push * push * p.ray_sin).sum(axis=-1)
    # masked readings: the sensor range where the ray sees no object of the kind
    front = (metres[..., 6:11] + ~repulsive[..., 6:11] * p.sensor_range).min(axis=-1)   # |angle| <= 22.5
    blocked = c.front_gain * xp.maximum(1.0 - front / c.front_distance, 0.0)
    # The followed wall as the line through the hits of that side's 90 and 67.5 degree rays
    # (from the chassis centre; a ray that sees no wall or obstacle reads as far away): its
    # angle to the heading (> 0: converging) and its distance from the centre. Rays 0 and 2
    # are -90 and -67.5 degrees (right), 16 and 14 their mirror images (left).
    far = p.sensor_range + p.radius
    centre = xp.where(repulsive, metres + p.radius, far)  # (..., 17) hit distance from the centre
    right = s.side > 0
    c90 = xp.where(right, centre[..., 0], centre[..., 16])
    c67 = xp.where(right, centre[..., 2], centre[..., 14])
    dx, dy = c67 * _COS67, c90 - c67 * _SIN67
    wall_angle = xp.degrees(xp.arctan2(dy, dx))
    wall_distance = c90 * dx / xp.sqrt(dx * dx + dy * dy)
    side_open = wall_distance - p.radius > c.open_distance + s.lane
    # Steps since the followed wall was last seen: round a wall end the robot turns towards
    # it sharply; having lost the wall for long it only drifts that way, so that it does not
    # circle in open space but finds the next wall.
    wall_memory = xp.where(side_open, xp.minimum(s.wall_memory + 1, c.lost_steps), 0)
    following = wall_memory < c.lost_steps
    limit = xp.where(following, c.follow_max, c.search_turn)
    # in the followed side's frame: > 0 turns away from the followed wall
    follow = clip(xp, c.follow_angle_gain * wall_angle
                  - c.follow_gain * (wall_distance - p.radius - c.follow_distance - s.lane),
                  -limit, c.follow_max)
    # A blocked front turns the robot away from the followed side, or towards it where the
    # wall it follows has just opened (the right- or left-hand rule).
    blocked = xp.where(side_open & following, -blocked, blocked)
    target = hit_class == CLASS_TARGET
    n_target = target.sum(axis=-1)
    attract = c.target_gain * (target * angle).sum(axis=-1) / xp.maximum(n_target, 1)
    wander = (1.0 - c.wander_decay) * s.wander + c.wander_sigma * wander_noise
    turn = avoid + s.side * blocked + xp.where(n_target > 0, attract, s.side * follow) + wander
    turn = clip(xp, turn, -p.max_turn_deg, p.max_turn_deg)
    # Side switches: circling an island on the followed side, or at random.
    turned = (1.0 - 1.0 / c.circling_steps) * s.turned + turn
    # (both only where the walls form islands: in a tree maze a run of right turns -- round a
    # wall end, then into two side passages -- reads as circling, and one side tours it all)
    circling = (s.side * turned < -c.circling_deg) & (p.side_switching > 0)
    chance = p.side_switching / c.switch_steps if c.switch_steps > 0 else 0.0 * p.side_switching
    drawn = switch_uniform < chance
    switch = circling | drawn
    side = xp.where(switch, -s.side, s.side).astype(xp.float32)
    # a random switch also draws the lane (the triggering draw rescaled: uniform on [0, 1))
    lane = xp.where(drawn, c.lane_max * switch_uniform / xp.maximum(chance, 1e-30), s.lane).astype(xp.float32)
    state = ExplorerState(wander=wander, wall_memory=xp.where(switch, 0, wall_memory).astype(xp.int32),
                          side=side, turned=xp.where(switch, 0.0, turned).astype(xp.float32), lane=lane)
    return turn, state
