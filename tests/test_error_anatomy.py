"""Where the test errors lie (analysis.error_anatomy), against hand-counted sequences and a
plain loop."""

import numpy as np

from rcnav.analysis.error_anatomy import anatomy, event_slips, neighbour_points, slips


def test_an_event_one_sample_late_is_two_slips_and_nothing_else():
    truth = np.array([0, 0, 1, 1, 1, 0, 0, 0])
    late = np.array([0, 0, 0, 1, 1, 1, 0, 0])   # start and end one sample late
    assert slips(truth, late)[0].tolist() == [False, False, True, False, False, True, False, False]
    a = anatomy(truth, late)
    assert a["out_of_fold_error"] == 2 / 8 and a["slip_share"] == 1.0 and a["error_without_slips"] == 0.0


def test_a_location_change_one_sample_early_is_a_slip():
    truth = np.array([3, 3, 3, 7, 7, 7])
    early = np.array([3, 3, 7, 7, 7, 7])
    assert slips(truth, early)[0].tolist() == [False, False, True, False, False, False]


def test_event_slips_are_counted_by_the_event_at_whose_boundary_they_are():
    truth = np.array([0, 1, 1, 0, 0, 3, 3, 0, 0])
    pred = np.array([[0, 0, 1, 1, 0, 3, 3, 3, 0], [0, 1, 1, 0, 3, 3, 3, 0, 0]])
    assert event_slips(truth, pred, 4).tolist() == [0, 2, 0, 2, 0]


def test_a_missed_event_and_a_false_alarm_away_from_any_event_are_not_slips():
    truth = np.array([0, 0, 0, 0, 2, 2, 2, 0, 0, 0])
    pred = np.array([0, 1, 0, 0, 0, 0, 0, 0, 0, 0])   # a false alarm at 1, event 2 missed at 4-6
    assert not slips(truth, pred).any()
    assert anatomy(truth, pred)["error_without_slips"] == 4 / 10


def test_anatomy_equals_a_plain_loop_on_random_sequences():
    rng = np.random.default_rng(0)
    truth = np.repeat(rng.integers(-1, 6, 40), rng.integers(1, 5, 40))
    pred = np.where(rng.random((3, len(truth))) < 0.3, rng.integers(0, 6, (3, len(truth))), truth[None])
    points = rng.random((6, 2)) * 4
    near = neighbour_points(points)
    n = len(truth)
    err, share, left, named = [], [], [], []
    for row in pred:
        wrong = slip = rest = nb = 0
        for t in range(n):
            if truth[t] < 0 or row[t] == truth[t]:
                continue
            wrong += 1
            lo, hi = max(t - 1, 0), min(t + 1, n - 1)
            if row[t] in (truth[lo], truth[hi]) and truth[t] in (row[lo], row[hi]):
                slip += 1
            else:
                rest += 1
            nb += bool(near[truth[t], row[t]])
        known = int((truth >= 0).sum())
        err.append(wrong / known)
        share.append(slip / max(wrong, 1))
        left.append(rest / known)
        named.append(nb / max(wrong, 1))
    a = anatomy(truth, pred, points)
    assert np.isclose(a["out_of_fold_error"], np.mean(err)) and np.isclose(a["slip_share"], np.mean(share))
    assert np.isclose(a["error_without_slips"], np.mean(left)) and np.isclose(a["neighbour_share"], np.mean(named))


def test_neighbours_of_a_grid_are_its_four_adjacent_points():
    ys, xs = np.mgrid[0:3, 0:3]
    points = np.stack([xs.ravel(), ys.ravel()], axis=1) * 0.8
    near = neighbour_points(points)
    assert near[4].sum() == 4 and near[0].tolist() == [False, True, False, True] + [False] * 5
    assert not near.diagonal().any()
