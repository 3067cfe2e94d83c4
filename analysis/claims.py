"""The paper's claims without figures, tested (``rcnav reproduce --claims``; issue 22).

1. Spectral radius: "a quick grid search showed that 0.95 is near optimal for all cases"
   (sec. 2). 2. Resampling: "A grid search of the resampling rate showed that the optimal time
   range was achieved with a resampling factor of 100" (sec. 4.1; "also 100" for sec. 4.2).
   Both from one ``rcnav sweep`` per experiment over ``RADII`` x ``FACTORS`` (the paper's
   input scaling, leak and size; trajectory 0 with its full-rate readings, each factor
   resampled from them), the radius claim read at factor 100 and the factor claim at radius
   0.95. 3. "Experiments only considering distance sensors ... result in the same performance"
   (sec. 4.2): the reproduction's distance-only ablation. 4. No claim, an open question: a
   trained recurrent network on the same folds (``rcnav baselines``).

"Near optimal" is decided by a rule fixed before any measurement: the paper's value's mean test
error at most ``NEAR`` (1 point) above the least over the grid, for each readout (the paper's
own and the selected one). "The same performance": within the ablation target (2 points).
"""

from __future__ import annotations

from pathlib import Path

from .experiments import EXPERIMENTS, PAPER_TARGETS

RADII = (0.0, 0.25, 0.5, 0.75, 0.95, 1.25, 1.5)
FACTORS = (25, 50, 100, 200, 400)
NEAR = 0.01
PAPER_RADIUS, PAPER_FACTOR = 0.95, 100


def run_claims(out: str | Path, seeds: int, baseline_seeds: int = 3, experiments=None, radii=RADII,
               factors=FACTORS, training=None, sweep_data: dict | None = None, baseline_data: dict | None = None,
               neurons: int = 400, key: int = 0, progress: bool = True) -> dict:
    """The sweeps and baselines of every experiment (``experiments``: ids, default all) into
    ``out/claims/expN/{sweep,baselines}`` (each resumable); returns ``{id: {"sweep": rows,
    "baselines": rows}}``. ``sweep_data`` / ``baseline_data``: stores by experiment id (default:
    the sweep generates trajectory 0 with full-rate readings; the baselines use the reproduction's
    trajectory 0 at the paper's length under ``out/data``, generated there if missing)."""
    from .baselines import BaselineConfig, dataset, run_baselines
    from .sweep import SweepConfig, sweep

    out = Path(out)
    found = {}
    for e in EXPERIMENTS:
        if experiments is not None and e.id not in experiments:
            continue
        where = out / "claims" / f"exp{e.id}"
        rows = sweep(where / "sweep", SweepConfig(
            experiment=e.id, spectral_radius=tuple(radii), input_scaling=(1.0,), leak_rate=(1.0,),
            neurons=(neurons,), resample=tuple(factors), seeds=seeds, key=key,
            data=None if sweep_data is None else str(sweep_data[e.id])), progress=progress)
        store = (baseline_data or {}).get(e.id) or dataset(out, BaselineConfig(experiment=e.id), progress)
        base = run_baselines(where / "baselines", BaselineConfig(
            experiment=e.id, seeds=baseline_seeds, reservoirs=seeds, neurons=neurons, key=key, training=training,
            data=str(store)), progress=progress)
        found[e.id] = {"sweep": rows, "baselines": base}
    return found


def _best(rows: list[dict], axis: str, column: str) -> dict:
    return min(rows, key=lambda r: (r[column], abs(r[axis] - {"spectral_radius": PAPER_RADIUS,
                                                                "resample": PAPER_FACTOR}[axis])))


