"""Figures 3-5 of the paper from the reproduction's results (matplotlib, PNG)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


from .world_plot import draw_world  # noqa: E402

WINDOW = 300     # resampled steps shown in the event plots


def figure3(results, path: Path) -> Path:
    events = [r for r in results if r.experiment.task == "events"]
    fig, axes = plt.subplots(len(events), 2, figsize=(12, 3.2 * len(events)), squeeze=False)
    for row, r in zip(axes, events):
        d = r.figure_data
        t = np.arange(min(WINDOW, len(d["classes"])))
        true, pred = d["classes"][t], d["predicted"][t]
        ax = row[0]
        ax.plot(t, true, "-", color="0.5", lw=0.8)
        ax.plot(t, true, ".", color="k", ms=3, label="actual event")
        shown = pred > 0
        ax.plot(t[shown], pred[shown], "*", color="tab:red", ms=6, label="predicted event")
        wrong = pred != true
        ax.plot(t[wrong], pred[wrong], "o", mfc="none", mec="tab:blue", ms=10, label="misprediction")
        ax.set_yticks(range(d["task"].n_classes))
        ax.set_xlabel("resampled time step (cross-validated test predictions)")
        ax.set_ylabel("event (0 = none)")
        ax.set_title(f"exp. {r.experiment.id} ({r.experiment.world}): events", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
        ax = row[1]
        ax.plot(t, d["outputs"][t, 0], "-", color="k", lw=1.5, label="output neuron, event 1")
        ax.plot(t, np.where(d["classes"] == 1, 1.0, -1.0)[t], "--", color="tab:orange", lw=1,
                label="desired (+-1, the selected readout's targets)")
        ax.set_xlabel("resampled time step")
        ax.set_title(f"exp. {r.experiment.id}: event-1 output against its target", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure4(results, path: Path) -> Path:
    loc = [r for r in results if r.experiment.task == "location"]
    fig, axes = plt.subplots(1, len(loc), figsize=(6 * len(loc), 6), squeeze=False)
    for ax, r in zip(axes[0], loc):
        d = r.figure_data
        spec = d["world"]                         # the store's own copy of its world
        draw_world(spec, ax=ax, labels=False, alpha=0.6)
        points = np.asarray(spec.location_points)
        n = len(d["classes"])
        test = slice(0, n // d["folds"])          # fold 0: a third (sixth) of the data, as in the paper
        pose, true, pred = d["pose"][test], d["classes"][test], d["predicted"][test]
        ax.plot(points[:, 0], points[:, 1], "^", color="#2a8a2a", ms=3)
        ax.plot(pose[:, 0], pose[:, 1], ".-", color="0.3", lw=0.4, ms=2, label="actual position")
        ax.plot(points[pred, 0], points[pred, 1], "*", color="tab:red", ms=5, label="predicted location")
        wrong = (pred != true) & (true >= 0)
        ax.plot(points[pred[wrong], 0], points[pred[wrong], 1], "o", mfc="none", mec="tab:blue", ms=9,
                label="misprediction")
        ax.set_title(f"exp. {r.experiment.id} ({r.experiment.world}): test error "
                     f"{(pred != true)[true >= 0].mean() * 100:.1f} % on this fold", fontsize=9)
        ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure5(kidnap: dict, path: Path) -> Path:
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
    title = f"resampled step {i}: moved to location {location}"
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
    hx.set_title(f"{kidnap['kidnaps']} kidnappings x {kidnap['seeds']} reservoirs "
                 f"({kidnap['never']} never recovered before the next)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_all(out: Path, results, kidnap: dict) -> dict[str, Path]:
    return {"figure3": figure3(results, out / "figure3_events.png"),
            "figure4": figure4(results, out / "figure4_occupancy.png"),
            "figure5": figure5(kidnap, out / "figure5_kidnapping.png")}
