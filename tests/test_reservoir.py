"""The JAX reservoir against independent references: a float64 NumPy ESN written here,
``numpy.linalg.lstsq`` readouts refitted per fold, and reservoirpy as a peer."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rcnav import reservoir as R
from rcnav.reservoir.readout import block_statistics, fit_folds

N_IN = 7


@pytest.fixture(autouse=True)
def strict_ranks():
    with jax.numpy_rank_promotion("raise"):
        yield


def smooth_inputs(n: int, seed: int = 0) -> np.ndarray:
    """Inputs in [0, 1] with slow structure (like resampled sensor readings)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None]
    phase = rng.uniform(0, 2 * np.pi, N_IN)[None, :]
    period = rng.uniform(20, 200, N_IN)[None, :]
    return (0.5 + 0.4 * np.sin(2 * np.pi * t / period + phase)
            + 0.05 * rng.standard_normal((n, N_IN))).clip(0, 1).astype(np.float32)


def classes_from(inputs: np.ndarray, n_classes: int) -> np.ndarray:
    """Labels that depend on the input history (so a reservoir can learn them)."""
    drive = np.convolve(inputs[:, 0] - inputs[:, 1], np.ones(5) / 5, mode="full")[:len(inputs)]
    edges = np.quantile(drive, np.linspace(0, 1, n_classes + 1)[1:-1])
    return np.searchsorted(edges, drive).astype(np.int32)


def numpy_esn(w_in, w, inputs, leak=1.0, scaling=1.0, bias=0.0):
    """Float64 reference: x(t) = (1-a) x(t-1) + a tanh(s (W_in u(t) + b w_b) + W x(t-1))."""
    w_in, w, u = (np.asarray(a, np.float64) for a in (w_in, w, inputs))
    x = np.zeros(w.shape[0])
    out = np.empty((len(u), w.shape[0]))
    for t in range(len(u)):
        pre = scaling * (w_in[:, :-1] @ u[t] + bias * w_in[:, -1]) + w @ x
        x = (1 - leak) * x + leak * np.tanh(pre)
        out[t] = x
    return out


def numpy_fisher(classes, n_outputs, first):
    y = np.where(classes[:, None] - first == np.arange(n_outputs)[None, :], 1.0, -1.0)
    out = np.empty_like(y)
    for i in range(n_outputs):
        pos, neg = y[:, i] > 0, y[:, i] < 0
        n = len(y)
        out[:, i] = np.where(pos, n / max(pos.sum(), 1), -n / max(neg.sum(), 1))
    return out


@pytest.fixture(scope="module")
def reservoirs():
    return R.make_reservoirs(jax.random.PRNGKey(3), 30, N_IN)


def test_paper_matrices(reservoirs):
    w = 0.95 * np.asarray(reservoirs.w_unit, np.float64)
    radii = np.array([np.abs(np.linalg.eigvals(m)).max() for m in w])
    assert np.abs(radii - 0.95).max() < 1e-3
    w_in = np.asarray(reservoirs.w_in)
    np.testing.assert_allclose(np.unique(w_in), [-0.15, 0.0, 0.15], rtol=1e-7)
    frac = (w_in != 0).mean()
    assert abs(frac - 0.3) < 0.01                      # 30 x 400 x 8 Bernoulli(0.3) draws
    assert abs((w_in > 0).sum() / (w_in != 0).sum() - 0.5) < 0.02
    # distinct seeds give distinct reservoirs, one key gives the same ones again
    assert not np.allclose(w[0], w[1])
    again = R.make_reservoirs(jax.random.PRNGKey(3), 30, N_IN)
    np.testing.assert_array_equal(np.asarray(again.w_unit), np.asarray(reservoirs.w_unit))


def test_spectral_radius_of_other_matrices():
    rng = np.random.default_rng(1)
    for m in (rng.standard_normal((50, 50)), np.diag([0.3, -2.0, 1.5]), np.zeros((4, 4)),
              np.array([[0.0, 1.0], [-1.0, 0.0]]) * 0.7):
        ref = np.abs(np.linalg.eigvals(m)).max()
        assert float(R.spectral_radius(jnp.asarray(m, jnp.float32))) == pytest.approx(ref, rel=1e-3, abs=1e-7)


