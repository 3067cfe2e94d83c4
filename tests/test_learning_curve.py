"""The learning curve: its rows are trainings on the first k trajectories scored on held-out
ones (equal to a separate ``rcnav.train`` of the same stores), with the memoryless baseline,
and its datasets are reused."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.slow      # generations and several nested trainings


def test_sizes_double_up_to_all():
    from rcnav.analysis.learning_curve import CurveConfig

    assert CurveConfig(trajectories=8).sizes == [1, 2, 4, 8]
    assert CurveConfig(trajectories=6).sizes == [1, 2, 4, 6] and CurveConfig(trajectories=1).sizes == [1]


def test_rows_are_trainings_on_held_out_trajectories(tmp_path):
    import rcnav
    from rcnav.analysis.learning_curve import CurveConfig, datasets, learning_curve, write_curve
    from rcnav.analysis.reproduce import SELECTED_INPUT_SCALINGS
    from rcnav.analysis.train import TRAJECTORY_WASHOUT

    config = CurveConfig(experiment=3, trajectories=2, held_out=1, neurons=(20,), seeds=2, steps_factor=0.05)
    rows = learning_curve(tmp_path, config, progress=False)
    assert [(r["trajectories"], r["spectral_radius"]) for r in rows] == [(1, 0.95), (2, 0.95), (2, 0.0)]
    assert rows[1]["train_samples"] == 2 * rows[0]["train_samples"] == 2 * (90 - TRAJECTORY_WASHOUT)
    train, held = datasets(tmp_path, config, progress=False)
    assert [p.name for p in train + held] == ["maze64_seed0.zarr", "maze64_seed1.zarr", "maze64_seed2.zarr"]
    stamp = [p.stat().st_mtime_ns for p in train + held]
    result = rcnav.train([str(p) for p in train], task="location", held_out=[str(held[0])], seeds=2, neurons=20,
                         folds=3, select_input_scaling=SELECTED_INPUT_SCALINGS)
    for readout in ("selected", "paper"):
        assert rows[1][f"{readout}_held_out_mean"] == pytest.approx(float(np.mean(result.held_out_error(readout))),
                                                                     abs=1e-12)
    starts = {tuple(np.round(rcnav.open_dataset(p).attrs["start_pose"], 3)) for p in train + held}
    assert len(starts) == 3                         # random starts: three different tours
    paths = write_curve(tmp_path, rows)
    assert "(memoryless)" in paths["md"].read_text() and paths["png"].stat().st_size > 0
    learning_curve(tmp_path, config, progress=False)
    assert [p.stat().st_mtime_ns for p in train + held] == stamp      # the trajectories are reused
