"""``rcnav sweep``: its resampling is the generator's, its rows are separate trainings, a
killed sweep continues to the same rows, and bad input is refused by name."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from rcnav import reservoir as R
from rcnav.analysis import sweep as S
from rcnav.analysis.cli import main
from rcnav.reservoir.nested import Readout, nested_cross_validate
from rcnav.sim.dataset import open_dataset

GRID = dict(experiment=1, spectral_radius=(0.0, 0.95), input_scaling=(1.0,), leak_rate=(1.0,), neurons=(10,),
            resample=(50, 100), seeds=2)


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A short corridor trajectory with its full-rate readings (120 samples at factor 100)."""
    from rcnav.sim.config import RolloutConfig
    from rcnav.sim.generate import generate

    path = tmp_path_factory.mktemp("sweep") / "corridor.zarr"
    return generate(RolloutConfig(world="corridor", steps=12_000, chunk_steps=6_000, seed=0), path, progress=False)


class Killed(Exception):
    pass


@pytest.mark.slow
def test_sweep_rows_are_separate_trainings_and_a_killed_sweep_continues(store, tmp_path, monkeypatch):
    # resampled from the full-rate readings at the store's own factor: the stored samples
    stored = open_dataset(store)
    inputs, labels, n_classes, reject = S.resampled(store, 100, "events")
    np.testing.assert_array_equal(inputs, stored["inputs"])
    np.testing.assert_array_equal(labels, stored["event"])
    assert reject and n_classes == int(stored.attrs["n_events"]) + 1

    config = S.SweepConfig(data=str(store), **GRID)
    out = tmp_path / "sweep"

    def kill(index):
        raise Killed

    with pytest.raises(Killed):                 # killed after its first batch's rows were written
        S.sweep(out, config, progress=False, on_batch=kill)
    assert len(S.read_rows(out / "sweep.csv")) == 2
    rows = S.sweep(out, config, progress=False)
    assert len(rows) == 4 and (out / "sweep.md").exists()
    assert sorted(p.name for p in out.glob("sweep_*.png")) == ["sweep_spectral_radius_resample.png"]

    # a row is the nested selection of its point alone, on the samples at its factor
    row = next(r for r in rows if r["spectral_radius"] == 0.95 and r["resample"] == 100)
    res = R.make_reservoirs(jax.random.PRNGKey(0), 2, inputs.shape[1], R.Architecture(n_neurons=10))
    alone = nested_cross_validate(res, R.Hyperparameters(spectral_radius=0.95), inputs, labels,
                                  R.Task(n_classes, True), 3, Readout())
    selected = R.rates(alone.confusion.sum(axis=2), True)["error"][0, :, 1]
    paper = R.rates(alone.paper_confusion.sum(axis=2), True)["error"][0, :, 1]
    assert row["selected_test"] == pytest.approx(selected.mean(), abs=1e-12)
    assert row["paper_test"] == pytest.approx(paper.mean(), abs=1e-12)

    # done points are not run again ...
    real = S.run_batch
    monkeypatch.setattr(S, "run_batch", lambda *a: (_ for _ in ()).throw(AssertionError("ran again")))
    again = S.sweep(out, config, progress=False)
    assert [S._key(r) for r in again] == [S._key(r) for r in rows]
    assert [r["selected_test"] for r in again] == [r["selected_test"] for r in rows]
    # ... and a value more adds its rows beside the others, which stay as they were
    ran = []
    monkeypatch.setattr(S, "run_batch", lambda store, c, n, f: ran.append(f) or real(store, c, n, f))
    more = S.sweep(out, S.SweepConfig(data=str(store), **{**GRID, "resample": (50, 100, 200)}), progress=False)
    assert ran == [200] and len(more) == 6
    before = {S._key(r): r["selected_test"] for r in rows}
    assert all(before[S._key(r)] == r["selected_test"] for r in more if S._key(r) in before)
    assert S.sweep(out, config, progress=False, overwrite=True) and len(S.read_rows(out / "sweep.csv")) == 4
    assert sorted(p.name for p in out.glob("sweep_*.png")) == ["sweep_spectral_radius_resample.png"]


@pytest.mark.slow
def test_the_paper_readout_swept_alone_is_the_nested_sweeps_paper_column(store, tmp_path):
    grid = {**GRID, "resample": (100,)}
    nested = S.sweep(tmp_path / "nested", S.SweepConfig(data=str(store), **grid), progress=False)
    paper = S.sweep(tmp_path / "paper", S.SweepConfig(data=str(store), readout="paper", **grid), progress=False)
    assert [S._key(r) for r in paper] == [S._key(r) for r in nested]
    assert [r["paper_test"] for r in paper] == [r["paper_test"] for r in nested]
    assert [r["paper_test_sd"] for r in paper] == [r["paper_test_sd"] for r in nested]
    assert all(np.isnan(r["selected_test"]) for r in paper)
    md = (tmp_path / "paper" / "sweep.md").read_text()
    assert "Least mean test error (paper's readout)" in md and "| — | " in md
    with pytest.raises(S.SweepError, match="readout 'paper' -> 'nested'"):
        S.sweep(tmp_path / "paper", S.SweepConfig(data=str(store), **grid), progress=False)


def test_bad_sweeps_are_refused_by_name(store, tmp_path, capsys):
    with pytest.raises(S.SweepError, match="resample = 7"):
        S.SweepConfig(data=str(store), **{**GRID, "resample": (7,)}).validate()
    with pytest.raises(S.SweepError, match="spectral_radius = .*0.95, 0.95"):
        S.SweepConfig(data=str(store), **{**GRID, "spectral_radius": (0.95, 0.95)}).validate()
    with pytest.raises(S.SweepError, match="readout = 'ridge'"):
        S.SweepConfig(data=str(store), readout="ridge", **GRID).validate()
    with pytest.raises(S.SweepError, match="leak_rate"):
        S.SweepConfig(data=str(store), **{**GRID, "leak_rate": (1.5,)}).validate()
    with pytest.raises(S.SweepError, match="data = .*not found"):
        S.SweepConfig(data=str(tmp_path / "none.zarr"), **GRID).validate()
    with pytest.raises(S.SweepError, match="resample = 2000: 6 samples are too few for 3 folds"):
        S.SweepConfig(data=str(store), **{**GRID, "resample": (2000,)}).validate()
    lone = tmp_path / "lone"
    lone.mkdir()
    (lone / "sweep.csv").write_text("spectral_radius\n")
    with pytest.raises(S.SweepError, match="sweep.csv without its sweep.json"):
        S.sweep(lone, S.SweepConfig(data=str(store), **GRID), progress=False)
    out = tmp_path / "other"
    out.mkdir()
    (out / "sweep.json").write_text('{"experiment": 3}')
    assert main(["sweep", "--experiment", "1", "--data", str(store), "--out", str(out), "--quiet"]) == 2
    assert "holds a sweep of another configuration (experiment 3 -> 1" in capsys.readouterr().err
