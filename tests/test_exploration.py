"""Exploration figures against hand-made trajectories, and the explorer on worlds with loops
(a hand-written figure of eight, a random labmaze layout): full coverage, no trap."""

import numpy as np
import pytest

from rcnav.mjcf.mazes import HAND_MAZES, labmaze_layout, maze_spec
from rcnav.sim.backend_c import rollout_c
from rcnav.sim.config import RolloutConfig
from rcnav.sim.exploration import LOITER_RADIUS, LOITER_WINDOW, exploration_figures, loitering
from rcnav.sim.world import make_world


def test_loitering_of_hand_made_trajectories():
    t = np.arange(300)
    line = np.stack([0.4 * t, np.zeros_like(t)], axis=1).astype(float)        # 0.4 m per sample
    assert not loitering(line).any()
    a = 2 * np.pi * t / LOITER_WINDOW                                       # a lap per window
    circle = np.stack([0.9 * np.cos(a), 0.9 * np.sin(a)], axis=1)
    assert loitering(circle).all()
    wide = np.stack([1.1 * np.cos(a), 1.1 * np.sin(a)], axis=1)              # beyond the radius
    assert not loitering(wide).any()
    # 40 samples parked at one spot inside a straight run: those and no others
    path = line.copy()
    path[100:140] = path[100]
    path[140:] -= path[140] - path[100] - [0.4, 0]
    got = np.flatnonzero(loitering(path))
    # windows of 20 whose positions all lie within 1 m of their mean: the parked run and the
    # samples next to it that such windows reach (a neighbour 0.4 m, 0.8 m away ... still fits)
    assert got.min() >= 100 - 3 and got.max() <= 139 + 3 and set(range(100, 140)) <= set(got)
    assert LOITER_WINDOW == 20 and LOITER_RADIUS == 1.0
    assert not loitering(line[:5]).any() and len(loitering(line[:5])) == 5


def test_loitering_in_pieces_equals_one_pass():
    rng = np.random.default_rng(0)
    walk = np.cumsum(rng.normal(0, 0.15, (200_000, 2)), axis=0)
    ref = np.zeros(len(walk), bool)
    w = np.lib.stride_tricks.sliding_window_view(walk, LOITER_WINDOW, axis=0)
    inside = (np.linalg.norm(w - w.mean(-1, keepdims=True), axis=1) <= LOITER_RADIUS).all(-1)
    for i in np.flatnonzero(inside):
        ref[i:i + LOITER_WINDOW] = True
    np.testing.assert_array_equal(loitering(walk), ref)
    assert 0 < ref.mean() < 1


def test_coverage_figures():
    location = np.array([0, 0, 1, 1, 2, 2, 3, 3, -1, 0, 1, 2])
    pose = np.stack([np.arange(12) * 0.4, np.zeros(12), np.zeros(12)], axis=1)
    contact = np.zeros((12, 17))
    contact[3, 5] = 0.01
    f = exploration_figures(location, pose, contact, 5)
    assert f["visited"] == 4 and f["n_locations"] == 5
    assert f["visited_per_third"] == [2, 2, 3]
    assert f["touches"] == pytest.approx(1 / 12)
    assert f["loitering"] == 0.0
    occupancy = np.array([3, 3, 3, 2]) / 11
    assert f["effective_locations"] == pytest.approx(np.exp(-(occupancy * np.log(occupancy)).sum()))
    assert exploration_figures(np.zeros(6, int), pose[:6], contact[:6], 3)["effective_locations"] == 1.0


def tour(spec, steps, seed):
    world = make_world(spec)
    chunks = list(rollout_c(world, RolloutConfig(world=spec.name, steps=steps, seed=seed, chunk_steps=10_000,
                                                 full_rate=False)))
    arrays = {k: np.concatenate([c.resampled[k] for c in chunks]) for k in ("location", "pose", "contact")}
    return exploration_figures(arrays["location"], arrays["pose"], arrays["contact"],
                               len(spec.location_points)), arrays


@pytest.mark.slow
@pytest.mark.parametrize("name,compact,steps", [
    ("eight", HAND_MAZES["eight"], 40_000),
    ("labmaze11x11_s1", labmaze_layout(11, 11, 1, max_rooms=2), 40_000),
])
def test_explorer_covers_worlds_with_loops(name, compact, steps):
    spec = maze_spec(name, compact)
    figures, arrays = tour(spec, steps, seed=0)
    assert figures["visited"] == figures["n_locations"], figures
    assert figures["loitering"] <= 0.01, figures
    assert figures["touches"] < 0.02, figures
    assert (arrays["location"] >= 0).all()          # never off the tagged floor


def test_wall_islands_tell_loops_apart():
    from rcnav.mjcf import load_world
    from rcnav.mjcf.mazes import maze_spec, perfect_maze

    for name in ("corridor", "corridor_blink", "maze64", "maze64_moving", "symmetric29"):
        assert load_world(name).wall_islands == 0, name            # the paper's worlds: no loops
    assert maze_spec("tree", perfect_maze(4, 4, 0)).wall_islands == 0
    assert maze_spec("ring", HAND_MAZES["ring"]).wall_islands == 1
    assert maze_spec("pillars", HAND_MAZES["pillars"]).wall_islands == 8


def test_first_visits_and_tour_agreement():
    from rcnav.sim.exploration import first_visits, tour_agreement

    assert first_visits(np.array([-1, 3, 3, 1, -1, 3, 0, 1])) == [3, 1, 0]
    assert tour_agreement([[0, 1, 2, 3], [0, 1, 2, 3]]) == 1.0
    assert tour_agreement([[0, 1, 2, 3], [3, 2, 1, 0]]) == -1.0
    assert tour_agreement([[0, 1, 2], [5, 1, 2]]) == 1.0             # over the locations both visited
    assert tour_agreement([[0, 1, 2]]) is None


@pytest.mark.slow
def test_random_starts_make_the_tours_differ(worlds):
    # From the paper's start every seed tours a loop-free maze in the same order (the wall
    # follower); from random starts (sim.start) the orders are nearly unrelated.
    from rcnav.sim.backend_c import rollout_c_batch
    from rcnav.sim.exploration import first_visits, tour_agreement

    world, agreement = worlds("maze64"), {}
    for start in ("paper", "random"):
        config = RolloutConfig(world="maze64", steps=12_000, chunk_steps=12_000, start=start, full_rate=False)
        (chunk,) = list(rollout_c_batch(world, config, 3))
        agreement[start] = tour_agreement([first_visits(chunk.resampled["location"][b]) for b in range(3)])
    assert agreement["paper"] > 0.9 and agreement["random"] < 0.6, agreement
