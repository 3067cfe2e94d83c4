"""Trained baselines (``reservoir.recurrent``, ``reservoir.trained``, ``rcnav baselines``): the
cells against float64 NumPy loops of their textbook equations, causality and restarts, a task
the recurrent networks must learn and the memoryless one cannot, folds that keep every test
label out of fits and choices, and a run that continues and refuses bad input by name."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from rcnav.analysis import baselines as B
from rcnav.analysis.cli import main
from rcnav.reservoir.config import ReservoirConfigError
from rcnav.reservoir.readout import Task
from rcnav.reservoir.recurrent import hidden_states, init_params, logits
from rcnav.reservoir.trained import Training, cross_validate_trained, fold_masks

SMALL = Training(hidden=(8,), learning_rates=(1e-2, 3e-2), weight_decays=(0.0,), max_epochs=400, patience=60)


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


def numpy_hidden(params, kind, u, restart):
    """The textbook GRU (Cho et al. 2014, the reset gate on the recurrent term's product, as
    PyTorch's GRU) and LSTM (Hochreiter & Schmidhuber with a forget gate) in float64 loops."""
    p = {k: np.asarray(v, np.float64) for k, v in params.items()}
    n = p["V"].shape[0]
    h, c, out = np.zeros(n), np.zeros(n), []
    for t in range(len(u)):
        if restart[t]:
            h, c = np.zeros(n), np.zeros(n)
        x = u[t] @ p["W"] + p["b"]
        if kind == "mlp":
            out.append(np.maximum(x, 0.0))
            continue
        r_h = h @ p["U"]
        if kind == "gru":
            z = _sigmoid(x[:n] + r_h[:n])
            r = _sigmoid(x[n:2 * n] + r_h[n:2 * n])
            cand = np.tanh(x[2 * n:] + r * r_h[2 * n:])
            h = (1 - z) * cand + z * h
        else:
            a = x + r_h
            i, f, g, o = _sigmoid(a[:n]), _sigmoid(a[n:2 * n]), np.tanh(a[2 * n:3 * n]), _sigmoid(a[3 * n:])
            c = f * c + i * g
            h = o * np.tanh(c)
        out.append(h)
    return np.array(out)


@pytest.mark.parametrize("kind", ["gru", pytest.param("lstm", marks=pytest.mark.slow),
                                  pytest.param("mlp", marks=pytest.mark.slow)])   # the fast subset: GRU
def test_cells_equal_float64_numpy_loops_restart_and_are_causal(kind):
    rng = np.random.default_rng(1)
    u = rng.standard_normal((40, 5)).astype(np.float32)
    restart = np.zeros(40, bool)
    restart[[0, 25]] = True
    params = init_params(jax.random.PRNGKey(3), kind, 5, 7, 4)
    params = jax.tree.map(lambda v: v + 0.1 * jax.random.normal(jax.random.PRNGKey(4), v.shape), params)  # biases too
    hidden = jax.jit(hidden_states, static_argnames="kind")
    got = np.asarray(hidden(params, kind, u, restart))
    np.testing.assert_allclose(got, numpy_hidden(params, kind, u.astype(np.float64), restart), atol=2e-5)
    # a restart runs the rest as a trajectory of its own
    alone = np.asarray(hidden(params, kind, u[25:], np.eye(1, 15, dtype=bool)[0]))
    np.testing.assert_allclose(got[25:], alone, atol=1e-6)
    # causal: later inputs change nothing before them
    later = u.copy()
    later[30:] = rng.standard_normal((10, 5))
    np.testing.assert_array_equal(np.asarray(hidden(params, kind, later, restart))[:30], got[:30])
    np.testing.assert_allclose(np.asarray(logits(params, kind, u, restart)),
                               got @ np.asarray(params["V"]) + np.asarray(params["c"]), rtol=1e-5, atol=1e-5)


def delayed_recall(n=1200, symbols=3, delay=2, seed=0):
    """Class at t: the symbol shown at t - delay (one-hot, with noise); no memory, no better than chance."""
    rng = np.random.default_rng(seed)
    shown = rng.integers(0, symbols, n)
    u = np.eye(symbols, dtype=np.float32)[shown] + 0.1 * rng.standard_normal((n, symbols)).astype(np.float32)
    y = np.roll(shown, delay)
    y[:delay] = -1
    return u, y


@pytest.mark.slow
def test_recurrent_networks_learn_delayed_recall_and_the_mlp_cannot():
    u, y = delayed_recall()
    for kind, lo, hi in (("gru", 0.0, 0.03), ("lstm", 0.0, 0.03), ("mlp", 0.5, 1.0)):
        result = cross_validate_trained(jax.random.PRNGKey(0), kind, u, y, Task(3, False), 3, 1, SMALL)
        test = result.confusion[:, :, 1].sum(axis=1)[0]
        error = 1 - np.trace(test) / test.sum()
        assert lo <= error <= hi, (kind, error)
        assert test.sum() == np.sum(y >= 0)                   # every known sample scored once


def test_fold_masks_keep_test_samples_out():
    u, y = delayed_recall(n=300)
    m = fold_masks(u, y, 3, 0.2)
    fit, val, train, test = (x.astype(bool) for x in (m.fit, m.validation, m.train, m.test))
    assert not (fit & test).any() and not (val & test).any() and not (fit & val).any()
    np.testing.assert_array_equal(train, fit | val)
    np.testing.assert_array_equal(test.sum(axis=0), (y >= 0).astype(int))   # each known sample tested once
    assert not (train | test)[:, y < 0].any()                                # unknown labels nowhere
    for k in range(3):        # the validation split: the last 20 % of the training samples in time
        idx = np.flatnonzero(train[k])
        assert val[k, idx[-round(0.2 * len(idx)):]].all() and val[k].sum() == round(0.2 * len(idx))
    # standardisation statistics from the training samples only
    np.testing.assert_allclose(m.mean[0], u[train[0]].mean(axis=0), rtol=1e-5)


@pytest.mark.slow
def test_no_test_label_enters_its_folds_model():
    u, y = delayed_recall(n=600)
    tiny = SMALL._replace(max_epochs=60, patience=20)
    first = cross_validate_trained(jax.random.PRNGKey(0), "gru", u, y, Task(3, False), 3, 1, tiny)
    again = cross_validate_trained(jax.random.PRNGKey(0), "gru", u, y, Task(3, False), 3, 1, tiny)
    np.testing.assert_array_equal(first.predicted, again.predicted)                 # deterministic
    y2 = y.copy()
    y2[400:600] = (y2[400:600] + 1) % 3                     # other labels in fold 2's test samples
    other = cross_validate_trained(jax.random.PRNGKey(0), "gru", u, y2, Task(3, False), 3, 1, tiny)
    np.testing.assert_array_equal(other.predicted[:, 400:], first.predicted[:, 400:])   # fold 2's model
    np.testing.assert_array_equal(other.validation_error[:, 2], first.validation_error[:, 2])
    assert not np.array_equal(other.validation_error[:, :2], first.validation_error[:, :2])


def test_bad_training_values_are_named():
    u, y = delayed_recall(n=120)
    for training, field in ((Training(hidden=(0,)), "hidden"), (Training(learning_rates=(-1.0,)), "learning_rates"),
                            (Training(validation=1.0), "validation"), (Training(patience=0), "patience")):
        with pytest.raises(ReservoirConfigError, match=field):
            cross_validate_trained(jax.random.PRNGKey(0), "gru", u, y, Task(3, False), 3, 1, training)
    with pytest.raises(ReservoirConfigError, match="kind = 'rnn'"):
        cross_validate_trained(jax.random.PRNGKey(0), "rnn", u, y, Task(3, False), 3, 1)
    with pytest.raises(ReservoirConfigError, match="label 3"):
        cross_validate_trained(jax.random.PRNGKey(0), "gru", u, np.full(120, 3), Task(3, False), 3, 1)


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A short corridor trajectory (120 samples)."""
    from rcnav.sim.config import RolloutConfig
    from rcnav.sim.generate import generate

    path = tmp_path_factory.mktemp("baselines") / "corridor.zarr"
    return generate(RolloutConfig(world="corridor", steps=12_000, seed=0, full_rate=False), path, progress=False)


class Killed(Exception):
    pass


@pytest.mark.slow
def test_a_killed_run_continues_with_the_models_it_has_not_finished(store, tmp_path):
    tiny = Training(hidden=(4,), learning_rates=(1e-2,), weight_decays=(0.0,), max_epochs=20, patience=5)
    config = B.BaselineConfig(experiment=1, kinds=("mlp", "gru"), seeds=1, reservoirs=2, neurons=10,
                              data=str(store), training=tiny)
    out = tmp_path / "b"
    done = []

    def kill(name):
        done.append(name)
        if name == "mlp":
            raise Killed

    with pytest.raises(Killed):
        B.run_baselines(out, config, progress=False, on_model=kill)
    assert [r["model"] for r in B.read_rows(out / "baselines.csv")] == [*B.ESN_MODELS, "mlp"]
    rows = B.run_baselines(out, config, progress=False, on_model=done.append)
    assert done == ["esn", "mlp", "gru"]                # the second run trained the GRU only
    assert [r["model"] for r in rows] == [*B.ESN_MODELS, "mlp", "gru"]
    alone = B.trained_row(store, config, "mlp")
    assert rows[3]["test_error"] == pytest.approx(alone["test_error"], abs=1e-12)
    text = (out / "baselines.md").read_text()
    assert "GRU" in text and "the paper's readout" in text
    # another configuration refuses the folder
    with pytest.raises(B.BaselineError, match="seeds 1 -> 2"):
        B.run_baselines(out, B.BaselineConfig(**{**config.__dict__, "seeds": 2}), progress=False)


@pytest.mark.parametrize("argv, named", [
    (["--kinds", "gru,rnn"], "kinds: 'rnn'"),
    (["--experiment", "7"], "experiment = 7"),
    (["--learning-rates", "0"], "learning_rates = (0.0,)"),
])
def test_cli_names_bad_values(argv, named, tmp_path, capsys):
    assert main(["baselines", "--out", str(tmp_path / "b"), "--quiet", *argv]) != 0
    assert named in capsys.readouterr().err
