"""A trained readout as a file (reservoir.model): fitted on all samples, saved, loaded and
applied (`rcnav train --save`, `rcnav predict`); the paper's readout equals the library's
fit_readouts/predict, the selected one numpy.linalg.lstsq on +-1 targets."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from rcnav import reservoir as R
from rcnav.analysis.cli import main
from rcnav.analysis.train import TrainConfig, load_trajectories, train
from rcnav.reservoir.model import fit_model, load_model, paper_model, predict_model, save_model

ARCH = R.Architecture(n_neurons=40)


def data(n=300, n_in=5, n_classes=4, seed=0):
    rng = np.random.default_rng(seed)
    u = rng.random((n, n_in)).astype(np.float32)
    classes = (u[:, 0] * n_classes).astype(np.int64).clip(0, n_classes - 1)
    classes[::17] = -1
    return u, classes


def test_the_paper_model_is_fit_readouts_and_predict():
    u, classes = data()
    task = R.Task(4, reject=True)
    model = paper_model(3, ARCH, R.Hyperparameters(), 2, u, classes, task)
    res = R.make_reservoirs(jax.random.PRNGKey(3), 2, 5, ARCH)
    np.testing.assert_allclose(model.readouts, R.fit_readouts(res, R.Hyperparameters(), u, classes, task),
                               rtol=1e-6, atol=1e-8)
    outputs, predicted = predict_model(model, u)
    want_out, want_cls = R.predict(res, R.Hyperparameters(), u, model.readouts, task)
    np.testing.assert_allclose(outputs, want_out, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(predicted, want_cls)


def test_the_selected_model_is_lstsq_on_pm1_targets():
    u, classes = data()
    task = R.Task(4, reject=False)
    hyper = R.Hyperparameters(*(np.array([v, v], np.float32) for v in R.Hyperparameters(input_scaling=0.5)))
    model = fit_model(1, ARCH, hyper, u, classes, task, "selected", (("wta", 0.0), ("wta", 0.0)))
    res = R.make_reservoirs(jax.random.PRNGKey(1), 2, 5, ARCH)
    known = classes >= 0
    for s in range(2):
        states, _ = R.harvest(jax.tree.map(lambda x: x[s], res), R.Hyperparameters(input_scaling=0.5), u)
        z = np.concatenate([np.asarray(states, np.float64), np.ones((len(u), 1))], axis=1)[known]
        y = np.where(classes[known][:, None] == np.arange(4)[None, :], 1.0, -1.0)
        want, *_ = np.linalg.lstsq(z, y, rcond=None)
        np.testing.assert_allclose(z @ model.readouts[s], z @ want, atol=2e-4)


def test_reservoirs_in_smaller_groups_give_the_same_model(monkeypatch):
    """``seeds_at_once`` bounds how many reservoirs are harvested and fitted together; each
    reservoir's readout and predictions stay its own (here reservoirs of two points, 3 seeds)."""
    from rcnav.reservoir import model as M

    sizes, sums = [], M._sums
    monkeypatch.setattr(M, "_sums", lambda res, *a, **k: sizes.append(res.w_unit.shape[0]) or sums(res, *a, **k))
    u, classes = data()
    task = R.Task(4, reject=True)
    hyper = R.Hyperparameters(*(np.array([v, v, w], np.float32) for v, w in
                                zip(R.Hyperparameters(), R.Hyperparameters(spectral_radius=0.5))))
    whole = fit_model(2, ARCH, hyper, u, classes, task)
    assert sizes == [2, 1]                       # one group per point
    for at_once in (1, 2):
        sizes.clear()
        parts = fit_model(2, ARCH, hyper, u, classes, task, seeds_at_once=at_once)
        assert sizes == ([1, 1, 1] if at_once == 1 else [2, 1])
        np.testing.assert_allclose(parts.readouts, whole.readouts, rtol=1e-6, atol=1e-8)
        for got, want in zip(predict_model(parts, u, seeds_at_once=at_once), predict_model(whole, u)):
            np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
    with pytest.raises(R.ReservoirConfigError, match="seeds_at_once = 0"):
        fit_model(2, ARCH, hyper, u, classes, task, seeds_at_once=0)


def test_save_and_load_give_the_same_model(tmp_path):
    u, classes = data()
    model = paper_model(0, ARCH, R.Hyperparameters(ridge=1e-3), 3, u, classes, R.Task(4, reject=True))
    again = load_model(save_model(tmp_path / "m.npz", model))
    assert again._replace(readouts=None, hyper=None) == model._replace(readouts=None, hyper=None)
    np.testing.assert_array_equal(again.readouts, model.readouts)
    for a, b in zip(again.hyper, model.hyper):
        np.testing.assert_array_equal(a, b)
    (tmp_path / "bad.npz").write_bytes(b"not a model")
    with pytest.raises(R.ReservoirConfigError, match="bad.npz.*not an rcnav model file"):
        load_model(tmp_path / "bad.npz")


@pytest.fixture
def stores(trajectory_stores):
    return trajectory_stores


@pytest.mark.slow
def test_train_save_then_predict_on_a_store(stores, tmp_path, capsys):
    model_path = tmp_path / "m.npz"
    args = ["--task", "events", "--seeds", "2", "--neurons", "30", "--folds", "2", "--quiet"]
    assert main(["train", "--data", *map(str, stores[:2]), *args, "--out", str(tmp_path / "t"),
                 "--save", str(model_path)]) == 0
    assert "the selected readout" in capsys.readouterr().out
    assert main(["predict", "--model", str(model_path), "--data", str(stores[2]), "--out", str(tmp_path / "p")]) == 0
    printed = capsys.readouterr().out
    assert "test error" in printed
    saved = np.load(tmp_path / "p" / (stores[2].name.removesuffix(".zarr") + ".npz"))
    # the same model in memory predicts the same classes (each store from the zero state)
    config = TrainConfig(task="events", seeds=2, neurons=30, folds=2)
    result = train(load_trajectories(stores[:2], "events"), config, model=True)
    _, predicted = predict_model(result.model, load_trajectories(stores[2:3], "events").inputs)
    np.testing.assert_array_equal(saved["predicted_all"], predicted)
    np.testing.assert_array_equal(saved["predicted"], predicted[0])
    known = saved["classes"] >= 0
    error = (saved["predicted_all"][:, known] != saved["classes"][known]).mean(axis=1)
    assert f"{error.mean():.4f}" in printed
    assert main(["predict", "--model", str(model_path), "--data", str(stores[2]), "--out", str(tmp_path / "p")]) == 2
    assert "exists; pass --overwrite" in capsys.readouterr().err