@pytest.mark.parametrize("hyper", [R.Hyperparameters(),
                                   R.Hyperparameters(spectral_radius=0.0),
                                   R.Hyperparameters(spectral_radius=1.2, input_scaling=2.0, leak_rate=0.3,
                                                     bias_input=0.5)])
def test_states_equal_float64_numpy(reservoirs, hyper):
    u = smooth_inputs(300)
    res = jax.tree.map(lambda x: x[0], reservoirs)
    states, last = R.harvest(res, hyper, jnp.asarray(u))
    w = np.asarray(res.w_unit, np.float64) * hyper.spectral_radius
    ref = numpy_esn(res.w_in, w, u, hyper.leak_rate, hyper.input_scaling, hyper.bias_input)
    np.testing.assert_allclose(np.asarray(states), ref, atol=2e-5)
    np.testing.assert_array_equal(np.asarray(last), np.asarray(states)[-1])
    # two chunks, the state carried over, equal one pass
    first, x = R.harvest(res, hyper, jnp.asarray(u[:130]))
    second, _ = R.harvest(res, hyper, jnp.asarray(u[130:]), x)
    np.testing.assert_allclose(np.concatenate([first, second]), states, atol=1e-6)
    if hyper.spectral_radius == 0:       # memoryless: the state is a function of u(t) alone
        np.testing.assert_allclose(np.asarray(states), np.tanh(u @ np.asarray(res.w_in)[:, :-1].T), atol=1e-6)


def test_fisher_relabelling():
    rng = np.random.default_rng(0)
    y = np.where(rng.random((200, 5)) < [[0.05, 0.2, 0.5, 0.9, 0.0]], 1.0, -1.0)
    fish = np.asarray(R.fisher_relabel(jnp.asarray(y)))
    sums, size = fish[:, :4].sum(axis=0), np.abs(fish[:, :4]).sum(axis=0)
    assert np.all(np.abs(sums) <= 1e-6 * size)         # zero up to float32 rounding
    n_plus = (y > 0).sum(0)
    np.testing.assert_allclose(fish[y[:, 1] > 0, 1], 200 / n_plus[1], rtol=1e-6)
    np.testing.assert_allclose(fish[y[:, 1] < 0, 1], -200 / (200 - n_plus[1]), rtol=1e-6)
    np.testing.assert_array_equal(fish[:, 4], -1.0)    # no positives: nothing to balance


def test_winner_take_all():
    out = jnp.array([[-0.5, -0.1, -2.0], [0.3, -0.1, 0.7], [-1.0, 0.2, -3.0]])
    np.testing.assert_array_equal(R.winner_take_all(out, R.Task(4, reject=True)), [0, 3, 2])
    np.testing.assert_array_equal(R.winner_take_all(out, R.Task(3, reject=False)), [1, 2, 1])


