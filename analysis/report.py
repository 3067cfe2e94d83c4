"""Table 1, the ablation table and ``report.md`` of a reproduction."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from rcnav.sim.exploration import tour_agreement

from .error_anatomy import NEIGHBOUR_SPACINGS
from .experiments import PAPER_TARGETS
from .train import csv_text

DEVIATIONS = [
    "Simulator: MuJoCo (a sphere robot on a planar base, 17 MuJoCo rays, touch sites) instead of the "
    "authors' own simulator [3]; world sizes, cell size (0.2 m), robot radius 0.1 m, speed 0.2 m/s, "
    "control period 0.02 s, sensor range 1.5 m and noise (sigma 0.02 on normalised distances) are our "
    "choices: the paper does not give them.",
    "Controller: a reactive wall follower, not the paper's learned controller (sec. 3): it follows one "
    "side's wall, an obstacle its side rays see counting as part of that wall (read as an opening, a box "
    "on the followed side turned the robot round it and back into the pocket it came from: on exp. 5's "
    "trajectory seeds 0-4 loitering 1.8-8.8 % before, 0.6-2.3 % after; test error, quick scale, "
    "19.4 -> 17.7 % selected, 22.2 -> 20.4 % paper's readout; bench/results/exp5-5traj-quick-cpu2.md). "
    "In worlds whose walls form islands (loops; none of the paper's five) it also switches "
    "side when a leaky integral of its own steering shows it circling an island (-300 degrees, time "
    "constant 2,000 steps) and at random (once per 20,000 steps on average, drawing a lane of 0 to 0.2 m "
    "extra wall distance), so it tours mazes with loops and open rooms too (bench/explore_suite.py). In "
    "the loop-free worlds one side's tour visits every room, and random switches cost localisation: "
    "with them on in every world, exp. 3 read 30.9 % and exp. 4 31.5 % (trajectory 0, "
    "bench/results/reproduce-paper-1traj-cpu2-random-switches.md).",
    "exp. 5 world (`maze64_moving`), revised in issue 17 by geometric rules before any reservoir was "
    "trained on it: 11 patrols at 0.04 m/s as before, now 0.14 m boxes (were 0.2 m) flush with one side "
    "wall, so 0.46 m stay free beside each (the robot's diameter plus twice its 0.12 m safe distance is "
    "0.44 m; the 0.2 m boxes on the corridor's centre line left two 0.2 m gaps, which no box could be "
    "passed through), on straight runs cut back so that no patrol ends in a dead-end room (5 of 11 "
    "did). Before: the robot was shut in behind box 9 for 18.5 % of exp. 5's samples, 10 locations never "
    "visited, test error 89.1 % (paper's readout) / 16.1 % (selected) with a memoryless baseline at "
    "19.9 %. Revised once more (issue 17, before/after below) by one more geometric rule, that no box "
    "position closes a passage: 7 of the 11 patrols ended with the box in the mouth of a side passage on "
    "its wall (box 9, at room 45, shut the passage to room 44 while it waited for the robot, which "
    "turned back and toured the dead ends 38/46 again, 4-5 times in a row); now each patrol runs along "
    "a wall with no opening beside it (the 11 longest such runs, 2-6 rooms, ending in no dead end). "
    "Before that revision (5 trajectories, 30 reservoirs, bench/results/reproduce-5traj-h100.md): "
    "test error 33.4 % (paper's readout) / 25.5 % (selected), memoryless 63.8 %, loitering 10.8 %, "
    "44 of 64 locations in the fewest-visited third; after: the Table 1 and Exploration sections above.",
    "Worlds: the paper's figures are redrawn as text layouts (frozen specs, `rcnav worlds`); the "
    "64- and 29-point label sets are placed by us; a location label is the geodesically nearest point.",
    "Events: four directed lines in the corridor world; an event label lasts a fixed number of control "
    "steps after the crossing (the paper does not say how long).",
    "Resampling: block means of the readings and majority labels over 100 steps (the paper: "
    "'resampled by a factor of 100', no method given).",
    "Time alignment: the state that has seen u(t) classifies sample t (the paper's eq. 1 with the "
    "index shifted by one).",
    "Cross-validation: contiguous folds; states harvested once over the whole sequence (the paper "
    "does not say whether it restarts the reservoir per fold). A seed's error pools its folds.",
    "Fisher relabelling: class counts of each fold's training samples; a line with no positive "
    "samples keeps -1.",
    "Readout: least squares in float64 with a jitter of 1e-13 of the mean diagonal (1e-8 when that "
    "factorisation fails); the paper gives no regularisation. Both readouts are reported: the paper's "
    "exact method, and rcnav's (+-1 targets; ridge from {0, 1e-6 .. 1}, the input scaling from "
    "{1, 0.5, 0.25, 0.125} (the paper's 1 and three halvings; one harvest each) and, for events, the "
    "decision -- no event below a threshold in {-0.8 .. 0.4}, or 'no event' as a class -- chosen by nested "
    "cross-validation on the training folds: each outer fold cut into sub-blocks, at least 5 inner "
    "folds per outer fold, 5 samples of washout after each sub-block boundary kept out of the fits).",
    "Kidnapping: repeated moves between locations 27 and 54 on fresh trajectories (the paper: once, "
    "54 to 27); the paper's readout is trained on all of exp. 3's data; recovery counts resampled steps "
    "from the kidnapping to the first correct prediction.",
    "Distance-only ablation: the 17 distance inputs; the paper removes colour and actuator inputs "
    "and reports 'the same performance' without numbers.",
]


READOUT_FINDINGS = (
    "Why the paper's event rule fails here, and what the selected readout changes. Fisher "
    "relabelling (eq. 4) maps each output's +-1 targets affinely, y -> a y + b, and least squares "
    "with an unpenalised bias is linear in the targets, so each fisher output is exactly a o + b of "
    "the +-1 output o (ridge included). 'No event when every output is negative' is therefore the "
    "+-1 readout with a per-output threshold of 2 p - 1, p being that event's share of the training "
    "samples (tests/test_nested.py checks both identities on random data). With events a few per "
    "cent of the samples the threshold sits just above the no-event target -1, so the noise of the "
    "outputs on no-event samples becomes false alarms (the false-alarm rates below). The paper does "
    "not give the event duration or the sensor noise, on which this depends; they are as specified "
    "in the world files (3 resampled samples, sigma 0.02), not tuned. How much it depends on them is "
    "measured by `python bench/paper_rule.py` (exp. 1's corridor with one field changed, both readouts; "
    "bench/results/paper-rule-cpu2.md): the paper's rule moves with the event duration and the noise "
    "by tens of points, the selected readout stays within about a point. The selected readout chooses "
    "a threshold (or 'no event' as a class), a ridge and the input scaling on the training folds alone.")


def _pct(x) -> str:
    return "" if x is None or not np.isfinite(x) else f"{100 * x:.1f} %"


def _mean_sd(a: np.ndarray) -> str:
    return f"{100 * np.nanmean(a):.1f} ± {100 * np.nanstd(a):.1f} %"


def _stats(a: np.ndarray) -> tuple[float, float, float]:
    """(mean, sd over reservoirs averaged over trajectories, sd over trajectories of the means)."""
    return (float(np.nanmean(a)), float(np.nanmean(np.nanstd(a, axis=1))), float(np.nanstd(np.nanmean(a, axis=1))))


def table1_rows(results) -> list[dict]:
    """One row per experiment: both readouts (``paper_*``: the paper's exact method;
    ``selected_*``: rcnav's nested selection), their memoryless baselines and the paper's figures."""
    rows = []
    for r in results:
        e = r.experiment
        row = {"experiment": e.id, "world": e.world, "task": e.task, "folds": e.folds, "samples": r.samples,
               "paper_figure_train_error": e.paper_train, "paper_figure_test_error": e.paper_test}
        for readout, errors in r.errors.items():
            for split, a in errors.items():
                mean, sd, sd_traj = _stats(a)
                row[f"{readout}_{split}_error_mean"] = mean
                row[f"{readout}_{split}_error_sd"] = sd
                if split == "test":
                    row[f"{readout}_test_error_sd_over_trajectories"] = sd_traj
        for readout, figs in r.detection.items():
            row.update({f"{readout}_{k}": v for k, v in figs.items()})
        row.update(no_event_error=r.no_event, mean_distance_m=r.distance_m, selection=r.selection)
        for readout, figs in r.anatomy.items():
            row.update({f"{readout}_{k}": v for k, v in figs.items()})
        rows.append(row)
    return rows


def table1_markdown(rows: list[dict], trajectories: int, seeds: int) -> str:
    def cell(r, key):
        return f"{100 * r[key + '_mean']:.1f} ± {100 * r[key + '_sd']:.1f} %"

    over = (f", mean over {trajectories} trajectories (sd over trajectories in the last columns)"
            if trajectories > 1 else ", one trajectory")
    lines = [f"Table 1 (reproduced): mean ± sd over {seeds} reservoirs{over}. *paper's readout*: the paper's "
             "exact method (fisher targets, no regularisation, 'no event' when every output is negative); "
             "*selected*: rcnav's readout (+-1 targets; ridge, input scaling and event decision chosen by "
             "nested cross-validation on the training folds). The memoryless baseline (spectral radius 0) goes "
             "through each readout.", "",
             "| exp. | world | task | samples | paper's figure: test (train) | paper's readout: test | train | "
             "memoryless | selected: test | train | memoryless | 'no event' error | mean distance [m] | "
             "test sd over trajectories (paper's / selected) |",
             "|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        sd_traj = (f"{_pct(r['paper_test_error_sd_over_trajectories'])} / "
                   f"{_pct(r['selected_test_error_sd_over_trajectories'])}" if trajectories > 1 else "")
        lines.append(
            f"| {r['experiment']} | {r['world']} | {r['task']} | {r['samples']:,} | "
            f"{_pct(r['paper_figure_test_error'])} ({_pct(r['paper_figure_train_error'])}) | "
            f"{cell(r, 'paper_test_error')} | {cell(r, 'paper_train_error')} | "
            f"{cell(r, 'paper_baseline_test_error')} | "
            f"{cell(r, 'selected_test_error')} | {cell(r, 'selected_train_error')} | "
            f"{cell(r, 'selected_baseline_test_error')} | {_pct(r['no_event_error'])} | "
            f"{'' if r['mean_distance_m'] is None else format(r['mean_distance_m'], '.3f')} | {sd_traj} |")
    return "\n".join(lines) + "\n"


def detection_markdown(rows: list[dict]) -> str:
    """Per-sample hit and false-alarm rates and the event-level figures of both readouts."""
    lines = ["Event detection (test, mean over reservoirs and trajectories): hit rate = event samples "
             "predicted as their event; false alarms = no-event samples predicted as an event; an event "
             "is detected when its class is predicted within one sample of its labelled run; false alarms "
             "per traverse count predicted runs that touch no labelled run of their class, per corridor "
             "traverse.", "",
             "| exp. | readout | hit rate | false-alarm rate | events detected | false alarms per traverse |",
             "|---:|---|---:|---:|---:|---:|"]
    for r in rows:
        for readout, label in (("paper", "paper's"), ("selected", "selected")):
            if f"{readout}_hit_rate" not in r:
                continue
            lines.append(f"| {r['experiment']} | {label} | {_pct(r[f'{readout}_hit_rate'])} | "
                         f"{_pct(r[f'{readout}_false_alarm_rate'])} | {_pct(r[f'{readout}_detected_fraction'])} | "
                         f"{r[f'{readout}_false_alarms_per_traverse']:.2f} |")
    return "\n".join(lines) + "\n"


def selection_markdown(rows: list[dict]) -> str:
    lines = ["What the nested selection chose (share of the (reservoir, outer fold) choices at the paper's "
             "spectral radius, over all trajectories):", "", "| exp. | ridges | input scalings | decisions |",
             "|---:|---|---|---|"]

    def shares(r, prefix):
        picked = [(k[len(prefix):].strip(), v) for k, v in r["selection"].items() if k.startswith(prefix)]
        return ", ".join(f"{k}: {v:.0%}" for k, v in sorted(picked, key=lambda kv: -float(kv[0])))

    for r in rows:
        decisions = ", ".join(f"{k}: {v:.0%}" for k, v in r["selection"].items()
                              if not k.startswith(("ridge", "input scaling")))
        lines.append(f"| {r['experiment']} | {shares(r, 'ridge')} | {shares(r, 'input scaling')} | {decisions} |")
    return "\n".join(lines) + "\n"


def exploration_markdown(results) -> str:
    """The explorer's figures per experiment (sim.exploration), mean over trajectories."""
    lines = ["Exploration (per dataset, mean over trajectories; written with each store, `rcnav explore`): "
             "locations visited in the whole run and the fewest in any third; loitering = samples in a "
             "window of 20 whose positions all stay within 1 m of the window's mean; touches = samples "
             "with a touch; effective locations = exp(occupancy entropy); tour agreement = Kendall tau of the "
             "first-visit orders of the trajectories, mean over pairs (1: the same tour).", "",
             "| exp. | world | locations | visited | fewest in a third | loitering | touches | effective locations "
             "| tour agreement |",
             "|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in results:
        ex = r.exploration
        if not ex:
            continue
        mean = lambda k: float(np.mean([f[k] for f in ex]))   # noqa: E731
        tau = tour_agreement([f["first_visits"] for f in ex if "first_visits" in f])
        agreement = "" if tau is None else f"{tau:.2f}"
        lines.append(f"| {r.experiment.id} | {r.experiment.world} | {ex[0]['n_locations']} | {mean('visited'):.1f} | "
                     f"{min(min(f['visited_per_third']) for f in ex)} | {100 * mean('loitering'):.1f} % | "
                     f"{100 * mean('touches'):.1f} % | {mean('effective_locations'):.1f} | {agreement} |")
    return "\n".join(lines) + "\n"


def ablation_markdown(rows: list[dict]) -> str:
    lines = ["Distance-only ablation (test error, mean ± sd over reservoirs, trajectory 0):", "",
             "| exp. | all 35 inputs | 17 distances | difference |", "|---:|---:|---:|---:|"]
    for r in rows:
        (a, sa), (b, sb) = r["all 35 inputs"], r["17 distances"]
        lines.append(f"| {r['experiment']} | {100 * a:.1f} ± {100 * sa:.1f} % | {100 * b:.1f} ± {100 * sb:.1f} % "
                     f"| {100 * (b - a):+.1f} points |")
    return "\n".join(lines) + "\n"


def anatomy_markdown(rows: list[dict]) -> str:
    """Where the test errors lie (analysis.error_anatomy), and for each target the selected
    readout misses, by how much and what of it is timing."""
    lines = ["Where the test errors lie (cross-validated predictions, every sample scored by the fold that "
             "held it out; mean over reservoirs and trajectories): a *slip* is a wrong sample whose labels are "
             "shifted by one sample (it is given a neighbouring sample's true class, and its own class is given "
             "to a neighbouring sample): a label change (an event's start or end, the move to the next location "
             "point) one sample early or late; an event missed as a whole is no slip. Which resampled sample "
             "carries a change depends on where in its block of control steps the crossing fell (at the "
             "worlds' 0.2 m/s a block is about 0.4 m of travel), which the readings show only through their "
             "block means and the noise. *Neighbouring point*: a wrong location within "
             f"{NEIGHBOUR_SPACINGS:g} x the points' median spacing of the true one.", "",
             "| exp. | readout | test error | slips (share of errors) | error without slips | "
             "neighbouring point (share of errors) |", "|---:|---|---:|---:|---:|---:|"]
    for r in rows:
        for readout, label in (("paper", "paper's"), ("selected", "selected")):
            if f"{readout}_slip_share" not in r:
                continue
            near = r.get(f"{readout}_neighbour_share")
            lines.append(f"| {r['experiment']} | {label} | {_pct(r[f'{readout}_out_of_fold_error'])} | "
                         f"{_pct(r[f'{readout}_slip_share'])} | {_pct(r[f'{readout}_error_without_slips'])} | "
                         f"{'' if near is None else _pct(near)} |")
    missed = [r for r in rows if "selected_slip_share" in r
              and r["selected_test_error_mean"] > r["paper_figure_test_error"]]
    if missed:
        lines += ["", "Targets the selected readout misses:", ""]
    for r in missed:
        gap = r["selected_test_error_mean"] - r["paper_figure_test_error"]
        left = r["selected_error_without_slips"]
        timing = ("what is left is below the paper's figure, so the excess over it is no larger than the slips "
                  "(the paper's figure has slips of its own, which it does not report)"
                  if left <= r["paper_figure_test_error"] else "what is left still exceeds the paper's figure")
        lines.append(f"- exp. {r['experiment']}: {_pct(r['selected_test_error_mean'])} against the paper's "
                     f"{_pct(r['paper_figure_test_error'])}, {100 * gap:.1f} points over; "
                     f"{_pct(r['selected_slip_share'])} of its wrong samples are slips and the error without "
                     f"them is {_pct(left)}: {timing}."
                     + (" Its slips by event (summed over reservoirs and trajectories): "
                        + ", ".join(f"E{k + 1} {n}" for k, n in enumerate(r["selected_slips_by_event"])) + "."
                        if r.get("selected_slips_by_event") else "")
                     + (" The paper gives neither the event duration nor the sensor noise: in the same corridor "
                        "without noise the selected readout reads 1.1 % (trajectory seed 0, 30 reservoirs: "
                        "bench/results/paper-rule-cpu2.md)."
                        if r["experiment"] == 1 else ""))
    return "\n".join(lines) + "\n"


def targets(rows, ablation, kidnap) -> list[tuple[str, bool, str]]:
    out = []
    for r in rows:
        paper = r["paper_figure_test_error"]
        for readout, label in (("selected", "selected readout"), ("paper", "paper's readout")):
            mean = r[f"{readout}_test_error_mean"]
            out.append((f"exp. {r['experiment']} test error ({label}) <= paper ({_pct(paper)})", mean <= paper,
                        _pct(mean)))
        factor = r["selected_baseline_test_error_mean"] / max(r["selected_test_error_mean"], 1e-12)
        out.append((f"exp. {r['experiment']} memoryless error >= {PAPER_TARGETS['baseline_factor']:g}x reservoir's "
                    "(selected readout)", factor >= PAPER_TARGETS["baseline_factor"], f"{factor:.1f}x"))
    med = kidnap["median"]
    out.append((f"median kidnapping recovery <= {PAPER_TARGETS['kidnap_median_steps']} resampled steps",
                med is not None and med <= PAPER_TARGETS["kidnap_median_steps"], f"{med}"))
    for r in ablation:
        diff = r["17 distances"][0] - r["all 35 inputs"][0]
        out.append((f"exp. {r['experiment']} distance-only within 2 points of all inputs",
                    abs(diff) <= PAPER_TARGETS["ablation_points"], f"{100 * diff:+.1f} points"))
    return out


def timings_markdown(timings) -> str:
    """The wall time of each stage (generation per dataset in its own process, then the wall
    time of all of them together; training and test per experiment; figures; videos)."""
    if not timings:
        return "Not measured.\n"
    import platform

    lines = [f"On {os.cpu_count()} CPU cores ({platform.machine()}); datasets complete from an earlier run are "
             "reused and not listed.", "", "| stage | seconds |", "|---|---:|"]
    lines += [f"| {stage} | {seconds:.1f} |" for stage, seconds in timings]
    return "\n".join(lines) + "\n"


def write_all(out: Path, results, ablation, kidnap, scale, trajectories, seeds, figures,
              videos: dict | None = None, ablation_warnings: list[str] = (), timings=(), claims=None) -> dict:
    from rcnav.sim.generate import versions

    from .claims import claims_markdown, verdicts

    rows = table1_rows(results)
    (out / "table1.md").write_text(table1_markdown(rows, trajectories, seeds))
    (out / "table1.csv").write_text(csv_text(rows))
    (out / "ablation.md").write_text(ablation_markdown(ablation))
    checks = targets(rows, ablation, kidnap)
    rec = kidnap["recovery"]
    lines = ["# rcnav reproduction of Antonelo et al., event detection and localization with reservoirs", "",
             f"Scale: steps x {scale.steps_factor:g} of the paper's, {seeds} reservoirs of {scale.neurons} "
             "neurons per experiment, "
             f"{trajectories} trajectory seed(s) per experiment.", "",
             "## Table 1", "", table1_markdown(rows, trajectories, seeds),
             "## Readouts", "", READOUT_FINDINGS, "", detection_markdown(rows), selection_markdown(rows),
             "## Exploration", "", exploration_markdown(results),
             "## Targets", "", "| target | met | measured |", "|---|---|---|"]
    lines += [f"| {name} | {'yes' if ok else '**no**'} | {value} |" for name, ok, value in checks]
    lines += ["", "### Where the errors lie", "", anatomy_markdown(rows)]
    lines += ["## Figures", "",
              "- Figure 3 (events, exp. 1-2: true against predicted event over the first samples of test "
              "fold 0, and event 1's output against its target): " + f"![]({Path(figures['figure3']).name})",
              "- Figure 4 (localisation, exp. 3-5: a line from each wrong test sample's true position to its "
              "predicted point on test fold 0, and the test error per true location over all folds): "
              + f"![]({Path(figures['figure4']).name})",
              "- Figure 5 (kidnapping): " + f"![]({Path(figures['figure5']).name})", ""]
    if videos:
        lines += ["## Videos", "",
                  "Top view of trajectory 0 with reservoir seed 0's cross-validated predictions "
                  "(predicted location green when right, red when wrong; event outputs as bars):", ""]
        lines += [f"- {'kidnapping' if name == 'kidnap' else 'exp. ' + name.removeprefix('exp')}: "
                  f"[{Path(path).relative_to(out)}]({Path(path).relative_to(out)})" for name, path in videos.items()]
        lines += [""]
    lines += ["## Kidnapping", "",
              f"{kidnap['kidnaps']} kidnappings between locations {kidnap['locations'][0]} and "
              f"{kidnap['locations'][1]} x {kidnap['seeds']} reservoirs: median "
              f"{kidnap['median']} resampled steps to the first correct prediction"
              + (f" (quartiles {np.percentile(rec, 25):g} and {np.percentile(rec, 75):g})" if len(rec) else "")
              + f"; {kidnap['never']} never recovered before the next kidnapping.", "",
              "## Distance-only ablation", "", ablation_markdown(ablation),
              "## The paper's claims, tested", "", claims_markdown(claims, ablation),
              "## Time per stage", "", timings_markdown(timings),
              "## Warnings", ""] + ([f"- exp. {r.experiment.id}: {w}" for r in results for w in r.warnings]
                                    + [f"- distance-only ablation: {w}" for w in ablation_warnings]
                                    or ["None."]) + ["",
              "## Deviations from the paper", ""] + [f"- {d}" for d in DEVIATIONS] + [
              "", "## Configuration", "", "```", f"{dataclasses.asdict(scale)}",
              *[f"exp. {r.experiment.id}: {dataclasses.asdict(r.experiment)}" for r in results], "```", "",
              "## Versions", "", "```", *[f"{k} {v}" for k, v in versions().items()], "```", ""]
    (out / "report.md").write_text("\n".join(lines))
    (out / "timings.md").write_text(timings_markdown(timings))
    return {"table1": rows, "ablation": ablation, "targets": [list(c) for c in checks],
            "timings": [[stage, seconds] for stage, seconds in timings],
            "kidnap": {k: v for k, v in kidnap.items() if k not in ("example", "recovery")},
            "kidnap_recovery": [int(v) for v in rec],
            "claims": None if not claims else {str(k): {"verdicts": verdicts(v["sweep"]), "baselines": v["baselines"]}
                                               for k, v in claims.items()}}
