"""Maze generators: perfect mazes are spanning trees; expansion keeps connectivity."""

import numpy as np
from scipy.ndimage import label

from rcnav.mjcf.mazes import expand, labmaze_layout, perfect_maze
from rcnav.mjcf.spec import parse_world


def test_perfect_maze_is_a_tree():
    compact = perfect_maze(6, 5, seed=3)
    g = np.array([list(r) for r in compact]) != "#"
    rooms = g[1::2, 1::2].sum()
    passages = g.sum() - rooms
    assert rooms == 30 and passages == rooms - 1           # connected + edges = nodes - 1
    assert label(g)[1] == 1


def test_expand_makes_a_valid_world():
    layout = expand(perfect_maze(3, 3, seed=0))
    assert len(layout) == 3 * 3 + 4 and sum(r.count("L") for r in layout) == 9
    spec = parse_world({"name": "m", "cell_size": 0.2, "layout": "\n".join(layout),
                        "robot": {"start_location": 4}}, "m")
    free = np.array([[c != "#" for c in r] for r in spec.layout])
    assert label(free)[1] == 1


def test_labmaze_layout_uses_our_characters():
    rows = labmaze_layout(11, 13, seed=1)
    assert len(rows) == 11 and len(rows[0]) == 13
    assert set("".join(rows)) <= {"#", "."}
    assert set(rows[0]) == {"#"}


def test_hall_and_the_development_set():
    from rcnav.mjcf.mazes import HAND_MAZES, dev_suite, hall, maze_spec, suite

    assert hall(3, 5) == HAND_MAZES["pillars"]
    spec = maze_spec("h", hall(2, 3))
    assert len(spec.location_points) == 6 and spec.wall_islands == 2     # a pillar per inner corner
    dev = dev_suite()
    assert not set(dev) & set(suite())                                   # apart from the suite
    layouts = {spec.layout for spec in suite().values()}
    assert all(spec.layout not in layouts for spec in dev.values())      # and no layout of it
    assert all(spec.wall_islands > 0 for spec in dev.values())
