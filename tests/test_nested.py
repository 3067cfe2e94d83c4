"""The readouts: the fisher / +-1 equivalence, the nested selection against a plain NumPy
loop over the inner folds, selection blind to the test fold, and the underdetermined-fit
warning."""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rcnav import reservoir as R
from rcnav.reservoir.nested import Readout, decide, make_layout, nested_cross_validate
from rcnav.reservoir.network import harvest
from rcnav.reservoir.readout import UnderdeterminedWarning, fisher_values, solve_readout

N_IN = 6


@pytest.fixture(autouse=True)
def strict_ranks():
    with jax.numpy_rank_promotion("raise"):
        yield


def event_data(n: int, seed: int = 0):
    """Smooth inputs; events (1, 2) a few per cent of the samples, set by the input history."""
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None]
    u = (0.5 + 0.4 * np.sin(2 * np.pi * t / rng.uniform(15, 90, N_IN) + rng.uniform(0, 6, N_IN))
         + 0.05 * rng.standard_normal((n, N_IN))).clip(0, 1).astype(np.float32)
    drive = np.convolve(u[:, 0] - u[:, 1], np.ones(3) / 3, mode="full")[:n]
    c = np.zeros(n, np.int32)
    c[drive > np.quantile(drive, 0.95)] = 1
    c[drive < np.quantile(drive, 0.04)] = 2
    return u, c


def states_of(res, s: int, u: np.ndarray, hyper=R.Hyperparameters()) -> np.ndarray:
    one = jax.tree.map(lambda x: x[s], res)
    return np.asarray(harvest(one, hyper, jnp.asarray(u))[0], np.float64)


def test_fisher_outputs_are_affine_in_pm1_outputs_and_reject_at_0_is_a_threshold():
    """Eq. 4 maps each output's +-1 targets affinely; with a bias column least squares is
    linear in the targets, so fisher output = a * (+-1 output) + b, ridge or not; and 'no
    event when every fisher output < 0' is 'every +-1 output < 2 p - 1'."""
    rng = np.random.default_rng(1)
    n, f = 600, 12
    z = np.concatenate([rng.standard_normal((n, f)), np.ones((n, 1))], axis=1)
    classes = rng.choice(4, size=n, p=[0.85, 0.05, 0.06, 0.04])
    onehot = (classes[:, None] == np.arange(1, 4)[None, :]).astype(np.float64)
    pm1 = 2 * onehot - 1
    n_plus = onehot.sum(0)
    with jax.enable_x64(True):
        p, q = (np.asarray(v) for v in fisher_values(jnp.asarray(n_plus), jnp.asarray(float(n))))
        np.testing.assert_allclose(p, n / n_plus)                 # eq. 4: (n+ + n-) / n+
        fisher = np.where(onehot > 0, p, q)
        for ridge in (0.0, 1e-1):
            gram = jnp.asarray(z.T @ z)
            w_pm1 = np.asarray(solve_readout(gram, jnp.asarray(z.T @ pm1), ridge))
            w_fish = np.asarray(solve_readout(gram, jnp.asarray(z.T @ fisher), ridge))
            a, b = (p - q) / 2, (p + q) / 2                  # fisher target = a * (+-1 target) + b
            np.testing.assert_allclose(z @ w_fish, a * (z @ w_pm1) + b, rtol=1e-7, atol=1e-7)
    o_fish, o_pm1 = z @ w_fish, z @ w_pm1                     # the ridge 0.1 fits
    share = n_plus / n
    assert np.allclose(2 * share - 1, -b / a)                 # the threshold of the equivalence
    paper_event = o_fish.max(axis=1) >= 0
    pm1_event = (o_pm1 >= (2 * share - 1)[None, :]).any(axis=1)
    assert np.array_equal(paper_event, pm1_event)
    assert 0.05 < paper_event.mean() < 0.95                   # both answers occur