@pytest.mark.parametrize("task", [R.Task(4, reject=True), R.Task(6, reject=False)])
def test_cross_validation_equals_lstsq_refits(reservoirs, task):
    """Efficient CV (fold sums, one harvest) against refitting each fold from scratch with
    ``numpy.linalg.lstsq`` on float64 NumPy states."""
    n, k = 900, 3
    u = smooth_inputs(n, seed=2)
    classes = classes_from(u, task.n_classes)
    classes[::97] = -1                                   # unknown labels count nowhere
    res = jax.tree.map(lambda x: x[:3], reservoirs)
    confusion, readouts = R.cross_validate(res, R.Hyperparameters(), u, classes, task, k)
    assert confusion.shape == (1, 3, k, 2, task.n_classes, task.n_classes)
    bounds = R.fold_bounds(n, k)
    known = classes >= 0
    for s in range(3):
        w = 0.95 * np.asarray(res.w_unit[s], np.float64)
        z = np.concatenate([numpy_esn(res.w_in[s], w, u), np.ones((n, 1))], axis=1)
        for f, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
            test = np.zeros(n, bool)
            test[a:b] = True
            train = ~test & known
            target = numpy_fisher(classes[train], task.n_outputs, task.first_class)
            w_ref = np.linalg.lstsq(z[train], target, rcond=None)[0]
            ref_out, our_out = z @ w_ref, z @ readouts[0, s, f]
            # float32 states differ from these float64 ones by ~1e-6; cond(Z) ~ 2e4 makes that
            # ~5e-4 of the outputs (the solver itself is checked to 1e-6 below)
            scale = np.abs(ref_out).max()
            assert np.abs(our_out - ref_out).max() < 3e-3 * scale
            ref_pred = np.asarray(R.winner_take_all(jnp.asarray(ref_out), task))
            for split, mask in ((0, train), (1, test & known)):
                ref_conf = np.zeros((task.n_classes,) * 2, np.int64)
                np.add.at(ref_conf, (classes[mask], ref_pred[mask]), 1)
                diff = np.abs(confusion[0, s, f, split] - ref_conf).sum()
                assert diff <= 2 * max(1, mask.sum() // 500), (s, f, split, diff)   # near-ties only


def test_fit_equals_lstsq_on_the_same_states(reservoirs):
    n, task = 1500, R.Task(5, reject=True)
    u = smooth_inputs(n, seed=8)
    classes = classes_from(u, task.n_classes)
    res = jax.tree.map(lambda x: x[0], reservoirs)
    states, _ = R.harvest(res, R.Hyperparameters(), jnp.asarray(u))
    bounds = R.fold_bounds(n, 3)
    with jax.enable_x64(True):
        stats = [block_statistics(states[a:b], jnp.asarray(classes[a:b]), task)
                 for a, b in zip(bounds[:-1], bounds[1:])]
        w = np.asarray(fit_folds(jax.tree.map(lambda *x: jnp.stack(x), *stats), 0.0))
    z = np.concatenate([np.asarray(states, np.float64), np.ones((n, 1))], axis=1)
    assert np.linalg.cond(z) > 1e3                      # badly conditioned, as in the paper's data
    for f, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
        train = np.r_[0:a, b:n]
        ref = np.linalg.lstsq(z[train], numpy_fisher(classes[train], task.n_outputs, 1), rcond=None)[0]
        scale = np.abs(z @ ref).max()
        assert np.abs(z @ w[f] - z @ ref).max() < 1e-6 * scale


def test_chunked_passes_equal_one_pass(reservoirs):
    n = 1000
    u = smooth_inputs(n, seed=4)
    classes = classes_from(u, 5)
    task = R.Task(5, reject=True)
    res = jax.tree.map(lambda x: x[:2], reservoirs)
    one, w_one = R.cross_validate(res, R.Hyperparameters(), u, classes, task, 3)
    seen = []
    two, w_two = R.cross_validate(res, R.Hyperparameters(), u, classes, task, 3, chunk=128,
                                  progress=seen.append)
    assert sum(seen) == 2 * n                            # two passes over the data
    np.testing.assert_allclose(w_two, w_one, rtol=1e-6, atol=1e-6 * np.abs(w_one).max())
    assert np.abs(two - one).sum() <= 4


def test_grid_equals_separate_runs(reservoirs):
    u = smooth_inputs(400, seed=5)
    classes = classes_from(u, 4)
    task = R.Task(4, reject=False)
    res = jax.tree.map(lambda x: x[:2], reservoirs)
    grid = R.hyperparameter_grid(spectral_radius=[0.0, 0.95], leak_rate=[1.0, 0.5])
    conf, _ = R.cross_validate(res, grid, u, classes, task, 2)
    assert conf.shape[:2] == (4, 2)
    for i in range(4):
        h = R.Hyperparameters(*(float(v[i]) for v in grid))
        single, _ = R.cross_validate(res, h, u, classes, task, 2)
        assert np.abs(single[0] - conf[i]).sum() <= 2


def test_grid_points_vmapped_in_groups_equal_separate_runs(monkeypatch):
    """Grid points vmapped over one reservoir (one matrix-matrix product per step, each point's
    product scaled by its spectral radius), in groups bounded by a device budget, equal the
    points run one by one; a budget too small for one point is refused by name."""
    from rcnav.reservoir import crossval, memory

    u = smooth_inputs(400, seed=5)
    classes = classes_from(u, 4)
    task = R.Task(4, reject=False)
    res = R.make_reservoirs(jax.random.PRNGKey(4), 2, N_IN, R.Architecture(n_neurons=30))   # 200 > 31 weights
    grid = R.hyperparameter_grid(spectral_radius=[0.0, 0.5, 0.95, 1.2], leak_rate=[1.0, 0.5], input_scaling=[1.0])
    alone = np.stack([R.cross_validate(res, R.Hyperparameters(*(float(v[i]) for v in grid)), u, classes, task, 2,
                                       vectorize=False)[0][0] for i in range(8)])
    lone, _ = R.cross_validate(res, grid, u, classes, task, 2, vectorize=False, points_at_once=3)
    np.testing.assert_array_equal(lone, alone)           # looped: the groups change nothing
    # one call (8 points: the last group smaller than the compiled one), and two passes over
    # chunks (6 points, fewer programs to compile)
    for chunk, points, want in ((400, 8, [3, 3, 2]), (150, 6, [3, 3])):
        part = jax.tree.map(lambda v: v[:points], grid)
        programs = crossval._programs(crossval.seed_mesh(), tuple(crossval.fold_bounds(400, 2)), task, True)
        with jax.enable_x64(True):
            three = memory.program_bytes(crossval._probe(programs, res, jax.tree.map(lambda v: v[:3], grid), u,
                                                         classes, chunk).compile())
        monkeypatch.setattr(memory, "device_budget", lambda: three)      # room for 3 points
        sizes, validate = [], crossval._validate
        monkeypatch.setattr(crossval, "_validate", lambda p, r, g, *a: sizes.append(len(g.leak_rate)) or
                            validate(p, r, g, *a))
        groups, _ = R.cross_validate(res, part, u, classes, task, 2, chunk=chunk, vectorize=True)
        monkeypatch.setattr(crossval, "_validate", validate)
        assert sizes == want and groups.shape == alone[:points].shape
        assert np.abs(groups - alone[:points]).sum(axis=(2, 3, 4, 5)).max() <= 2
    monkeypatch.setattr(memory, "device_budget", lambda: 1)
    with pytest.raises(R.ReservoirConfigError, match="neurons = 30 on 150 samples: one grid point of 2 reservoirs"):
        R.cross_validate(res, grid, u, classes, task, 2, chunk=150, vectorize=True)
    with pytest.raises(R.ReservoirConfigError, match="points_at_once = 0"):
        R.cross_validate(res, grid, u, classes, task, 2, points_at_once=0)


@pytest.mark.subprocess
def test_seeds_split_over_devices_equal_one_device(tmp_path, reservoirs):
    """The same cross-validation on 4 CPU devices (a subprocess) gives the same counts."""
    u = smooth_inputs(300, seed=6)
    classes = classes_from(u, 3)
    res = jax.tree.map(lambda x: x[:6], reservoirs)       # 6 seeds on 4 devices: padded to 8
    np.savez(tmp_path / "data.npz", u=u, c=classes, w_in=res.w_in, w_unit=res.w_unit)
    here, _ = R.cross_validate(res, R.Hyperparameters(), u, classes, R.Task(3, False), 3)
    code = textwrap.dedent(f"""
        import jax, numpy as np, reservoir as R
        assert jax.device_count() == 4
        d = np.load({str(tmp_path / 'data.npz')!r})
        res = R.Reservoir(w_in=jax.numpy.asarray(d['w_in']), w_unit=jax.numpy.asarray(d['w_unit']))
        conf, _ = R.cross_validate(res, R.Hyperparameters(), d['u'], d['c'], R.Task(3, False), 3)
        np.save({str(tmp_path / 'conf.npy')!r}, conf)
    """)
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4", JAX_PLATFORMS="cpu")
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=300)
    there = np.load(tmp_path / "conf.npy")
    assert np.abs(there - here).sum() <= 2


