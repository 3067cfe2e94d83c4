"""Hyperparameter sweeps (``rcnav sweep``): test error over a grid of the reservoir's
hyperparameters for one of the paper's experiments, the seeds batched as in ``rcnav train``
(split over the devices; vmapped on accelerators, looped over on a CPU).

Axes: spectral radius, input scaling and leak rate (every combination is a grid point of one
``nested_cross_validate`` call, so they share one compiled program), reservoir size and
resampling factor (a *batch* each: other shapes). The data is one trajectory of the
experiment's world at the paper's length, stored with its full-rate readings, so that each
factor is resampled from them (``sim.resample``: block means, block majority of labels)
without regenerating anything. Every point is cross-validated with the nested selection
(ridge and event decision chosen on the training folds), the paper's readout beside it;
or, with ``readout = "paper"``, with the paper's readout alone (``reservoir.cross_validate``:
the same figures as the nested sweep's paper column, at a fraction of its cost, since the
nested selection's inner fits are most of it; the grid points of a batch vmapped together
on a GPU, as many as its memory holds).

Output under ``--out``: ``sweep.csv`` (one row per point, rewritten atomically after each
batch: a killed sweep continues with the batches it has not finished, and a sweep of more
values adds their rows), ``sweep.json`` (what the rows depend on; a sweep of another
experiment, seed count, key or data refuses the folder, as does a ``sweep.csv`` without it),
``sweep.md`` (the table) and one ``sweep_<a>_<b>.png`` heat map per pair of axes with
several values (each cell: the least mean test error over the other axes; the paper's point
marked where the grid holds it). ``--overwrite`` removes all of these first.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import time
from pathlib import Path
from typing import Callable

import numpy as np

from rcnav.errors import RcnavError

from .experiments import EXPERIMENTS
from .train import READOUTS

AXES = ("spectral_radius", "input_scaling", "leak_rate", "neurons", "resample")
PAPER_POINT = {"spectral_radius": 0.95, "input_scaling": 1.0, "leak_rate": 1.0, "neurons": 400, "resample": 100}
COLUMNS = AXES + ("selected_test", "selected_test_sd", "paper_test", "paper_test_sd", "selected_train", "seconds")


class SweepError(RcnavError, ValueError):
    """A sweep that cannot run as asked (the message names the field and the value)."""


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    experiment: int = 3
    spectral_radius: tuple[float, ...] = (0.0, 0.5, 0.95, 1.2, 1.5)
    input_scaling: tuple[float, ...] = (0.5, 1.0, 2.0)
    leak_rate: tuple[float, ...] = (0.5, 1.0)
    neurons: tuple[int, ...] = (100, 400)
    resample: tuple[int, ...] = (100,)
    seeds: int = 5
    key: int = 0                  # reservoirs from jax.random.PRNGKey(key), as rcnav train
    data: str | None = None       # a store with full-rate readings (None: the experiment's trajectory 0)
    readout: str = "nested"       # "nested": the selection with the paper's readout beside it; "paper": alone

    def validate(self) -> "SweepConfig":
        from rcnav.reservoir.config import Hyperparameters, ReservoirConfigError, validate_hyperparameters

        if self.experiment not in {e.id for e in EXPERIMENTS}:
            raise SweepError(f"experiment = {self.experiment!r}: must be 1..{len(EXPERIMENTS)}")
        if self.seeds < 1:
            raise SweepError(f"seeds = {self.seeds!r}: must be >= 1")
        if self.readout not in READOUTS:
            raise SweepError(f"readout = {self.readout!r}: must be one of {', '.join(READOUTS)}")
        for name in AXES:
            values = getattr(self, name)
            if not values or len(set(values)) != len(values):
                raise SweepError(f"{name} = {values!r}: give one or more distinct values")
        for name in ("spectral_radius", "input_scaling", "leak_rate"):
            for v in getattr(self, name):
                try:
                    validate_hyperparameters(Hyperparameters(**{name: v}))
                except ReservoirConfigError as exc:
                    raise SweepError(str(exc)) from None
        from rcnav.reservoir.config import MAX_NEURONS
        from rcnav.reservoir.nested import Readout, make_layout

        steps = self.steps
        for name, top in (("neurons", MAX_NEURONS), ("resample", steps)):
            for v in getattr(self, name):
                if int(v) != v or not 1 <= v <= top:
                    raise SweepError(f"{name} = {v!r}: must be an integer in [1, {top}]")
        whose = "the experiment's" if self.data is None else "the store's"
        folds = EXPERIMENTS[self.experiment - 1].folds
        for f in self.resample:
            if steps % f:
                raise SweepError(f"resample = {f}: must divide {whose} {steps} control steps")
            try:        # the nested selection's sub-blocks must outlast its washout
                make_layout(steps // f, folds, Readout().inner_folds, Readout().washout)
            except ReservoirConfigError as exc:
                raise SweepError(f"resample = {f}: {steps // f} samples are too few for {folds} folds ({exc})") \
                    from None
        return self

    @property
    def steps(self) -> int:
        """Control steps of the data: the experiment's at the paper's length, or the store's."""
        if self.data is None:
            return EXPERIMENTS[self.experiment - 1].steps
        from rcnav.sim.dataset import open_dataset
        from rcnav.sim.store import StoreError

        try:
            full = open_dataset(self.data, "full")
        except (StoreError, KeyError) as exc:
            raise SweepError(f"data = {self.data!r}: {exc}") from None
        if not full.arrays:
            raise SweepError(f"data = {self.data!r}: holds no full-rate readings (generate it with "
                             "full_rate = true), so it cannot be resampled by other factors")
        return len(full)

    def batches(self) -> list[tuple[int, int]]:
        """(neurons, resampling factor) of each batch, in the order they run."""
        return [(int(n), int(f)) for n in self.neurons for f in self.resample]

    def points(self) -> list[tuple[float, float, float]]:
        """(spectral radius, input scaling, leak rate) of each grid point of a batch."""
        return list(itertools.product(self.spectral_radius, self.input_scaling, self.leak_rate))

    def identity(self) -> dict:
        """What every row depends on besides its own axes."""
        return {"experiment": self.experiment, "seeds": self.seeds, "key": self.key, "steps": self.steps,
                "data": None if self.data is None else str(Path(self.data).resolve()), "readout": self.readout}

    @property
    def column(self) -> str:
        """The test-error column the table and heat maps rank by: the readout swept."""
        return "paper_test" if self.readout == "paper" else "selected_test"