def numpy_nested(states: np.ndarray, classes: np.ndarray, n_classes: int, n_folds: int,
                 readout: Readout, task) -> tuple[np.ndarray, np.ndarray]:
    """Plain NumPy float64 nested CV: masks of samples, ``numpy.linalg.solve`` per split and
    ridge, a loop over inner folds. Returns (chosen (k,), outer test errors (k,) counts)."""
    n = len(classes)
    layout = make_layout(n, n_folds, readout.inner_folds, readout.washout)
    starts, fold = np.array(layout.starts), np.array(layout.fold)
    block = np.searchsorted(starts, np.arange(n), side="right") - 1
    head = np.arange(n) - starts[block] < readout.washout
    z = np.concatenate([states, np.ones((n, 1))], axis=1)
    y = np.where(classes[:, None] == np.arange(n_classes)[None, :], 1.0, -1.0)
    decisions = readout.decisions(task)

    def fit(train_blocks: np.ndarray, ridge: float) -> np.ndarray:
        in_train = np.isin(block, train_blocks)
        prev_ok = np.isin(block - 1, train_blocks) | (block == 0)
        use = in_train & (~head | prev_ok)
        zz = z[use]
        penalty = ridge * np.eye(z.shape[1])
        penalty[-1, -1] = 0.0
        return np.linalg.solve(zz.T @ zz + penalty, zz.T @ y[use])

    def errors(w: np.ndarray, mask: np.ndarray) -> list[int]:
        out = z[mask] @ w
        return [int((np.asarray(decide(jnp.asarray(out), d, t, task)) != classes[mask]).sum()) for d, t in decisions]

    chosen, test_err = [], []
    blocks = np.arange(len(fold))
    for k in range(n_folds):
        training = blocks[fold != k]
        inner = np.zeros(len(readout.ridges) * len(decisions), int)
        for b in training:
            for r, ridge in enumerate(readout.ridges):
                w = fit(training[training != b], ridge)
                inner[r * len(decisions):(r + 1) * len(decisions)] += errors(w, (block == b) & ~head)
        c = len(inner) - 1 - int(np.argmin(inner[::-1]))      # ties: the later candidate
        r, d = divmod(c, len(decisions))
        w = fit(training, readout.ridges[r])
        out = z[fold[block] == k] @ w
        pred = np.asarray(decide(jnp.asarray(out), *decisions[d], task))
        chosen.append(c)
        test_err.append(int((pred != classes[fold[block] == k]).sum()))
    return np.array(chosen), np.array(test_err)


@pytest.mark.slow
@pytest.mark.parametrize("task_kind", ["events", "location"])
def test_nested_selection_equals_a_numpy_loop(task_kind):
    u, c = event_data(720, seed=2)
    if task_kind == "location":
        c = np.clip(np.digitize(np.convolve(u[:, 2], np.ones(4) / 4, mode="full")[:720], [0.35, 0.5, 0.65]),
                    0, 3).astype(np.int32)
        task = R.Task(4, False)
    else:
        task = R.Task(3, True)
    readout = Readout(ridges=(0.0, 1e-3, 1e-1, 10.0), thresholds=(-0.6, -0.3, 0.0), inner_folds=4, washout=3)
    res = R.make_reservoirs(jax.random.PRNGKey(3), 2, N_IN, R.Architecture(n_neurons=40))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnderdeterminedWarning)
        result = nested_cross_validate(res, R.Hyperparameters(), u, c, task, 3, readout)
    for s in range(2):
        chosen, test_err = numpy_nested(states_of(res, s, u), c, task.n_classes, 3, readout, task)
        assert np.array_equal(result.chosen[0, s], chosen), (s, result.chosen[0, s], chosen)
        conf = result.confusion[0, s, :, 1]
        wrong = conf.sum(axis=(-2, -1)) - np.trace(conf, axis1=-2, axis2=-1)
        assert np.array_equal(wrong, test_err)
    assert result.inner_samples.min() > 0


