"""The reproduction pipeline at a tiny scale: every file, real images, and the table's numbers
equal to an independent training of the same data."""

from __future__ import annotations

import csv

import jax
import numpy as np
import pytest

from rcnav.analysis.experiments import EXPERIMENTS, SMOKE_SCALE
from rcnav.analysis.reproduce import dataset_path, reproduce

pytestmark = pytest.mark.slow      # not in the fast subset (-m 'not slow')

TINY = SMOKE_SCALE


@pytest.fixture
def run(smoke_reproduction):
    return smoke_reproduction       # conftest.py: one reproduction at TINY scale per session


def test_every_file(run):
    out, tables = run
    for name in ("table1.md", "table1.csv", "ablation.md", "report.md", "results.json",
                 "figure3_events.png", "figure4_occupancy.png", "figure5_kidnapping.png"):
        assert (out / name).stat().st_size > 0, name
    report = (out / "report.md").read_text()
    assert "## Deviations from the paper" in report and "## Versions" in report
    assert len(tables["table1"]) == 5 and len(tables["ablation"]) == 3


def test_the_error_anatomy_is_reported_and_adds_up(run):
    """The report's 'where the errors lie': its out-of-fold error is Table 1's test error (the same
    cross-validated predictions), and slips and the rest split it."""
    out, tables = run
    assert "### Where the errors lie" in (out / "report.md").read_text()
    for row in tables["table1"]:
        for readout in ("paper", "selected"):
            error, share, left = (row[f"{readout}_{k}"] for k in ("out_of_fold_error", "slip_share",
                                                                  "error_without_slips"))
            assert error == pytest.approx(row[f"{readout}_test_error_mean"], abs=1e-12)
            assert 0 <= share <= 1 and 0 <= left <= error
            assert (row[f"{readout}_neighbour_share"] is None) == (row["task"] == "events")
            assert (row[f"{readout}_slips_by_event"] is None) == (row["task"] != "events")
            if row["task"] == "events":
                assert len(row[f"{readout}_slips_by_event"]) == 4


def test_figures_are_images(run):
    import matplotlib.image as mpimg

    out, _ = run
    for name in ("figure3_events.png", "figure4_occupancy.png", "figure5_kidnapping.png"):
        image = mpimg.imread(out / name)
        assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 400
        assert image[..., :3].std() > 0.05          # not a blank canvas


def test_table_numbers_are_the_trainings(run):
    """Table 1's errors, read back, equal a separate cross-validation of the same stores."""
    from rcnav import reservoir as R
    from rcnav.reservoir.metrics import rates
    from rcnav.analysis.reproduce import SELECTED_INPUT_SCALINGS
    from rcnav.reservoir.nested import Readout, nested_cross_validate
    from rcnav.sim.dataset import open_dataset

    out, tables = run
    rows = {int(r["experiment"]): r for r in csv.DictReader(open(out / "table1.csv"))}
    for a in tables["ablation"]:        # the ablation's full-input column is Table 1's test error
        assert a["all 35 inputs"][0] == pytest.approx(float(rows[a["experiment"]]["selected_test_error_mean"]),
                                                      abs=1e-12)
    for e in EXPERIMENTS:
        data = open_dataset(dataset_path(out, e.world, TINY.steps(e), 0))
        if e.task == "events":
            task, classes = R.Task(int(data.attrs["n_events"]) + 1, True), data["event"]
        else:
            task, classes = R.Task(int(data.attrs["n_locations"]), False), data["location"]
        res = R.make_reservoirs(jax.random.PRNGKey(0), TINY.seeds, 35, R.Architecture(TINY.neurons))
        for radius, split in ((0.95, "test"), (0.0, "baseline_test")):
            hyper = R.Hyperparameters(spectral_radius=radius)
            conf, _ = R.cross_validate(res, hyper, data["inputs"], np.asarray(classes, np.int64), task, e.folds)
            expected = rates(conf.sum(axis=2), task.reject)["error"][0, :, 1].mean()
            assert float(rows[e.id][f"paper_{split}_error_mean"]) == pytest.approx(expected, abs=1e-12), (e.id, split)
            nested = nested_cross_validate(res, hyper, data["inputs"], np.asarray(classes, np.int64), task, e.folds,
                                           Readout(input_scalings=SELECTED_INPUT_SCALINGS))
            expected = rates(nested.confusion.sum(axis=2), task.reject)["error"][0, :, 1].mean()
            assert float(rows[e.id][f"selected_{split}_error_mean"]) == pytest.approx(expected, abs=1e-12)
        assert float(rows[e.id]["paper_figure_test_error"]) == e.paper_test
        assert int(rows[e.id]["samples"]) == len(classes)


