"""Training on many trajectories (several stores): the reservoir restarts from zero at each
(checked against a float64 NumPy loop), each trajectory's first samples are washed out, and
the outer folds hold whole trajectories when there are enough."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest

from rcnav import reservoir as R
from rcnav.analysis.cli import main
from rcnav.analysis.train import TrainConfig, TrainError, load_trajectories, train
from rcnav.reservoir.nested import grouped_bounds


def numpy_harvest(res, hyper, u) -> np.ndarray:
    """Eq. 1 in float64 from the zero state, one trajectory."""
    w_in, w = np.asarray(res.w_in, np.float64), np.asarray(res.w_unit, np.float64) * hyper.spectral_radius
    x, out = np.zeros(w.shape[0]), []
    for t in range(len(u)):
        pre = hyper.input_scaling * (w_in[:, :-1] @ u[t] + hyper.bias_input * w_in[:, -1]) + w @ x
        x = (1 - hyper.leak_rate) * x + hyper.leak_rate * np.tanh(pre)
        out.append(x)
    return np.array(out)


def test_resets_harvest_each_trajectory_from_zero():
    rng = np.random.default_rng(0)
    res = R.make_reservoir(jax.random.PRNGKey(1), 4, R.Architecture(n_neurons=40))
    hyper = R.Hyperparameters()
    parts = [rng.random((n, 4)).astype(np.float32) for n in (30, 17, 25)]
    starts = np.cumsum([0, 30, 17])
    resets = np.zeros(72, bool)
    resets[starts] = True
    states, _ = R.harvest(res, hyper, np.concatenate(parts), resets=resets)
    want = np.concatenate([numpy_harvest(res, hyper, p.astype(np.float64)) for p in parts])
    np.testing.assert_allclose(np.asarray(states), want, atol=2e-5)
    plain, _ = R.harvest(res, hyper, np.concatenate(parts))         # without: the state runs on
    assert np.abs(np.asarray(plain)[30] - want[30]).max() > 1e-3


def test_grouped_folds_never_split_a_trajectory():
    starts = (0, 100, 180, 300, 390, 500)
    bounds = grouped_bounds(600, 3, starts)
    assert bounds[0] == 0 and bounds[-1] == 600 and set(bounds[1:-1]) <= set(starts)
    assert bounds == [0, 180, 390, 600]                              # nearest to 200 and 400
    assert grouped_bounds(600, 3, (0, 300)) == [0, 200, 400, 600]    # fewer trajectories than folds
    assert grouped_bounds(600, 3, (0, 580, 590)) == [0, 580, 590, 600]   # one trajectory per fold at least


@pytest.fixture
def stores(trajectory_stores):
    return trajectory_stores


@pytest.mark.slow
def test_several_stores_train_as_their_concatenation_restarted(stores):
    data = load_trajectories(stores, "events")
    assert data.starts == (0, 240, 480, 720) and len(data.classes) == 960
    assert all((data.classes[s:s + 20] == -1).all() for s in data.starts)     # the default washout
    assert (data.classes[20:240] >= 0).all()
    config = TrainConfig(task="events", seeds=2, neurons=30, folds=4)
    result = train(data, config)
    assert result.selection and result.confusion.shape[:3] == (1, 2, 4)
    # each fold is one whole trajectory: its test samples are that trajectory's labelled ones
    tested = result.confusion[0, 0, :, 1].sum(axis=(-2, -1))
    assert tested.tolist() == [220] * 4
    # in passes over chunks of 100 samples (restarts inside chunks): the same training
    chunked = train(data, dataclasses.replace(config, chunk=100))
    np.testing.assert_array_equal(chunked.confusion, result.confusion)
    np.testing.assert_array_equal(chunked.paper_confusion, result.paper_confusion)
    assert chunked.selection == result.selection
    np.testing.assert_array_equal(chunked.predictions["predicted"], result.predictions["predicted"])


@pytest.mark.slow
def test_train_cli_takes_a_folder_of_stores(stores, tmp_path, capsys):
    assert main(["train", "--data", str(stores[0].parent), "--task", "events", "--seeds", "2", "--neurons", "30",
                 "--folds", "4", "--out", str(tmp_path / "t"), "--quiet"]) == 0
    assert "test error" in capsys.readouterr().out
    assert main(["train", "--data", *map(str, stores), "--held-out", "1", "--task", "events", "--seeds", "2",
                 "--neurons", "30", "--folds", "3", "--out", str(tmp_path / "h"), "--quiet"]) == 0
    assert "held-out trajectories (1): selected readout test error" in capsys.readouterr().out
    assert main(["train", "--data", *map(str, stores), "--held-out", "4", "--task", "events",
                 "--out", str(tmp_path / "x")]) == 2
    assert "--held-out 4: must leave at least one" in capsys.readouterr().err
    with pytest.raises(TrainError, match="washout = -1"):
        load_trajectories(stores, "events", -1)
    with pytest.raises(TrainError, match="matches no store"):
        load_trajectories([str(tmp_path / "none*.zarr")], "events")


@pytest.mark.slow
def test_held_out_trajectories_never_enter_a_fit(stores):
    config = TrainConfig(task="events", seeds=2, neurons=30, folds=3)
    data = load_trajectories(stores[:3], "events")
    held = load_trajectories(stores[3:], "events", 20)
    result = train(data, config, held_out=held)
    # planted signal: held-out samples replaced by others (inputs from noise, labels all one
    # class) change nothing of the fits and choices ...
    rng = np.random.default_rng(0)
    known = held.classes >= 0
    planted = held._replace(inputs=rng.random(held.inputs.shape).astype(np.float32),
                            classes=np.where(known, 1, -1))
    other = train(data, config, held_out=planted)
    np.testing.assert_array_equal(other.confusion, result.confusion)
    np.testing.assert_array_equal(other.paper_confusion, result.paper_confusion)
    assert other.selection == result.selection
    # ... the held-out scores are each fold's paper readout applied to them (an independent path)
    res = R.make_reservoirs(jax.random.PRNGKey(config.key), 2, held.inputs.shape[1], R.Architecture(n_neurons=30))
    nested = R.nested_cross_validate(res, R.Hyperparameters(), data.inputs, data.classes, R.Task(5, True), 3,
                                     config.nested_readout(), starts=data.starts)
    for k in range(3):
        _, predicted = R.predict(res, R.Hyperparameters(), held.inputs, nested.paper_readouts[0, :, k],
                                 R.Task(5, True), held.starts)
        for s in range(2):
            want = np.zeros((5, 5), np.int64)
            np.add.at(want, (held.classes[known], predicted[s, known]), 1)
            np.testing.assert_array_equal(result.held_out["paper"][s, k], want)
    # ... and the held-out scores count exactly the held-out trajectory's known samples
    for name in ("selected", "paper"):
        assert result.held_out[name].shape == (2, 3, 5, 5)
        assert (result.held_out[name].sum(axis=(-2, -1)) == known.sum()).all()
    error = result.held_out_error()
    assert error.shape == (2,) and np.all((0 <= error) & (error <= 1))
    assert not np.array_equal(other.held_out["selected"], result.held_out["selected"])