@pytest.mark.slow
def test_selection_never_sees_the_test_fold():
    """A signal planted in outer fold 0's labels only (its events moved to other samples)
    changes nothing that fold 0's readout is chosen or fitted from."""
    u, c = event_data(900, seed=4)
    planted = c.copy()
    planted[:300] = np.where(u[:300, 3] > 0.8, 1, 0)           # fold 0: labels from another rule
    readout = Readout(ridges=(0.0, 1e-2, 1.0), thresholds=(-0.5, 0.0))
    res = R.make_reservoirs(jax.random.PRNGKey(0), 2, N_IN, R.Architecture(n_neurons=30))
    task = R.Task(3, True)
    a = nested_cross_validate(res, R.Hyperparameters(), u, c, task, 3, readout)
    b = nested_cross_validate(res, R.Hyperparameters(), u, planted, task, 3, readout)
    assert np.array_equal(a.chosen[:, :, 0], b.chosen[:, :, 0])
    assert np.array_equal(a.inner_error[:, :, 0], b.inner_error[:, :, 0])
    np.testing.assert_array_equal(a.readouts[:, :, 0], b.readouts[:, :, 0])
    assert not np.array_equal(a.inner_error[:, :, 1:], b.inner_error[:, :, 1:])   # the others see it


@pytest.mark.slow
def test_paper_readout_beside_it_is_the_plain_cross_validation():
    u, c = event_data(600, seed=5)
    res = R.make_reservoirs(jax.random.PRNGKey(1), 2, N_IN, R.Architecture(n_neurons=30))
    task = R.Task(3, True)
    nested = nested_cross_validate(res, R.Hyperparameters(), u, c, task, 3, Readout(inner_folds=4))
    plain, _ = R.cross_validate(res, R.Hyperparameters(), u, c, task, 3)
    np.testing.assert_array_equal(nested.paper_confusion, plain)


@pytest.mark.slow
def test_warning_on_an_underdetermined_fit_only():
    u, c = event_data(300, seed=6)
    res = R.make_reservoirs(jax.random.PRNGKey(0), 1, N_IN, R.Architecture(n_neurons=120))
    task = R.Task(3, True)
    with pytest.warns(UnderdeterminedWarning, match="200 samples for 121 weights"):
        R.cross_validate(res, R.Hyperparameters(), u, c, task, 3)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnderdeterminedWarning)
        R.cross_validate(res, R.Hyperparameters(ridge=1e-2), u, c, task, 3)           # regularised
        small = R.make_reservoirs(jax.random.PRNGKey(0), 1, N_IN, R.Architecture(n_neurons=40))
        R.cross_validate(small, R.Hyperparameters(), u, c, task, 3)                    # 200 >= 2 x 41


def test_layout_keeps_inner_training_sets_large():
    for n, k in ((1200, 3), (3600, 6), (1800, 3)):
        layout = make_layout(n, k, 5, 5)
        per_outer = [sum(1 for kk, _ in layout.inner if kk == f) for f in range(k)]
        assert min(per_outer) >= 5                                  # >= 80 % of the outer training set
        assert len(layout.fold) % k == 0 and layout.starts[-1] == n
    with pytest.raises(R.ReservoirConfigError, match="washout"):
        make_layout(40, 3, 5, 10)


