"""Readings against geometry: a robot in a known room reads the distances and colours
that ray-box geometry predicts, and the rangefinder sensors read the same."""

import math

import mujoco
import numpy as np
import pytest

from rcnav.mjcf import constants as C
from rcnav.mjcf.spec import parse_world
from rcnav.sim import readings
from rcnav.sim.backend_c import RayCaster
from rcnav.sim.step import ray_frame
from rcnav.sim.params import host_params
from rcnav.sim.world import make_world

ROOM = """
#######
#.....#
#.....#
#..S.T#
#.....#
#.....#
#######
"""


@pytest.fixture(scope="module")
def room():
    spec = parse_world({"name": "room", "cell_size": 0.5, "layout": ROOM,
                        "sensors": {"range": 2.0, "noise_sigma": 0.0}}, "room")
    return make_world(spec)


def expected_centre_distance(heading, angle):
    """Distance from (1.75, 1.75) to the walls of the free square [0.5, 3.0]^2, or the target."""
    a = heading + angle
    dx, dy = math.cos(a), math.sin(a)
    if abs(dy) < 1e-9 and dx > 0:      # due east: the target box (half size 0.08) at 1 m
        return 1.0 - 0.08, C.CLASS_TARGET
    hits = []
    for d, lo, hi in ((dx, 0.5, 3.0), (dy, 0.5, 3.0)):
        if abs(d) > 1e-9:
            hits.append(((hi if d > 0 else lo) - 1.75) / d)
    return min(h for h in hits if h > 0), C.CLASS_WALL


@pytest.mark.parametrize("heading_deg", [90.0, 180.0, -135.0])
def test_distance_and_colour_against_geometry(room, heading_deg):
    data = mujoco.MjData(room.model)
    heading = math.radians(heading_deg)
    data.qpos[room.ids.qpos_adr] = (1.75, 1.75, heading)
    mujoco.mj_forward(room.model, data)
    dist, geom = RayCaster(room).cast(data, *ray_frame(np, host_params(room.params), data.qpos[room.ids.qpos_adr]))
    p = host_params(room.params)
    r = readings.sense(np, p, dist, geom, np.zeros(17), np.zeros(17))
    for i, angle in enumerate(np.radians(C.RAY_ANGLES_DEG)):
        centre, kind = expected_centre_distance(heading, angle)
        want = min(max((centre - 0.1) / 2.0, 0.0), 1.0)
        assert r.distance[i] == pytest.approx(want, abs=1e-6)
        assert r.colour[i] == pytest.approx(C.COLOUR_CODE[kind] if want < 1 else 0.0)
    # the rim-mounted rangefinder sensors (in the exported model) read the same distance
    from rcnav import mjcf
    model = mjcf.compile_model(room.spec, rangefinders=True)
    ids = mjcf.model_ids(model)
    full = mujoco.MjData(model)
    full.qpos[ids.qpos_adr] = data.qpos[room.ids.qpos_adr]
    mujoco.mj_forward(model, full)
    assert room.ids.range_adr.size == 0 and ids.range_adr.size == 17
    sensor = full.sensordata[ids.range_adr]
    assert np.allclose(np.where(sensor < 0, -1, sensor), np.where(geom < 0, -1, dist - 0.1), atol=1e-9)


def test_target_colour_and_distance(room):
    data = mujoco.MjData(room.model)
    data.qpos[room.ids.qpos_adr] = (1.75, 1.75, 0.0)    # facing the target at (2.75, 1.75)
    mujoco.mj_forward(room.model, data)
    dist, geom = RayCaster(room).cast(data, *ray_frame(np, host_params(room.params), data.qpos[room.ids.qpos_adr]))
    r = readings.sense(np, host_params(room.params), dist, geom, np.zeros(17), np.zeros(17))
    front = C.N_RAYS // 2
    assert r.colour[front] == 1.0
    half = room.spec.targets.half_size
    assert dist[front] == pytest.approx(1.0 - half)
    assert r.distance[front] == pytest.approx((1.0 - half - 0.1) / 2.0)


def test_no_hit_reads_one_and_nothing(room):
    p = host_params(room.params)
    r = readings.sense(np, p, np.array([-1.0, 5.0, 0.5]), np.array([-1, 3, 3]), np.zeros(3), np.zeros(3))
    assert list(r.distance) == [1.0, 1.0, pytest.approx(0.2)]
    assert list(r.colour) == [0.0, 0.0, pytest.approx(1 / 3)]   # beyond range reads as nothing


def test_touch_sensor_feels_a_wall(room):
    data = mujoco.MjData(room.model)
    data.qpos[room.ids.qpos_adr] = (2.96, 1.2, 0.0)     # rim 0.06 beyond the east wall face
    mujoco.mj_forward(room.model, data)
    touch = data.sensordata[room.ids.touch_adr]
    front = C.N_RAYS // 2
    assert touch[front] > 0
    assert touch[0] == 0 and touch[-1] == 0
