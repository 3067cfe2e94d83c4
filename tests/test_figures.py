"""Figures 3 and 4 from cross-validated predictions: titles that say what each panel shows and
name the experiment, a line per wrong test sample, per-location error, not blank."""

from __future__ import annotations

import types

import numpy as np

from rcnav import mjcf
from rcnav.analysis.experiments import EXPERIMENTS
from rcnav.analysis.figures import figure3, figure4, location_figure, event_figure
from rcnav.reservoir import Task


def _result(experiment, n: int, n_classes: int, world, seed: int = 0):
    rng = np.random.default_rng(seed)
    classes = rng.integers(0, n_classes, n)
    predicted = np.where(rng.random(n) < 0.8, classes, rng.integers(0, n_classes, n))
    pose = np.c_[rng.uniform(0.5, 6.0, (n, 2)), np.zeros(n)]
    return types.SimpleNamespace(experiment=experiment, figure_data={
        "classes": classes, "predicted": predicted, "outputs": rng.normal(size=(n, n_classes)), "pose": pose,
        "folds": experiment.folds, "task": Task(n_classes, reject=experiment.task == "events"), "world": world})


def test_location_figure_shows_where_and_how_often(tmp_path):
    from matplotlib.collections import LineCollection

    exp3 = EXPERIMENTS[2]
    r = _result(exp3, 600, 64, mjcf.load_world(exp3.world))
    fig = location_figure([r])
    where, rate = fig.axes[0], fig.axes[1]
    assert where.get_title().startswith("exp. 3 (maze64): where it errs, test fold 0")
    assert rate.get_title().startswith("exp. 3 (maze64): test error per true location")
    d = r.figure_data
    fold = slice(0, 600 // exp3.folds)
    wrong = (d["predicted"][fold] != d["classes"][fold]).sum()
    lines = [c for c in where.collections if isinstance(c, LineCollection)]
    assert len(lines) == 1 and len(lines[0].get_segments()) == wrong > 0
    start, end = lines[0].get_segments()[0]                  # true position -> predicted point
    k = np.nonzero(d["predicted"][fold] != d["classes"][fold])[0][0]
    np.testing.assert_allclose(start, d["pose"][k, :2])
    np.testing.assert_allclose(end, mjcf.load_world("maze64").location_points[d["predicted"][k]])
    path = figure4([r], tmp_path / "f4.png")
    import matplotlib.image as mpimg
    assert mpimg.imread(path)[..., :3].std() > 0.05


def test_event_figure_titles_name_the_experiment(tmp_path):
    exp1 = EXPERIMENTS[0]
    r = _result(exp1, 1200, 5, mjcf.load_world(exp1.world))
    fig = event_figure([r])
    titles = [ax.get_title() for ax in fig.axes]
    assert titles[0].startswith("exp. 1 (corridor): true and predicted events") and "samples wrong" in titles[0]
    assert titles[1].startswith("exp. 1: the event-1 output")
    import matplotlib.image as mpimg
    assert mpimg.imread(figure3([r], tmp_path / "f3.png"))[..., :3].std() > 0.05
