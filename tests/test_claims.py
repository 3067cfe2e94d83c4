"""The paper's claims section (``analysis.claims``): the verdict rule on known rows, the section
without the optional runs, and a small run of the sweeps and baselines it reads."""

from __future__ import annotations

import pytest

from rcnav.analysis import claims as K
from rcnav.reservoir.trained import Training


def row(radius, factor, paper, selected):
    return {"spectral_radius": radius, "resample": factor, "paper_test": paper, "selected_test": selected,
            "input_scaling": 1.0, "leak_rate": 1.0, "neurons": 400}


def test_verdicts_follow_the_stated_rule():
    rows = [row(0.0, 100, 0.60, 0.50), row(0.95, 100, 0.105, 0.12), row(1.25, 100, 0.10, 0.09),
            row(0.95, 50, 0.20, 0.05), row(0.95, 200, 0.30, 0.30)]
    v = {(x["claim"], x["readout"]): x for x in K.verdicts(rows)}
    radius_paper = v[("spectral radius 0.95 near optimal", "paper's")]
    assert radius_paper["best_value"] == 1.25 and radius_paper["gap"] == pytest.approx(0.005)
    assert radius_paper["confirmed"]                                       # 0.5 point <= 1 point
    radius_sel = v[("spectral radius 0.95 near optimal", "selected")]
    assert radius_sel["gap"] == pytest.approx(0.03) and not radius_sel["confirmed"]
    assert radius_sel["values"] == 3                                       # read at factor 100 only
    factor_paper = v[("resampling factor 100 optimal", "paper's")]
    assert factor_paper["best_value"] == 100 and factor_paper["gap"] == 0 and factor_paper["confirmed"]
    factor_sel = v[("resampling factor 100 optimal", "selected")]
    assert factor_sel["best_value"] == 50 and not factor_sel["confirmed"]  # read at radius 0.95 only
    # equal errors: the value nearer the paper's wins, so a tie confirms
    tie = K.verdicts([row(0.5, 100, 0.1, 0.1), row(0.95, 100, 0.1, 0.1)])
    assert all(x["confirmed"] and x["best_value"] in (0.95, 100) for x in tie)


def test_section_without_the_optional_runs_says_how_to_run_them():
    ablation = [{"experiment": 3, "all 35 inputs": (0.10, 0.01), "17 distances": (0.11, 0.01)},
                {"experiment": 4, "all 35 inputs": (0.10, 0.01), "17 distances": (0.15, 0.01)}]
    text = K.claims_markdown(None, ablation)
    assert "exp. 3 +1.0 points (confirmed)" in text and "exp. 4 +5.0 points (not confirmed)" in text
    assert "rcnav reproduce --claims" in text


@pytest.mark.slow
def test_run_claims_reads_its_sweep_and_baselines(tmp_path):
    from rcnav.sim.config import RolloutConfig
    from rcnav.sim.generate import generate

    store = generate(RolloutConfig(world="corridor", steps=12_000, chunk_steps=6_000, seed=0),
                     tmp_path / "corridor.zarr", progress=False)
    tiny = Training(hidden=(4,), learning_rates=(1e-2,), weight_decays=(0.0,), max_epochs=10, patience=3)
    found = K.run_claims(tmp_path / "run", seeds=2, baseline_seeds=1, experiments=(1,), radii=(0.0, 0.95),
                         factors=(50, 100), training=tiny, sweep_data={1: store}, baseline_data={1: store},
                         neurons=10, progress=False)
    assert list(found) == [1] and len(found[1]["sweep"]) == 4
    assert [r["model"] for r in found[1]["baselines"]] == ["esn_selected", "esn_paper", "esn_memoryless",
                                                           "gru", "lstm", "mlp"]
    assert (tmp_path / "run" / "claims" / "exp1" / "sweep" / "sweep.md").exists()
    text = K.claims_markdown(found, [])
    assert "spectral radius 0.95 near optimal" in text and "resampling factor 100 optimal" in text
    assert text.count("| 1 |") == 5                 # 4 verdict rows and one baseline row