def test_rerun_reuses_the_datasets_and_adds_videos(run, tmp_path):
    import imageio_ffmpeg

    from rcnav.analysis.reproduce import VIDEO_FRAMES
    from rcnav.sim.dataset import open_dataset

    out, tables = run
    before = {p: p.stat().st_mtime_ns for p in (out / "data").glob("*/*.zarr/rcnav_commit.json")}
    again = reproduce(out, TINY, progress=False, videos=True)
    after = {p: p.stat().st_mtime_ns for p in (out / "data").glob("*/*.zarr/rcnav_commit.json")}
    assert len(before) == 5 + 1
    assert before == after                            # nothing regenerated
    assert again["table1"] == tables["table1"]        # same command, same numbers
    report = (out / "report.md").read_text()
    assert "## Videos" in report
    for e in EXPERIMENTS:
        video = out / "videos" / f"exp{e.id}.mp4"
        assert f"({video.relative_to(out)})" in report
        reader = imageio_ffmpeg.read_frames(str(video))
        assert tuple(next(reader)["size"]) == (640, 480)
        samples = len(open_dataset(dataset_path(out, e.world, TINY.steps(e), 0)))
        assert sum(1 for _ in reader) == min(samples, VIDEO_FRAMES), e.id
        with np.load(out / "videos" / f"exp{e.id}_predictions.npz") as f:
            assert str(f["task"]) == e.task and len(f["predicted"]) == samples
    assert (out / "videos" / "kidnap.mp4").stat().st_size > 0


def test_a_store_of_other_code_is_generated_anew(run, capsys):
    """A complete dataset whose recorded code fingerprint differs is not reused."""
    import zarr

    from rcnav.analysis.reproduce import generate_all
    from rcnav.sim.dataset import open_dataset
    from rcnav.sim.generate import code_fingerprint

    out, _ = run
    e = EXPERIMENTS[0]
    path = dataset_path(out, e.world, TINY.steps(e), 0)
    want = np.asarray(open_dataset(path)["inputs"]).copy()
    root = zarr.open_group(str(path), mode="r+")
    root.attrs["rcnav"] = {**root.attrs["rcnav"], "code": "written-elsewhere"}
    others = {p: p.stat().st_mtime_ns for p in (out / "data").glob("*/*.zarr/rcnav_commit.json") if p.parent != path}
    generate_all(out, TINY, 1, progress=False)
    assert "generating it anew" in capsys.readouterr().out
    again = open_dataset(path)
    assert again.attrs["code"] == code_fingerprint()
    np.testing.assert_array_equal(again["inputs"], want)         # the same command, the same data
    assert others == {p: p.stat().st_mtime_ns for p in others}   # the sound stores are kept


def test_the_quick_scale_reads_as_the_full_one(tmp_path):
    """QUICK_SCALE cuts the reservoirs, not the data: on one dataset (a reduced case: 600
    samples, 100 neurons) the mean test error of its reservoirs is within 2 points of the
    paper scale's."""
    import rcnav
    from rcnav.analysis.experiments import PAPER_SCALE, QUICK_SCALE

    assert QUICK_SCALE.steps_factor == PAPER_SCALE.steps_factor and QUICK_SCALE.neurons == PAPER_SCALE.neurons
    store = rcnav.generate("corridor", tmp_path / "c.zarr", steps=60_000)
    errors = {s: rcnav.train(store, task="events", seeds=s, neurons=100).test_error.mean()
              for s in (QUICK_SCALE.seeds, PAPER_SCALE.seeds)}
    assert abs(errors[QUICK_SCALE.seeds] - errors[PAPER_SCALE.seeds]) <= 0.02, errors