def test_singular_systems_stay_finite(reservoirs):
    """Fewer training samples than features: the jitter keeps the fit finite."""
    u = smooth_inputs(150, seed=7)
    classes = classes_from(u, 3)
    res = jax.tree.map(lambda x: x[:1], reservoirs)
    conf, w = R.cross_validate(res, R.Hyperparameters(), u, classes, R.Task(3, False), 3)
    assert np.isfinite(w).all()
    assert conf[0, 0, :, 0].sum() == 2 * 150            # every training sample scored


def test_metrics():
    c = np.array([[50, 5, 5], [10, 20, 0], [0, 0, 10]])   # true x predicted, class 0 = no event
    r = R.rates(c, detection=True)
    assert r["error"] == pytest.approx(20 / 100)
    assert r["no_event_error"] == pytest.approx(40 / 100)
    assert r["hit_rate"] == pytest.approx(30 / 40)
    assert r["false_alarm_rate"] == pytest.approx(10 / 60)


@pytest.mark.parametrize("call, message", [
    (lambda res, u, c: R.cross_validate(res, R.Hyperparameters(), u, c, R.Task(3, False), 1), "folds = 1"),
    (lambda res, u, c: R.cross_validate(res, R.Hyperparameters(), u, c + 5, R.Task(3, False), 3), "label 7"),
    (lambda res, u, c: R.cross_validate(res, R.Hyperparameters(), u[:, :3], c, R.Task(3, False), 3), "columns"),
    (lambda res, u, c: R.cross_validate(res, R.Hyperparameters(), u[:10], c, R.Task(3, False), 3), "shape"),
    (lambda res, u, c: R.cross_validate(res, R.Hyperparameters(leak_rate=0.0), u, c, R.Task(3, False), 3),
     "leak_rate = 0.0"),
    (lambda res, u, c: R.cross_validate(res, R.Hyperparameters(ridge=-1.0), u, c, R.Task(3, False), 3),
     "ridge = -1.0"),
    (lambda res, u, c: R.hyperparameter_grid(radius=[1.0]), "'radius'"),
])
def test_bad_input_is_named(reservoirs, call, message):
    u = smooth_inputs(60)
    c = classes_from(u, 3)
    res = jax.tree.map(lambda x: x[:1], reservoirs)
    with pytest.raises(R.ReservoirConfigError, match=message):
        call(res, u, c)


