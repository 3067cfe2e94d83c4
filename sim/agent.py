"""Everything in a control step except the physics, written once for both backends.

A backend calls :func:`world_step` (targets, obstacles) with the pose at step t, sets
the mocap bodies it returns, casts the rays, then calls :func:`agent_step` (readings,
controller, labels), sets the base velocity it returns and steps the physics.

Every function takes any leading batch axes (the same on the pose, the draws and each
field of the state; the world parameters have none): the MJX backend vmaps one robot, the C
backend steps a batch of rollouts in lockstep (``backend_c.rollout_c_batch``).
"""

from __future__ import annotations

from typing import NamedTuple

from . import controller, dynamics, kinematics, labels, readings
from .params import WorldParams
from .schema import RECORDED
from .xputil import clip


class AgentState(NamedTuple):
    """The non-physics carry of a rollout."""
    wander: object          # () OU steering state [deg]          (controller.ExplorerState)
    wall_memory: object     # () int32 steps since the followed wall was last seen
    side: object            # () float32 +1: the right wall is followed, -1: the left
    turned: object          # () float32 leaky integral of the steering [deg]
    lane: object            # () float32 extra follow distance [m]
    event_id: object        # () int32 last event started
    event_timer: object     # () int32 steps its label still lasts
    target_timer: object    # (nT,) int32 refractory countdown, 0 = target in place
    obstacle_s: object      # (K,) position along the patrol segment
    obstacle_dir: object    # (K,) +1 / -1
    obstacle_visible: object  # (K,) bool
    prev_xy: object         # (2,) position at the previous step (for event lines)


# What one control step records (full rate): the recorded rows of ``schema.SCHEMA``, in its
# order (distance, colour, contact (17,); steering () in [0, 1]; pose (3,) x, y, heading;
# location, event () int; obstacles (K, 3) x, y, visible; targets (nT,) 1 where in place).
StepRecord = NamedTuple("StepRecord", [(name, object) for name in RECORDED])


def initial_state(xp, p: WorldParams, xy) -> AgentState:
    """The start state of robots at ``xy`` (..., 2)."""
    n_t, n_k = p.target_xy.shape[0], p.obstacle_p0.shape[0]
    xy = xp.asarray(xy, xp.float32)
    batch = xy.shape[:-1]
    explorer = {k: xp.broadcast_to(v, batch) for k, v in controller.initial_explorer(xp)._asdict().items()}
    return AgentState(
        **explorer, event_id=xp.zeros(batch, xp.int32),
        event_timer=xp.zeros(batch, xp.int32), target_timer=xp.zeros(batch + (n_t,), xp.int32),
        obstacle_s=xp.zeros(batch + (n_k,), xp.float32), obstacle_dir=xp.ones(batch + (n_k,), xp.float32),
        obstacle_visible=xp.ones(batch + (n_k,), bool), prev_xy=xy)


def world_step(xp, p: WorldParams, a: AgentState, xy, blink_uniform):
    """Updates targets and obstacles for the robot(s) at ``xy`` (..., 2).

    Returns:
      (state, target_mocap (..., nT, 3), obstacle_mocap (..., K, 3)).
    """
    target_timer, target_mocap = dynamics.target_step(xp, p, xy, a.target_timer)
    s, direction, visible, obstacle_mocap = dynamics.obstacle_step(
        xp, p, xy, a.obstacle_s, a.obstacle_dir, a.obstacle_visible, blink_uniform)
    a = a._replace(target_timer=target_timer, obstacle_s=s, obstacle_dir=direction,
                   obstacle_visible=visible)
    return a, target_mocap, obstacle_mocap


def agent_step(xp, p: WorldParams, c: controller.ControllerParams, a: AgentState, pose,
               ray_dist, ray_geom, touch, distance_noise, wander_noise, switch_uniform, obstacle_mocap,
               scripted_turn=None):
    """Readings, control decision and labels of one step.

    Args (leading batch axes ``...`` on all but the parameters):
      pose: (..., 3). ray_dist, ray_geom, touch, distance_noise: (..., 17).
      wander_noise, switch_uniform: (...). obstacle_mocap: (..., K, 3).
      scripted_turn: (...) steering adjustment [deg] that replaces the controller's (open loop).

    Returns:
      (state, base_velocity (..., 3), wheel_speeds (..., 2), record).
    """
    xy, heading = pose[..., :2], pose[..., 2]
    r = readings.sense(xp, p, ray_dist, ray_geom, touch, distance_noise)
    explorer = controller.ExplorerState(*(getattr(a, f) for f in controller.ExplorerState._fields))
    turn, explorer = controller.steer(xp, p, c, r.distance, r.hit_class, explorer, wander_noise, switch_uniform)
    if scripted_turn is not None:     # open loop: a given steering sequence replaces the controller
        turn = clip(xp, scripted_turn, -p.max_turn_deg, p.max_turn_deg)
    wheels = kinematics.wheel_speeds(xp, p, turn)
    qvel = kinematics.base_velocity(xp, p, heading, wheels)
    event_id, event_timer, event = labels.event_step(xp, p, a.prev_xy, xy, a.event_id, a.event_timer)
    record = StepRecord(
        distance=r.distance, colour=r.colour, contact=r.contact,
        steering=readings.steering_input(xp, p, turn), pose=pose,
        location=labels.location_label(xp, p, xy), event=event,
        obstacles=xp.concatenate([obstacle_mocap[..., :2], a.obstacle_visible[..., None]], axis=-1),
        targets=(a.target_timer == 0).astype(xp.uint8))
    a = a._replace(**explorer._asdict(), event_id=event_id, event_timer=event_timer, prev_xy=xy)
    return a, qvel, wheels, record