def dataset(out: Path, config: SweepConfig, progress: bool = True) -> Path:
    """The experiment's trajectory 0 with its full-rate readings (generated unless a complete
    store of the same config is there)."""
    from rcnav.sim.config import RolloutConfig
    from rcnav.sim.generate import generate, store_name

    from .reproduce import is_done, stale

    if config.data is not None:
        return Path(config.data)
    e = EXPERIMENTS[config.experiment - 1]
    rollout = RolloutConfig(world=e.world, steps=config.steps, seed=0, full_rate=True)
    path = out / "data" / f"steps{config.steps}_full" / store_name(e.world, 0)
    if not is_done(path, rollout):
        generate(rollout, path, overwrite=stale(path, rollout, say=progress), progress=progress)
    return path


def resampled(store: Path, factor: int, task: str):
    """(inputs (T, n), labels (T,), n_classes, reject) of ``task`` at ``factor`` from the
    store's full-rate records (``sim.resample.resample_records``, the rule of generation)."""
    from rcnav.sim.dataset import open_dataset
    from rcnav.sim.resample import resample_records

    from .train import TASKS

    full = open_dataset(store, "full")
    steps = len(full) // factor * factor
    n_loc = int(full.attrs.get("n_locations", int(np.max(full["location"], initial=-1)) + 1))
    n_ev = int(full.attrs.get("n_events", int(np.max(full["event"], initial=0))))
    records = resample_records(np, {k: np.asarray(v[:steps]) for k, v in full.arrays.items()}, factor, n_loc, n_ev)
    labels = np.asarray(records[TASKS[task]], np.int64)
    if task == "events":
        return records["inputs"].astype(np.float32), labels, n_ev + 1, True
    return records["inputs"].astype(np.float32), labels, n_loc, False


