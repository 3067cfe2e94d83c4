"""Figures 3-5 of the paper from the reproduction's results (matplotlib, PNG)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402


from .world_plot import draw_world  # noqa: E402

WINDOW = 150     # resampled steps shown in the event plots: the first of the test fold's (fold 0)

# one style for every figure (fonts and sizes); applied per figure, so a user's own plots keep theirs
STYLE = {"font.size": 9, "axes.titlesize": 9, "axes.labelsize": 8, "legend.fontsize": 7, "xtick.labelsize": 7,
         "ytick.labelsize": 7, "figure.dpi": 110, "savefig.dpi": 110, "legend.framealpha": 0.85}


def save_figure(fig, path: Path) -> Path:
    """Saves ``fig`` to ``path`` (tight layout, the style's dpi) and closes it."""
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def figure3(results, path: Path) -> Path:
    with plt.rc_context(STYLE):
        return save_figure(event_figure(results), path)


def event_figure(results):
    """Figure 3 (a matplotlib figure). Per event experiment: the first ``WINDOW`` samples of the
    test fold, true against predicted event (wrong samples marked), and event 1's output against
    its target."""
    events = [r for r in results if r.experiment.task == "events"]
    fig, axes = plt.subplots(len(events), 2, figsize=(13, 3.0 * len(events)), squeeze=False)
    for row, r in zip(axes, events):
        d = r.figure_data
        t = np.arange(min(WINDOW, len(d["classes"]) // d["folds"]))
        true, pred = d["classes"][t], d["predicted"][t]
        wrong = pred != true
        ax = row[0]
        ax.step(t, true, where="mid", color="k", lw=1.2, label="actual event")
        ax.plot(t[~wrong & (pred > 0)], pred[~wrong & (pred > 0)], "o", color="tab:green", ms=3.5,
                label="predicted, right")
        ax.plot(t[wrong], pred[wrong], "x", color="tab:red", ms=6, mew=1.5, label="predicted, wrong")
        ax.set_yticks(range(d["task"].n_classes))
        ax.set_ylim(-0.5, d["task"].n_classes - 0.5)
        ax.set_xlabel("resampled time step (test fold 0, cross-validated predictions)")
        ax.set_ylabel("event (0 = none)")
        ax.set_title(f"exp. {r.experiment.id} ({r.experiment.world}): true and predicted events, "
                     f"{wrong.sum()} of {len(t)} samples wrong in this window", fontsize=9)
        ax.legend(loc="upper right", ncol=3)
        ax = row[1]
        ax.plot(t, d["outputs"][t, 0], "-", color="k", lw=1.2, label="output neuron, event 1")
        ax.plot(t, np.where(d["classes"] == 1, 1.0, -1.0)[t], "--", color="tab:orange", lw=1,
                label="desired (+-1, the selected readout's targets)")
        ax.set_xlabel("resampled time step (test fold 0)")
        ax.set_title(f"exp. {r.experiment.id}: the event-1 output against its target", fontsize=9)
        ax.legend(loc="upper right")
    return fig


def figure4(results, path: Path) -> Path:
    with plt.rc_context(STYLE):
        return save_figure(location_figure(results), path)


def location_figure(results):
    """Figure 4 (a matplotlib figure). Per localisation experiment: where the reservoir errs (a
    line from each wrong test sample's true position to the location it predicted; test fold 0)
    and how often (test error per true location over all folds' cross-validated predictions)."""
    loc = [r for r in results if r.experiment.task == "location"]
    fig, axes = plt.subplots(len(loc), 2, figsize=(12.5, 6 * len(loc)), squeeze=False)
    for (ax, cx), r in zip(axes, loc):
        d = r.figure_data
        spec = d["world"]                         # the store's own copy of its world
        points = np.asarray(spec.location_points)
        name = f"exp. {r.experiment.id} ({r.experiment.world})"
        n = len(d["classes"])
        test = slice(0, n // d["folds"])          # fold 0: a third (sixth) of the data, as in the paper
        pose, true, pred = d["pose"][test], d["classes"][test], d["predicted"][test]
        scored = true >= 0
        wrong = (pred != true) & scored
        draw_world(spec, ax=ax, labels=False, alpha=0.5)
        ax.plot(pose[:, 0], pose[:, 1], "-", color="0.6", lw=0.5, label="actual trajectory")
        ax.plot(points[:, 0], points[:, 1], "^", color="#2a8a2a", ms=3, label="location points")
        segments = np.stack([pose[wrong, :2], points[pred[wrong]]], axis=1)
        ax.add_collection(LineCollection(segments, colors="tab:red", lw=0.7, alpha=0.35,
                                         label="wrong: true position -> predicted point"))
        ax.plot(pose[wrong, 0], pose[wrong, 1], ".", color="tab:red", ms=2.5)
        ax.set_title(f"{name}: where it errs, test fold 0 ({wrong.sum()} of {scored.sum()} samples "
                     f"wrong, {100 * wrong.sum() / max(scored.sum(), 1):.1f} %)", fontsize=9)
        ax.legend(loc="lower right")
        # per true location over all folds: how often the prediction is wrong there
        all_true, all_pred = d["classes"], d["predicted"]
        keep = all_true >= 0
        counts = np.bincount(all_true[keep], minlength=len(points))
        errors = np.bincount(all_true[keep], weights=(all_pred != all_true)[keep], minlength=len(points))
        seen = counts > 0
        rate = np.divide(errors, counts, out=np.zeros(len(points)), where=seen)
        draw_world(spec, ax=cx, labels=False, alpha=0.5)
        dots = cx.scatter(points[seen, 0], points[seen, 1], c=100 * rate[seen], cmap="magma_r", vmin=0,
                          vmax=max(100 * rate.max(), 1.0), s=40 + 160 * counts[seen] / counts.max(),
                          edgecolors="k", linewidths=0.4, zorder=3)
        if (~seen).any():
            cx.plot(points[~seen, 0], points[~seen, 1], "o", mfc="none", mec="0.5", ms=6,
                    label="never the true location")
            cx.legend(loc="lower right")
        worst = np.argsort(-rate, kind="stable")[:5]
        for i in worst[rate[worst] > 0]:                                   # the five worst, named
            cx.annotate(f"{i}: {100 * rate[i]:.0f} %", points[i], textcoords="offset points", xytext=(6, 4),
                        fontsize=7)
        fig.colorbar(dots, ax=cx, shrink=0.8, label="test error at this true location [%]")
        cx.set_title(f"{name}: test error per true location, all folds (dot size: samples)", fontsize=9)
    return fig


def figure5(kidnap: dict, path: Path) -> Path:
    with plt.rc_context(STYLE):
        return _figure5(kidnap, path)


def _figure5(kidnap: dict, path: Path) -> Path:
    ex = kidnap["example"]
    spec = ex["world"]                            # the kidnapping store's own copy of its world
    points = np.asarray(spec.location_points)
    fig, (ax, hx) = plt.subplots(1, 2, figsize=(13, 6))
    draw_world(spec, ax=ax, labels=False, alpha=0.6)
    i, location = ex["kidnaps"][0]
    window = slice(max(i - 30, 0), min(i + 30, len(ex["truth"])))
    pose, pred = ex["pose"][window], ex["predicted"][window]
    after = np.arange(window.start, window.stop) >= i
    ax.plot(points[:, 0], points[:, 1], "^", color="#2a8a2a", ms=3)
    ax.plot(pose[~after, 0], pose[~after, 1], ".-", color="0.6", lw=0.6, ms=3, label="before the kidnapping")
    ax.plot(pose[after, 0], pose[after, 1], ".-", color="k", lw=0.8, ms=3, label="after")
    ax.plot(points[pred[after], 0], points[pred[after], 1], "*", color="tab:red", ms=6, label="predicted (after)")
    ax.plot(*ex["pose"][i, :2], "^", color="tab:purple", ms=12, label=f"kidnapped to {location}")
    hits = np.nonzero(ex["predicted"][i:] == ex["truth"][i:])[0]
    title = f"kidnapping (exp. 3's readout): at resampled step {i} moved to location {location}"
    if len(hits):
        title += f"; first correct after {hits[0]} steps"
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    rec = kidnap["recovery"]
    if len(rec):
        hx.hist(rec, bins=np.arange(0, rec.max() + 2) - 0.5, color="tab:blue")
        hx.axvline(np.median(rec), color="tab:red", label=f"median {np.median(rec):g}")
        hx.legend()
    hx.set_xlabel("resampled steps until the first correct prediction")
    hx.set_ylabel("kidnappings x reservoirs")
    hx.set_title(f"kidnapping: steps to recover, {kidnap['kidnaps']} kidnappings x {kidnap['seeds']} reservoirs "
                 f"({kidnap['never']} never recovered before the next)", fontsize=9)
    return save_figure(fig, path)


def write_all(out: Path, results, kidnap: dict) -> dict[str, Path]:
    return {"figure3": figure3(results, out / "figure3_events.png"),
            "figure4": figure4(results, out / "figure4_occupancy.png"),
            "figure5": figure5(kidnap, out / "figure5_kidnapping.png")}