@pytest.mark.slow
def test_input_scaling_chosen_as_separate_runs_would_choose_it():
    """Selecting the input scaling on the inner folds equals running the nested selection once
    per scaling and keeping, per (reservoir, outer fold), the scaling whose chosen candidate
    has the least pooled inner error (ties: the earlier one); the paper's readout stays at
    the grid's own scaling."""
    u, c = event_data(900, seed=7)
    task = R.Task(3, True)
    scalings = (1.0, 0.25, 3.0)
    res = R.make_reservoirs(jax.random.PRNGKey(4), 3, N_IN, R.Architecture(n_neurons=30))
    readout = Readout(ridges=(0.0, 1e-2), thresholds=(-0.5, 0.0), inner_folds=4)
    grid = R.hyperparameter_grid(spectral_radius=[0.95, 0.0], input_scaling=[2.0])
    picked = nested_cross_validate(res, grid, u, c, task, 3, readout._replace(input_scalings=scalings))
    for h, radius in enumerate((0.95, 0.0)):
        runs = [nested_cross_validate(res, R.Hyperparameters(spectral_radius=radius, input_scaling=s),
                                      u, c, task, 3, readout) for s in scalings]
        best = np.stack([np.take_along_axis(r.inner_error[0], r.chosen[0][..., None], -1)[..., 0] for r in runs])
        expect = np.argmin(best, axis=0)                                        # (S, k)
        np.testing.assert_array_equal(picked.reservoir_chosen[h], expect)
        for s in range(3):
            for k in range(3):
                run = runs[expect[s, k]]
                np.testing.assert_array_equal(picked.confusion[h, s, k], run.confusion[0, s, k])
                np.testing.assert_array_equal(picked.chosen[h, s, k], run.chosen[0, s, k])
        own = nested_cross_validate(res, R.Hyperparameters(spectral_radius=radius, input_scaling=2.0),
                                    u, c, task, 3, readout)
        np.testing.assert_array_equal(picked.paper_confusion[h], own.paper_confusion[0])
    assert [c["input_scaling"] for c in picked.reservoir_candidates[0]] == list(scalings)
    assert len(set(picked.reservoir_chosen.ravel())) > 1           # the data make it a real choice


@pytest.mark.slow
def test_input_scaling_choice_never_sees_the_test_fold():
    u, c = event_data(900, seed=4)
    planted = c.copy()
    planted[:300] = np.where(u[:300, 3] > 0.8, 1, 0)
    readout = Readout(ridges=(0.0, 1e-2), thresholds=(-0.5, 0.0), input_scalings=(1.0, 0.3, 3.0))
    res = R.make_reservoirs(jax.random.PRNGKey(0), 3, N_IN, R.Architecture(n_neurons=30))
    task = R.Task(3, True)
    a = nested_cross_validate(res, R.Hyperparameters(), u, c, task, 3, readout)
    b = nested_cross_validate(res, R.Hyperparameters(), u, planted, task, 3, readout)
    np.testing.assert_array_equal(a.reservoir_chosen[:, :, 0], b.reservoir_chosen[:, :, 0])
    np.testing.assert_array_equal(a.readouts[:, :, 0], b.readouts[:, :, 0])


