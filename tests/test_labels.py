"""Location labels are the nearest *reachable* point; event lines fire once, in one direction."""

import numpy as np

from rcnav.mjcf.labels import geodesic_distances, label_grid
from rcnav.mjcf.spec import parse_world
from rcnav.sim import labels
from rcnav.sim.params import host_params

# Two rooms side by side, joined only at the bottom. A point just left of the middle
# wall is closer (straight line) to the right room's point, but nearer along the floor
# to the left one.
LAYOUT = """
#########
#...#...#
#.L.#.L.#
#...#...#
#..S....#
#########
"""


def spec():
    return parse_world({"name": "two", "cell_size": 0.5, "layout": LAYOUT}, "two")


def test_nearest_reachable_not_nearest_straight():
    s = spec()
    grid = label_grid(s)
    left, right = s.location_points
    res = grid.resolution
    x, y = 1.95, left[1] + 0.25                     # just left of the wall (x in [2.0, 2.5])
    assert np.hypot(x - right[0], y - right[1]) < np.hypot(x - left[0], y - left[1]) + 1.5
    assert grid.label[int(y / res), int(x / res)] == 0
    assert grid.label[int(y / res), int(2.6 / res)] == 1
    assert grid.label[int(0.25 / res), int(0.25 / res)] == -1   # a wall cell
    d = geodesic_distances(s)
    assert d[0, 1] > np.hypot(right[0] - left[0], right[1] - left[1]) + 0.9


def test_location_label_lookup_matches_grid(worlds):
    w = worlds("maze64")
    p = host_params(w.params)
    for i, (x, y) in enumerate(w.spec.location_points):
        assert labels.location_label(np, p, np.array([x, y])) == i


def test_event_line_crossing(worlds):
    w = worlds("corridor")
    p = host_params(w.params)
    e2 = w.spec.events[1]                     # x = 2.2, crossed going right
    event_id, timer, out = np.int32(0), np.int32(0), []
    path = [(2.013 + 0.05 * k, 0.5) for k in range(9)] + [(2.413 - 0.05 * k, 0.5) for k in range(9)]
    prev = np.array(path[0])
    for xy in path:
        event_id, timer, label = labels.event_step(np, p, prev, np.array(xy), event_id, timer)
        out.append(int(label))
        prev = np.array(xy)
    first_right = out.index(2)
    assert path[first_right][0] >= e2.p0[0] > path[first_right - 1][0]
    assert 4 in out[out.index(2):]            # coming back left is event 4, not 2
    # the label lasts `duration` resampled samples
    assert int(p.event_steps[1]) == e2.duration * 100
