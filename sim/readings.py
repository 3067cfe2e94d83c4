"""Sensor post-processing shared by both backends (array-API code: numpy or jax.numpy).

Rays start at the chassis centre and run along each rangefinder site's axis, so a
hit at ``dist`` from the centre is ``dist - radius`` from the rim, which is what the
rim-mounted rangefinder sensor reads. Hits beyond the sensor range read as nothing
(``mj_multiRay``'s cutoff does not clamp what it returns; ``mjx.ray`` has none).
"""

from __future__ import annotations

from typing import NamedTuple

from .params import WorldParams
from .xputil import clip


class Readings(NamedTuple):
    distance: object   # (..., 17) normalised, noisy, in [0, 1]; 1 = nothing within range
    colour: object     # (..., 17) colour code of the class the ray hits (0 = nothing)
    contact: object    # (..., 17) 1 where the touch sensor feels a force
    hit_class: object  # (..., 17) int class of the hit object (the controller's view)


def normalised_distance(xp, p: WorldParams, ray_dist, ray_geom):
    """Distance from the rim over the sensor range, clipped to [0, 1]; no hit reads 1."""
    d = clip(xp, (ray_dist - p.radius) / p.sensor_range, 0.0, 1.0)
    return xp.where(ray_geom < 0, 1.0, d)


def in_range(xp, p: WorldParams, ray_dist, ray_geom):
    """Whether a ray hit something within the sensor range."""
    return (ray_geom >= 0) & (ray_dist - p.radius < p.sensor_range)


def sense(xp, p: WorldParams, ray_dist, ray_geom, touch, noise) -> Readings:
    """Turns raw ray casts and touch sensor values into the robot's readings.

    Args (any leading batch axes ``...``):
      ray_dist: (..., 17) distance from the chassis centre to the hit (any value where no hit).
      ray_geom: (..., 17) id of the hit geom, -1 for none.
      touch: (..., 17) touch sensor values (normal force).
      noise: (..., 17) standard normal draws for the distance noise.
    """
    hit_class = p.geom_class[xp.where(in_range(xp, p, ray_dist, ray_geom), ray_geom, -1)]
    clean = normalised_distance(xp, p, ray_dist, ray_geom)
    distance = clip(xp, clean + p.noise_sigma * noise, 0.0, 1.0)
    return Readings(distance=distance, colour=p.colour_code[hit_class],
                    contact=(touch > 0), hit_class=hit_class)


def steering_input(xp, p: WorldParams, turn_deg):
    """The steering adjustment mapped from [-max, +max] degrees to [0, 1]."""
    return ((turn_deg + p.max_turn_deg) / (2 * p.max_turn_deg))