def verdicts(sweep_rows: list[dict]) -> list[dict]:
    """One row per (claim, readout): the paper's value's error, the best value and its error,
    and whether the paper's value is within ``NEAR`` of it."""
    out = []
    for claim, axis, fixed, fixed_value, paper in (
            ("spectral radius 0.95 near optimal", "spectral_radius", "resample", PAPER_FACTOR, PAPER_RADIUS),
            ("resampling factor 100 optimal", "resample", "spectral_radius", PAPER_RADIUS, PAPER_FACTOR)):
        line = [r for r in sweep_rows if r[fixed] == fixed_value]
        at = [r for r in line if r[axis] == paper]
        if not at:
            continue
        for readout, column in (("paper's", "paper_test"), ("selected", "selected_test")):
            best = _best(line, axis, column)
            gap = at[0][column] - best[column]
            out.append({"claim": claim, "readout": readout, "paper_value_error": at[0][column],
                        "best_value": best[axis], "best_error": best[column], "gap": gap,
                        "confirmed": gap <= NEAR + 1e-9, "values": len(line)})   # 1.0 point exactly: near
    return out


def claims_markdown(claims: dict | None, ablation: list[dict]) -> str:
    """The report's section: each claim with its figures and a verdict."""
    lines = ["Each claim the paper makes without figures, measured. Rule fixed before measuring: a value is "
             f"'near optimal' when its mean test error is at most {100 * NEAR:g} point above the least over the "
             "grid (per readout); 'the same performance' is within "
             f"{100 * PAPER_TARGETS['ablation_points']:g} points.", ""]
    lines += ["Distance sensors only (sec. 4.2, 'the same performance'): "
              + "; ".join(f"exp. {r['experiment']} {100 * (r['17 distances'][0] - r['all 35 inputs'][0]):+.1f} points "
                          f"({'confirmed' if abs(r['17 distances'][0] - r['all 35 inputs'][0]) <= PAPER_TARGETS['ablation_points'] else 'not confirmed'})"  # noqa: E501
                          for r in ablation) + " (selected readout; the ablation table above).", ""]
    if not claims:
        lines += ["Spectral radius, resampling factor and trained recurrent networks: not run here (`rcnav "
                  "reproduce --claims` runs a sweep over spectral radius "
                  f"{', '.join(f'{v:g}' for v in RADII)} x resampling factor {', '.join(map(str, FACTORS))} and "
                  "the GRU / LSTM / MLP baselines for every experiment; `rcnav sweep` and `rcnav baselines` one "
                  "at a time)."]
        return "\n".join(lines) + "\n"
    lines += ["| exp. | claim | readout | paper's value | best value | error there | gap | verdict |",
              "|---:|---|---|---:|---:|---:|---:|---|"]
    for eid, found in claims.items():
        for v in verdicts(found["sweep"]):
            lines.append(f"| {eid} | {v['claim']} | {v['readout']} | {100 * v['paper_value_error']:.1f} % | "
                         f"{v['best_value']:g} | {100 * v['best_error']:.1f} % | {100 * v['gap']:.1f} points | "
                         f"{'confirmed' if v['confirmed'] else '**not confirmed**'} |")
    lines += ["", "Trained networks on the same folds and inputs (no claim in the paper; it cites LSTM "
              "localisation): test error, mean ± sd over initialisations (reservoirs for the ESN).", "",
              "| exp. | ESN selected | ESN paper's readout | GRU | LSTM | MLP (memoryless) | ESN memoryless |",
              "|---:|---:|---:|---:|---:|---:|---:|"]
    for eid, found in claims.items():
        by = {r["model"]: r for r in found["baselines"]}
        cell = lambda m: (f"{100 * by[m]['test_error']:.1f} ± {100 * by[m]['test_sd']:.1f} %"  # noqa: E731
                          if m in by else "")
        lines.append(f"| {eid} | " + " | ".join(cell(m) for m in ("esn_selected", "esn_paper", "gru", "lstm", "mlp",
                                                                  "esn_memoryless")) + " |")
    lines += ["", "Sweep tables and heat maps: `claims/expN/sweep/`; baseline tables with training and inference "
              "times: `claims/expN/baselines/baselines.md`."]
    return "\n".join(lines) + "\n"