def test_reservoirpy_peer(reservoirs):
    """reservoirpy with the same W and W_in: same states and readout predictions.

    reservoirpy's ``Reservoir`` also feeds u[t] into the state it returns for t (its
    x[t+1] = f(W_in u[t+1] + W x[t]) with its own index shift), so states line up as is.
    """
    rpy = pytest.importorskip("reservoirpy", minversion="0.4.2")
    from reservoirpy.nodes import Reservoir, Ridge
    del rpy
    n, task = 900, R.Task(4, reject=False)
    u = smooth_inputs(n, seed=9)
    classes = classes_from(u, task.n_classes)
    res = jax.tree.map(lambda x: x[:1], reservoirs)
    w, w_in = 0.95 * np.asarray(res.w_unit[0], np.float64), np.asarray(res.w_in[0], np.float64)
    peer_states = Reservoir(W=w, Win=w_in[:, :-1], bias=0.0).run(u.astype(np.float64))
    ours, _ = R.harvest(jax.tree.map(lambda x: x[0], res), R.Hyperparameters(), jnp.asarray(u))
    np.testing.assert_allclose(np.asarray(ours), peer_states, atol=2e-5)
    _, readouts = R.cross_validate(res, R.Hyperparameters(), u, classes, task, 3)
    z = np.concatenate([peer_states, np.ones((n, 1))], axis=1)
    bounds = R.fold_bounds(n, 3)
    for f, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
        train = np.r_[0:a, b:n]
        ridge = Ridge(ridge=0.0).fit(peer_states[train], numpy_fisher(classes[train], task.n_outputs, 0))
        peer_out = ridge.run(peer_states)
        our_out = z @ readouts[0, 0, f]
        assert np.abs(our_out - peer_out).max() < 3e-3 * np.abs(peer_out).max()
        agree = (np.argmax(our_out[a:b], 1) == np.argmax(peer_out[a:b], 1)).mean()
        assert agree > 0.99


def test_predictions_match_the_confusion_counts(reservoirs):
    """Per-sample test predictions (each sample by its own fold's readout) count up to the
    test half of the confusion; a readout fitted on everything scores its own data better."""
    n, task = 900, R.Task(4, reject=True)
    u = smooth_inputs(n, seed=10)
    classes = classes_from(u, task.n_classes)
    res = jax.tree.map(lambda x: x[:2], reservoirs)
    conf, readouts = R.cross_validate(res, R.Hyperparameters(), u, classes, task, 3)
    _, predicted = R.cv_predictions(res, R.Hyperparameters(), u, readouts[0], task, 3)
    for s in range(2):
        counts = np.zeros((task.n_classes,) * 2, np.int64)
        np.add.at(counts, (classes, predicted[s]), 1)
        assert np.abs(counts - conf[0, s, :, 1].sum(0)).sum() <= 2
    full = R.fit_readouts(res, R.Hyperparameters(), u, classes, task)
    _, own = R.predict(res, R.Hyperparameters(), u, full, task)
    assert (own != classes[None]).mean() <= (predicted != classes[None]).mean()
