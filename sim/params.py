"""World parameters as arrays: the static input of every pure step function.

Built once per world on the host (:func:`world_params`); a NamedTuple of numpy
arrays, so it is a pytree that the MJX backend moves to the device unchanged.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from rcnav.mjcf import constants as C
from rcnav.mjcf.labels import label_grid
from rcnav.mjcf.spec import WorldSpec
from rcnav.mjcf.world import ModelIds


class WorldParams(NamedTuple):
    ray_angles: np.ndarray      # (17,) rad, -pi/2 (right) .. +pi/2 (left)
    ray_degrees: np.ndarray     # (17,) the same in degrees
    ray_sin: np.ndarray         # (17,) sin of the ray angles
    radius: np.ndarray          # () robot radius [m]
    sensor_range: np.ndarray    # () [m]
    noise_sigma: np.ndarray     # () std of noise on normalised distance
    speed: np.ndarray           # () forward speed [m/s]
    timestep: np.ndarray        # () [s]
    max_turn_deg: np.ndarray    # () steering limit per step
    geom_class: np.ndarray      # (ngeom + 1,) int32 class of each geom; the last entry (index -1,
                                # "no hit") is CLASS_NOTHING
    colour_code: np.ndarray     # (4,) colour reading of each class
    label_grid: np.ndarray      # (ny, nx) int32 location id, -1 on walls
    label_resolution: np.ndarray  # () [m]
    event_p0: np.ndarray        # (E, 2)
    event_p1: np.ndarray        # (E, 2)
    event_normal: np.ndarray    # (E, 2) unit normal of each line, along its crossing direction
    event_steps: np.ndarray     # (E,) int32 label duration in control steps
    target_xy: np.ndarray       # (nT, 2)
    target_half: np.ndarray     # () half size of the target boxes [m]
    capture_radius: np.ndarray  # ()
    refractory_steps: np.ndarray  # () int32
    obstacle_blink: np.ndarray  # (K,) bool: blink (True) or patrol (False)
    obstacle_p0: np.ndarray     # (K, 2)
    obstacle_p1: np.ndarray     # (K, 2)
    obstacle_half: np.ndarray   # (K, 2) half sizes of the boxes
    obstacle_step: np.ndarray   # (K,) patrol advance per step, as a fraction of the segment
    obstacle_toggle: np.ndarray  # (K,) blink probability of a toggle per step
    obstacle_clearance: np.ndarray  # (K,)
    side_switching: np.ndarray  # () 1 where the walls form islands (loops): the explorer's side
                                # switches (circling and random) on


def host_params(p: WorldParams) -> WorldParams:
    """The parameters for numpy code on the host: floats as float64 arrays and Python floats.

    Mixed float32 / Python-float arithmetic on numpy scalars is slow; float64 is not, and
    the C backend works in double precision anyway.
    """
    def convert(x):
        if x.dtype.kind != "f":
            return x
        return float(x) if x.ndim == 0 else x.astype(np.float64)
    host = WorldParams(*(convert(np.asarray(x)) for x in p))
    # the ray angles from the degrees in double precision (the degrees are exact in float32)
    return host._replace(ray_angles=np.radians(np.asarray(p.ray_degrees, np.float64)))


def world_params(spec: WorldSpec, ids: ModelIds, resample_factor: int) -> WorldParams:
    """Collects the arrays of a world (float32, int32)."""
    f = np.float32
    grid = label_grid(spec)
    p0 = np.array([e.p0 for e in spec.events], f).reshape(-1, 2)
    p1 = np.array([e.p1 for e in spec.events], f).reshape(-1, 2)
    seg = p1 - p0
    normal = np.stack([-seg[:, 1], seg[:, 0]], axis=1) if len(seg) else seg
    direction = np.array([e.direction for e in spec.events], f).reshape(-1, 2)
    flip = np.sign(np.sum(normal * direction, axis=1, keepdims=True))
    if len(seg) and np.any(flip == 0):
        raise ValueError(f"world {spec.name!r}: an event direction is parallel to its line")
    normal = normal * flip
    normal = normal / np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    obs = spec.obstacles
    length = np.array([max(np.hypot(o.p1[0] - o.p0[0], o.p1[1] - o.p0[1]), 1e-9) for o in obs], f)
    return WorldParams(
        ray_angles=np.radians(C.RAY_ANGLES_DEG).astype(f), ray_degrees=C.RAY_ANGLES_DEG.astype(f),
        ray_sin=np.sin(np.radians(C.RAY_ANGLES_DEG)).astype(f),
        radius=f(spec.robot.radius), sensor_range=f(spec.sensors.range),
        noise_sigma=f(spec.sensors.noise_sigma), speed=f(spec.robot.speed),
        timestep=f(spec.timestep), max_turn_deg=f(spec.robot.max_turn_deg),
        geom_class=np.append(ids.geom_class, C.CLASS_NOTHING).astype(np.int32), colour_code=C.COLOUR_CODE.astype(f),
        label_grid=grid.label.astype(np.int32), label_resolution=f(grid.resolution),
        event_p0=p0, event_p1=p1, event_normal=normal.astype(f),
        event_steps=np.array([e.duration * resample_factor for e in spec.events], np.int32),
        target_xy=np.array(spec.target_points, f).reshape(-1, 2),
        target_half=f(spec.targets.half_size), capture_radius=f(spec.targets.capture_radius),
        refractory_steps=np.int32(spec.targets.refractory_steps),
        obstacle_blink=np.array([o.kind == "blink" for o in obs], bool),
        obstacle_p0=np.array([o.p0 for o in obs], f).reshape(-1, 2),
        obstacle_p1=np.array([o.p1 for o in obs], f).reshape(-1, 2),
        obstacle_half=np.array([o.half_size for o in obs], f).reshape(-1, 2),
        obstacle_step=(np.array([o.speed for o in obs], f) * f(spec.timestep) / length).astype(f)
        if obs else np.zeros(0, f),
        obstacle_toggle=np.array([1.0 / o.mean_interval_steps if o.kind == "blink" else 0.0
                                  for o in obs], f),
        obstacle_clearance=np.array([o.clearance for o in obs], f),
        side_switching=f(spec.wall_islands > 0),
    )