def _key(row: dict) -> tuple:
    return tuple(float(row[a]) for a in AXES)


def read_rows(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def write_rows(path: Path, rows: list[dict]) -> None:
    """All rows in axis order, atomically (``resumable.write_rows``)."""
    from .resumable import write_rows as write
    write(path, sorted(rows, key=_key), COLUMNS)


def run_batch(store: Path, config: SweepConfig, neurons: int, factor: int) -> list[dict]:
    """One (size, factor) batch: every grid point x ``config.seeds`` reservoirs, nested selection
    with the paper's readout beside it (or the paper's alone: the selected columns NaN)."""
    import jax

    from rcnav import reservoir as R
    from rcnav.reservoir.chunks import CHUNK
    from rcnav.reservoir.nested import Readout, nested_cross_validate

    e = EXPERIMENTS[config.experiment - 1]
    inputs, classes, n_classes, reject = resampled(store, factor, e.task)
    points = config.points()
    grid = R.Hyperparameters(*(np.asarray(v, np.float32) for v in zip(*points)))._replace(
        bias_input=np.zeros(len(points), np.float32), ridge=np.zeros(len(points), np.float32))
    reservoirs = R.make_reservoirs(jax.random.PRNGKey(config.key), config.seeds, inputs.shape[1],
                                   R.Architecture(n_neurons=neurons))
    task = R.Task(n_classes, reject)
    begin = time.perf_counter()
    if config.readout == "paper":
        paper_confusion, _ = R.cross_validate(reservoirs, grid, inputs, classes, task, e.folds, chunk=CHUNK)
        selected = np.full(paper_confusion.shape[:2] + (2,), np.nan)
    else:
        result = nested_cross_validate(reservoirs, grid, inputs, classes, task, e.folds, Readout())
        paper_confusion = result.paper_confusion
        selected = R.rates(result.confusion.sum(axis=2), reject)["error"]      # (H, S, train/test)
    seconds = (time.perf_counter() - begin) / len(points)
    paper = R.rates(paper_confusion.sum(axis=2), reject)["error"]
    return [{"spectral_radius": float(sr), "input_scaling": float(s), "leak_rate": float(a), "neurons": neurons,
             "resample": factor, "selected_test": float(selected[h, :, 1].mean()),
             "selected_test_sd": float(selected[h, :, 1].std()), "paper_test": float(paper[h, :, 1].mean()),
             "paper_test_sd": float(paper[h, :, 1].std()), "selected_train": float(selected[h, :, 0].mean()),
             "seconds": seconds} for h, (sr, s, a) in enumerate(points)]


def sweep(out: str | Path, config: SweepConfig, progress: bool = True, overwrite: bool = False,
          on_batch: Callable[[int], None] | None = None) -> list[dict]:
    """Runs (or continues) the sweep into ``out``; returns every row of ``sweep.csv``.

    ``on_batch`` is called with each finished batch's index (after its rows are written)."""
    from tqdm import tqdm

    from .resumable import claim_folder

    config = config.validate()
    out = Path(out)
    claim_folder(out, "sweep", config.identity(), [out / "sweep.csv", out / "sweep.md", *out.glob("sweep_*.png")],
                 overwrite, SweepError, "a sweep")
    store = dataset(out, config, progress)
    rows = read_rows(out / "sweep.csv")
    have = {_key(r) for r in rows}
    batches = config.batches()
    with tqdm(total=len(batches) * len(config.points()), unit="point", disable=not progress,
              desc=f"exp{config.experiment} sweep, {config.seeds} seeds") as bar:
        for index, (neurons, factor) in enumerate(batches):
            wanted = [(sr, s, a, neurons, factor) for sr, s, a in config.points()]
            if all(tuple(map(float, w)) in have for w in wanted):
                bar.update(len(wanted))
                continue
            new = [r for r in run_batch(store, config, neurons, factor) if _key(r) not in have]
            rows += new
            have |= {_key(r) for r in new}
            write_rows(out / "sweep.csv", rows)
            bar.update(len(wanted))
            if on_batch:
                on_batch(index)
    wanted = {tuple(map(float, (sr, s, a, n, f))) for sr, s, a in config.points() for n, f in batches}
    mine = [r for r in read_rows(out / "sweep.csv") if _key(r) in wanted]
    (out / "sweep.md").write_text(table(mine, config))
    heat_maps(mine, out, config.column)
    return mine


def table(rows: list[dict], config: SweepConfig) -> str:
    e = EXPERIMENTS[config.experiment - 1]
    best = min(rows, key=lambda r: r[config.column])
    name = "paper's readout" if config.readout == "paper" else "selected readout"
    lines = [f"# Sweep of exp. {e.id} ({e.world}, {e.task}), {config.seeds} reservoirs per point", "",
             f"Least mean test error ({name}): {100 * best[config.column]:.1f} % at "
             + ", ".join(f"{a} {best[a]:g}" for a in AXES) + f"; the paper's figure {100 * e.paper_test:.1f} %.", "",
             "| " + " | ".join(a.replace("_", " ") for a in AXES)
             + " | test error, selected | test error, paper's readout | train error, selected "
             "| s per point (compilation included) |",
             "|" + "---:|" * (len(AXES) + 4)]

    def error(mean, sd=None):       # the paper's readout swept alone has no selected figures
        if np.isnan(mean):
            return "—"
        return f"{100 * mean:.1f} %" if sd is None else f"{100 * mean:.1f} ± {100 * sd:.1f} %"

    for r in sorted(rows, key=_key):
        lines.append("| " + " | ".join(f"{r[a]:g}" for a in AXES)
                     + f" | {error(r['selected_test'], r['selected_test_sd'])}"
                     f" | {error(r['paper_test'], r['paper_test_sd'])}"
                     f" | {error(r['selected_train'])} | {r['seconds']:.2f} |")
    return "\n".join(lines) + "\n"


def heat_maps(rows: list[dict], out: Path, column: str = "selected_test") -> list[Path]:
    """One figure per pair of axes with several values: the least mean test error (``column``:
    the selected readout's or the paper's) over the other axes in each cell, the paper's point
    circled."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    varied = [a for a in AXES if len({r[a] for r in rows}) > 1]
    paths = []
    for a, b in itertools.combinations(varied, 2):
        xs, ys = sorted({r[a] for r in rows}), sorted({r[b] for r in rows})
        grid = np.full((len(ys), len(xs)), np.nan)
        for r in rows:
            i, j = ys.index(r[b]), xs.index(r[a])
            grid[i, j] = np.nanmin([grid[i, j], 100 * r[column]])
        fig, ax = plt.subplots(figsize=(max(4.0, 1.6 + 0.9 * len(xs)), max(3.0, 1.4 + 0.6 * len(ys))))
        im = ax.imshow(grid, origin="lower", cmap="viridis_r", aspect="auto")
        for i in range(len(ys)):
            for j in range(len(xs)):
                ax.text(j, i, f"{grid[i, j]:.1f}", ha="center", va="center", fontsize=8,
                        color="white" if grid[i, j] > np.nanmean(grid) else "black")
        marked = PAPER_POINT[a] in xs and PAPER_POINT[b] in ys
        if marked:
            ax.scatter([xs.index(PAPER_POINT[a])], [ys.index(PAPER_POINT[b])], s=600, facecolors="none",
                       edgecolors="red", linewidths=2)
        ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs])
        ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys])
        ax.set_xlabel(a.replace("_", " "))
        ax.set_ylabel(b.replace("_", " "))
        name = "paper's readout" if column == "paper_test" else "selected readout"
        circled = ", the paper's values circled" if marked else ""
        ax.set_title(f"test error %, {name}\n(each cell: the best over the other axes{circled})", fontsize=9)
        fig.colorbar(im, ax=ax, label="%")
        fig.tight_layout()
        path = out / f"sweep_{a}_{b}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths
