"""``rcnav import`` and ``rcnav train`` end to end, and their answers to bad input."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from scipy.io import savemat

from rcnav.analysis.cli import main

pytestmark = pytest.mark.slow      # not in the fast subset (-m 'not slow')


def arrays(n=240, n_in=5, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n)
    inputs = (0.5 + 0.4 * np.sin(t[:, None] / (5 + 3 * np.arange(n_in))[None, :])
              + 0.02 * rng.standard_normal((n, n_in))).astype(np.float32)
    location = (t // 20) % 4
    event = np.where(t % 30 < 3, 1 + (t // 30) % 2, 0)
    return inputs, event, location


def run(argv, capsys):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_import_npz_and_mat_then_train(tmp_path, capsys):
    inputs, event, location = arrays()
    np.savez(tmp_path / "data.npz", inputs=inputs, event=event, location=location)
    savemat(tmp_path / "data.mat", {"u": inputs, "ev": event[:, None] + 1, "loc": location[None, :] + 1})
    assert run(["import", str(tmp_path / "data.npz"), "--out", str(tmp_path / "a.zarr")], capsys)[0] == 0
    code, _, err = run(["import", str(tmp_path / "data.mat"), "--out", str(tmp_path / "b.zarr"),
                        "--inputs-key", "u", "--event-key", "ev", "--location-key", "loc",
                        "--label-base", "1"], capsys)
    assert code == 0, err
    from rcnav.sim.dataset import open_dataset
    a, b = open_dataset(tmp_path / "a.zarr"), open_dataset(tmp_path / "b.zarr")
    for d in (a, b):
        np.testing.assert_array_equal(d["inputs"], inputs)
        np.testing.assert_array_equal(d["event"], event)
        np.testing.assert_array_equal(d["location"], location)
    assert a.attrs["n_events"] == 2 and a.attrs["n_locations"] == 4

    for task in ("events", "location"):
        out = tmp_path / f"train_{task}"
        code, stdout, err = run(["train", "--data", str(tmp_path / "a.zarr"), "--task", task, "--seeds", "3",
                                 "--folds", "3", "--neurons", "40", "--spectral-radius", "0,0.9",
                                 "--out", str(out), "--quiet"], capsys)
        assert code == 0, err
        assert "test error" in stdout
        rows = list(csv.DictReader(open(out / "errors.csv")))
        assert len(rows) == 2 * 3 * 3 * 2                  # grid x seeds x folds x splits
        assert all(0.0 <= float(r["error"]) <= 1.0 for r in rows)
        assert sum(int(r["samples"]) for r in rows if r["split"] == "test") == 2 * 3 * 240
        if task == "events":
            assert {"hit_rate", "false_alarm_rate", "no_event_error"} <= set(rows[0])
        summary = json.loads((out / "summary.json").read_text())["summary"]
        assert [s["spectral_radius"] for s in summary] == [0.0, 0.9]
        conf = np.load(out / "confusion.npz")["confusion"]
        assert conf.shape[:4] == (2, 3, 3, 2)

    # the same command twice: the same errors, bit for bit
    again = tmp_path / "again"
    run(["train", "--data", str(tmp_path / "a.zarr"), "--task", "location", "--seeds", "3", "--neurons", "40",
         "--spectral-radius", "0,0.9", "--out", str(again), "--quiet"], capsys)
    assert (again / "errors.csv").read_bytes() == (tmp_path / "train_location" / "errors.csv").read_bytes()


def test_train_on_a_generated_store(tmp_path, capsys):
    store = tmp_path / "corridor.zarr"
    assert run(["generate", "--world", "corridor", "--steps", "30000", "--no-full-rate", "--out", str(store),
                "--quiet"], capsys)[0] == 0
    code, stdout, err = run(["train", "--data", str(store), "--task", "events", "--seeds", "2", "--neurons", "50",
                             "--out", str(tmp_path / "t"), "--quiet"], capsys)
    assert code == 0, err
    summary = json.loads((tmp_path / "t" / "summary.json").read_text())["summary"][0]
    assert summary["test_no_event_error_mean"] > 0          # the corridor has events


@pytest.fixture
def imported(tmp_path, capsys):
    inputs, event, location = arrays()
    np.savez(tmp_path / "loc_only.npz", inputs=inputs, location=location)
    run(["import", str(tmp_path / "loc_only.npz"), "--out", str(tmp_path / "loc.zarr")], capsys)
    return tmp_path


@pytest.mark.parametrize("make, argv, message", [
    (None, ["train", "--data", "{d}/missing.zarr", "--task", "events", "--out", "{d}/o"], "not found"),
    (None, ["train", "--data", "{d}/loc.zarr", "--task", "events", "--out", "{d}/o"], "no 'event' labels"),
    (None, ["train", "--data", "{d}/loc.zarr", "--task", "location", "--folds", "1", "--out", "{d}/o"],
     "folds = 1"),
    (None, ["train", "--data", "{d}/loc.zarr", "--task", "location", "--leak-rate", "1.5", "--out", "{d}/o"],
     "leak_rate = 1.5"),
    (None, ["train", "--data", "{d}/loc.zarr", "--task", "location", "--out", "{d}/loc.zarr"],
     "not empty"),
    (lambda d: np.savez(d / "s.npz", inputs=np.ones((10, 2)), event=-np.ones(10, int)),
     ["import", "{d}/s.npz", "--out", "{d}/x.zarr"], r"event\[0\] = -1"),
    (lambda d: np.savez(d / "s.npz", inputs=np.full((10, 2), np.nan), event=np.zeros(10, int)),
     ["import", "{d}/s.npz", "--out", "{d}/x.zarr"], r"inputs\[0, 0\] = nan"),
    (lambda d: np.savez(d / "s.npz", inputs=np.ones((10, 2)), event=np.zeros(9, int)),
     ["import", "{d}/s.npz", "--out", "{d}/x.zarr"], r"shape \(9,\)"),
    (lambda d: np.savez(d / "s.npz", inputs=np.ones((10, 2)), event=np.full(10, 0.5)),
     ["import", "{d}/s.npz", "--out", "{d}/x.zarr"], "must be integers"),
    (lambda d: np.savez(d / "s.npz", x=np.ones((10, 2))),
     ["import", "{d}/s.npz", "--out", "{d}/x.zarr"], "no array 'inputs'"),
    (lambda d: (d / "s.txt").write_text("1 2 3"),
     ["import", "{d}/s.txt", "--out", "{d}/x.zarr"], ".npz"),
    (lambda d: (d / "s.npz").write_bytes(b"not a zip"),
     ["import", "{d}/s.npz", "--out", "{d}/x.zarr"], "cannot be read"),
    (None, ["import", "{d}/loc_only.npz", "--out", "{d}/loc.zarr"], "exists"),
])
def test_bad_input_is_one_line_and_keeps_what_exists(imported, capsys, make, argv, message):
    d = imported
    if make:
        make(d)
    before = sorted(p.name for p in (d / "loc.zarr").rglob("*"))
    code, _, err = run([a.format(d=d) for a in argv], capsys)
    assert code == 2
    assert err.startswith("rcnav: error: ") and err.count("\n") == 1, err
    assert __import__("re").search(message, err), err
    assert sorted(p.name for p in (d / "loc.zarr").rglob("*")) == before
    assert not (d / "x.zarr").exists()
