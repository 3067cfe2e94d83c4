"""Learning curves (``rcnav learning-curve``): test error on held-out trajectories against
the training data (trajectories of the paper's length) and the reservoir size, with the
memoryless baseline.

The trajectories of one experiment's world start at seeded random places and headings
(``start = "random"``), so that a held-out trajectory is a new tour, not a repeat of a
training one; seeds ``0 .. trajectories - 1`` train, the next ``held_out`` seeds are never
fitted or chosen on. For each training size (1, 2, 4, ... trajectories, up to all) and
reservoir size, ``analysis.train`` cross-validates on the training trajectories (folds of
whole trajectories when there are enough; the nested readout beside the paper's) and each
outer fold's models predict the held-out trajectories: the table gives their error, mean
over reservoirs and folds. The memoryless baseline (spectral radius 0: the readout sees the
current inputs only) goes through the identical selection.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from .experiments import EXPERIMENTS, Scale


@dataclasses.dataclass(frozen=True)
class CurveConfig:
    experiment: int = 3
    trajectories: int = 8          # training trajectories at the largest size
    held_out: int = 2
    neurons: tuple[int, ...] = (100, 400)
    seeds: int = 5                 # reservoirs per point (5 agree with 30 within 0.2 points: QUICK_SCALE)
    steps_factor: float = 1.0      # trajectory length, of the paper's

    def validate(self) -> "CurveConfig":
        from rcnav.analysis.train import TrainError

        if self.experiment not in {e.id for e in EXPERIMENTS}:
            raise TrainError(f"experiment = {self.experiment!r}: must be 1..{len(EXPERIMENTS)}")
        for name in ("trajectories", "held_out", "seeds"):
            if getattr(self, name) < 1:
                raise TrainError(f"{name} = {getattr(self, name)!r}: must be >= 1")
        if not self.neurons or min(self.neurons) < 1:
            raise TrainError(f"neurons = {self.neurons!r}: give one or more sizes >= 1")
        if not 0 < self.steps_factor <= 100:
            raise TrainError(f"steps_factor = {self.steps_factor!r}: must be in (0, 100]")
        return self

    @property
    def sizes(self) -> list[int]:
        """Training sizes in trajectories: 1, 2, 4, ... and all of them."""
        out = [1 << i for i in range(self.trajectories.bit_length()) if 1 << i < self.trajectories]
        return out + [self.trajectories]


def datasets(out: Path, config: CurveConfig, progress: bool = True) -> tuple[list[Path], list[Path]]:
    """(training stores, held-out stores) of the curve, generated unless complete ones of the
    same config are there (``reproduce.is_done``)."""
    from rcnav.sim.config import RolloutConfig
    from rcnav.sim.generate import generate_batch, store_name

    from .reproduce import is_done, stale

    e = EXPERIMENTS[config.experiment - 1]
    steps = Scale(steps_factor=config.steps_factor).steps(e)
    base = RolloutConfig(world=e.world, steps=steps, seed=0, full_rate=False, start="random")
    folder = out / "data" / f"{e.world}_steps{steps}_random"
    n = config.trajectories + config.held_out
    configs = [dataclasses.replace(base, seed=s) for s in range(n)]
    paths = [folder / store_name(e.world, s) for s in range(n)]
    if not all(is_done(p, c) for p, c in zip(paths, configs)):
        generate_batch(base, folder, n, progress=progress,
                       overwrite=any(stale(p, c, say=False) for p, c in zip(paths, configs)))
    return paths[:config.trajectories], paths[config.trajectories:]


def learning_curve(out: str | Path, config: CurveConfig, progress: bool = True, key: int = 0) -> list[dict]:
    """Rows of the curve: per (reservoir size, training trajectories) and for the memoryless
    baseline at the largest size, the training samples and the held-out error (mean and sd
    over reservoirs) of both readouts, and the cross-validated test error."""
    from .reproduce import SELECTED_INPUT_SCALINGS
    from .train import TRAJECTORY_WASHOUT, TrainConfig, load_trajectories, train

    config = config.validate()
    out = Path(out)
    train_paths, held_paths = datasets(out, config, progress)
    e = EXPERIMENTS[config.experiment - 1]
    held = load_trajectories(held_paths, e.task, TRAJECTORY_WASHOUT)
    points = [(n, k, 0.95) for n in config.neurons for k in config.sizes]
    points.append((max(config.neurons), config.trajectories, 0.0))          # the memoryless baseline
    rows = []
    for neurons, k, radius in points:
        data = load_trajectories(train_paths[:k], e.task, TRAJECTORY_WASHOUT)
        # the reproduction's readouts: the paper's, and the nested selection with its input scalings
        train_config = TrainConfig(task=e.task, seeds=config.seeds, folds=e.folds, key=key, neurons=neurons,
                                   spectral_radius=(radius,), select_input_scaling=SELECTED_INPUT_SCALINGS)
        result = train(data, train_config.validate(), held_out=held)
        row = {"experiment": e.id, "neurons": neurons, "trajectories": k, "spectral_radius": radius,
               "train_samples": int((data.classes >= 0).sum()), "held_out_samples": int((held.classes >= 0).sum())}
        for readout in ("selected", "paper"):
            errors = result.held_out_error(readout)
            row[f"{readout}_held_out_mean"], row[f"{readout}_held_out_sd"] = float(errors.mean()), float(errors.std())
        row["selected_cv_test_mean"] = float(np.mean(result.test_error))
        rows.append(row)
        if progress:
            print(f"  {neurons} neurons, {k} trajectories ({row['train_samples']} samples), spectral radius "
                  f"{radius:g}: held-out error {100 * row['selected_held_out_mean']:.1f} % (the paper's readout "
                  f"{100 * row['paper_held_out_mean']:.1f} %)", flush=True)
    return rows


def table(rows: list[dict]) -> str:
    """The curve as a Markdown table."""
    lines = ["| neurons | spectral radius | training trajectories | training samples | held-out error, selected "
             "| held-out error, paper's readout | cross-validated test error, selected |",
             "|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        memoryless = " (memoryless)" if r["spectral_radius"] == 0 else ""
        lines.append(f"| {r['neurons']} | {r['spectral_radius']:g}{memoryless} "
                     f"| {r['trajectories']} | {r['train_samples']:,} "
                     f"| {100 * r['selected_held_out_mean']:.1f} ± {100 * r['selected_held_out_sd']:.1f} % "
                     f"| {100 * r['paper_held_out_mean']:.1f} ± {100 * r['paper_held_out_sd']:.1f} % "
                     f"| {100 * r['selected_cv_test_mean']:.1f} % |")
    return "\n".join(lines) + "\n"


def figure(rows: list[dict], path: Path) -> Path:
    """Held-out error against training samples (log scale), a line per reservoir size and readout,
    the memoryless baseline as a point."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .figures import STYLE, save_figure

    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for neurons in sorted({r["neurons"] for r in rows}):
            line = [r for r in rows if r["neurons"] == neurons and r["spectral_radius"] > 0]
            x = [r["train_samples"] for r in line]
            drawn = ax.errorbar(x, [100 * r["selected_held_out_mean"] for r in line],
                                [100 * r["selected_held_out_sd"] for r in line], marker="o", capsize=3,
                                label=f"{neurons} neurons, selected readout")
            ax.plot(x, [100 * r["paper_held_out_mean"] for r in line], "--", marker=".",
                    color=drawn[0].get_color(), label=f"{neurons} neurons, the paper's readout")
        for r in rows:
            if r["spectral_radius"] == 0:
                ax.plot(r["train_samples"], 100 * r["selected_held_out_mean"], "kx", ms=8,
                        label=f"memoryless ({r['neurons']} neurons)")
        ax.set_xscale("log")
        ax.set_xlabel("training samples (whole trajectories)")
        ax.set_ylabel("test error on held-out trajectories [%]")
        ax.set_title(f"exp. {rows[0]['experiment']}: learning curve, held-out error against training data "
                     f"({rows[0]['held_out_samples']:,} held-out samples)")
        ax.legend()
        return save_figure(fig, path)


def write_curve(out: str | Path, rows: list[dict]) -> dict[str, Path]:
    """``learning_curve.md``, ``.csv`` and ``.png`` in ``out``."""
    import csv
    import io

    out = Path(out)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    paths = {"md": out / "learning_curve.md", "csv": out / "learning_curve.csv", "png": out / "learning_curve.png"}
    paths["md"].write_text(table(rows))
    paths["csv"].write_text(buf.getvalue())
    figure(rows, paths["png"])
    return paths