@pytest.mark.slow
@pytest.mark.parametrize("task_kind, n, chunk", [("events", 900, 97), ("locations", 240, 4)])
def test_passes_over_chunks_equal_one_harvest(task_kind, n, chunk):
    """``nested_chunked`` (three passes over chunks, the state carried; chunks that end inside a
    sub-block, one shorter than the washout, trajectory restarts inside chunks) chooses and
    scores exactly as the one-harvest program; fits agree to the float32 rounding of the states."""
    u, c = event_data(n, 3)
    task = R.Task(3, True) if task_kind == "events" else R.Task(5, False)
    classes = c if task_kind == "events" else ((np.arange(n) // 37) % 5).astype(np.int32)
    classes[n // 2: n // 2 + 20] = -1                          # unknown labels count nowhere
    res = R.make_reservoirs(jax.random.PRNGKey(0), 3, N_IN, R.Architecture(n_neurons=15))
    readout = Readout(input_scalings=(1.0, 2.0)) if task_kind == "events" else Readout()
    starts = (0, n // 4, (2 * n) // 3)
    one = nested_cross_validate(res, R.Hyperparameters(), u, classes, task, 3, readout, starts=starts)
    done = []
    chunked = nested_cross_validate(res, R.Hyperparameters(), u, classes, task, 3, readout, starts=starts,
                                    chunk=chunk, progress=done.append)
    assert np.isclose(sum(done), n)
    runs = [chunked]
    if task_kind == "locations":     # reservoirs in groups (seeds_at_once: 2, then 1) give the same results
        runs.append(nested_cross_validate(res, R.Hyperparameters(), u, classes, task, 3, readout, starts=starts,
                                          chunk=60, seeds_at_once=2))
    for run in runs:
        for field in ("paper_confusion", "confusion", "chosen", "inner_error", "inner_samples", "reservoir_chosen"):
            np.testing.assert_array_equal(getattr(run, field), getattr(one, field), err_msg=field)
        # the trajectories are harvested side by side (``lanes``) in lanes of other shapes in
        # the chunks than in the whole sequence, so the float32 states round differently (within
        # 2e-7, tests/test_reservoir.py); the least-squares fits magnify that by the normal
        # equations' condition (here to ~1e-5 of their largest weight)
        for field in ("paper_readouts", "readouts"):
            want = getattr(one, field)
            np.testing.assert_allclose(getattr(run, field), want, rtol=0, atol=1e-4 * np.abs(want).max(),
                                       err_msg=field)


def test_predictions_and_models_in_chunks_equal_one_harvest():
    """``crossval.predict`` and the model's fit and prediction, harvested in chunks (the last
    one padded, restarts inside chunks), equal one harvest of the whole sequence (to the float32
    rounding of the lanes, whose shapes differ between a chunk and the whole sequence)."""
    from rcnav.reservoir import model as M

    n = 700
    u, c = event_data(n, 4)
    task = R.Task(3, True)
    starts = (0, 250, 530)
    res = R.make_reservoirs(jax.random.PRNGKey(1), 2, N_IN, R.Architecture(n_neurons=30))
    w = np.random.default_rng(0).standard_normal((2, 31, 2))
    whole = R.predict(res, R.Hyperparameters(), u, w, task, starts)
    parts = R.predict(res, R.Hyperparameters(), u, w, task, starts, chunk=64)
    np.testing.assert_allclose(parts[0], whole[0], rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(parts[1], whole[1])
    hyper = R.Hyperparameters(*(np.full(2, v, np.float32) for v in R.Hyperparameters()._replace(ridge=1e-3)))
    for readout, decisions in (("paper", ()), ("selected", (("threshold", -0.4), ("class", 0.0)))):
        fitted = M.fit_model(1, R.Architecture(n_neurons=30), hyper, u, c, task, readout, decisions, starts)
        out_whole, cls_whole = M.predict_model(fitted, u, starts)
        chunked = M.fit_model(1, R.Architecture(n_neurons=30), hyper, u, c, task, readout, decisions, starts,
                              chunk=64)
        np.testing.assert_allclose(chunked.readouts, fitted.readouts, rtol=0,
                                   atol=1e-4 * np.abs(fitted.readouts).max(), err_msg=readout)
        out_parts, cls_parts = M.predict_model(fitted, u, starts, chunk=64)
        np.testing.assert_allclose(out_parts, out_whole, rtol=1e-5, atol=1e-5, err_msg=readout)
        np.testing.assert_array_equal(cls_parts, cls_whole, err_msg=readout)


def test_fewer_reservoirs_than_devices_are_padded_by_repeating_them():
    """``shard_seeds`` pads a group to the device count by repeating its reservoirs, however
    few (a group of 1 on 4 devices: 4 copies), and ``seed_mesh`` never takes more devices
    than reservoirs."""
    from types import SimpleNamespace

    from rcnav.reservoir.crossval import seed_mesh, shard_seeds

    res = R.make_reservoirs(jax.random.PRNGKey(3), 3, N_IN, R.Architecture(n_neurons=5))
    for n, devices, want in ((1, 4, [0, 0, 0, 0]), (3, 4, [0, 1, 2, 0]), (3, 2, [0, 1, 2, 0]), (2, 2, [0, 1])):
        part = jax.tree.map(lambda x: x[:n], res)
        padded, count = shard_seeds(part, SimpleNamespace(devices=np.empty(devices)))
        assert count == n
        np.testing.assert_array_equal(padded.w_unit, np.asarray(res.w_unit)[want])
    assert seed_mesh(1).devices.size == 1 and seed_mesh().devices.size == jax.device_count()
