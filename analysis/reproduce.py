"""``rcnav reproduce``: every dataset, 30 reservoirs per experiment, Table 1, figures, report.

Steps: (1) generate the datasets of exp. 1-5 (``trajectories`` seeds each) and the
kidnapping trajectories with the C backend, one process per core (or MJX for large
batches on a GPU, as ``backend=auto`` picks); (2) cross-validate the paper's reservoir
and the memoryless baseline (spectral radius 0) on each, in one vmapped program;
(3) the distance-only ablation on exp. 3-5; (4) the kidnapping test; (5) tables,
figures and ``report.md``; with ``videos``, (6) a short top-view video per experiment
(trajectory 0 with reservoir seed 0's cross-validated predictions) and one around the
first kidnapping, rendered in parallel processes.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import time
import warnings
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .experiments import ABLATION_EXPERIMENTS, EXPERIMENTS, PAPER_SCALE, Experiment, Scale

PAPER_RADIUS, BASELINE_RADIUS = 0.95, 0.0
VIDEO_FRAMES = 600          # per video: 20 s at 30 frames/s, a frame per resampled step


READOUTS = ("paper", "selected")     # the paper's exact readout; rcnav's nested-selected one
# what the selected readout chooses the input scaling from, on the training folds: the paper's
# value and three halvings (a log-2 grid below it; each is one more harvest per reservoir)
SELECTED_INPUT_SCALINGS = (1.0, 0.5, 0.25, 0.125)


@dataclasses.dataclass
class ExperimentResult:
    experiment: Experiment
    samples: int
    # errors[readout][split]: (trajectories, seeds) pooled errors; split in train, test,
    # baseline_train, baseline_test (the memoryless baseline through the same readout)
    errors: dict
    no_event: float | None     # error of always answering "no event" (events)
    detection: dict            # events: [readout] -> hit / false-alarm rates, event-level figures
    distance_m: float | None   # mean distance predicted point - true position [m] (selected, location)
    selection: dict            # the chosen ridges and decisions: value -> share of (seed, fold) choices
    figure_data: dict          # what the figures of this experiment draw (trajectory 0, seed 0)
    warnings: list = dataclasses.field(default_factory=list)   # underdetermined fits, one line each
    exploration: list = dataclasses.field(default_factory=list)  # per trajectory (sim.exploration)
    # [readout] -> where the test errors lie (analysis.error_anatomy), mean over trajectories
    anatomy: dict = dataclasses.field(default_factory=dict)

    @property
    def train(self) -> np.ndarray:
        return self.errors["selected"]["train"]

    @property
    def test(self) -> np.ndarray:
        return self.errors["selected"]["test"]


def dataset_path(out: Path, world: str, steps: int, seed: int) -> Path:
    """Where a dataset lives: by length, so that runs of other scales never mix."""
    from rcnav.sim.generate import store_name
    return out / "data" / f"steps{steps}" / store_name(world, seed)


def kidnap_path(out: Path, scale: Scale, seed: int) -> Path:
    k = scale.kidnap
    return out / "data" / f"kidnap_steps{k.steps}_every{k.every}" / f"kidnap_seed{seed}.zarr"


def generation_jobs(out: Path, scale: Scale, trajectories: int):
    from rcnav.sim.config import RolloutConfig

    jobs = []
    for e in EXPERIMENTS:
        for t in range(trajectories):
            jobs.append((RolloutConfig(world=e.world, steps=scale.steps(e), seed=t, full_rate=False),
                         dataset_path(out, e.world, scale.steps(e), t)))
    k = scale.kidnap
    for t in range(k.trajectories):
        seed = k.first_seed + t
        jobs.append((RolloutConfig(world=EXPERIMENTS[k.train_experiment - 1].world, steps=k.steps, seed=seed,
                                   full_rate=False, kidnap=k.kidnaps()),
                     kidnap_path(out, scale, seed)))
    return jobs


def stale(path: Path, config, say: bool = True) -> bool:
    """Whether ``path`` holds a store (complete or not) written for another config or world or
    by other code (``sim.generate.code_fingerprint``): it is generated anew, with a line saying
    so. Reads the store's attrs only."""
    import dataclasses as dc

    import zarr

    from rcnav.mjcf import load_world
    from rcnav.sim.generate import code_fingerprint

    if not path.exists():
        return False
    try:
        attrs = dict(zarr.open_group(zarr.storage.LocalStore(path, read_only=True), mode="r").attrs)["rcnav"]
    except Exception:          # not a readable store: the writer decides (it names the fault)
        return False
    now = {"config": config.to_dict(), "world": dc.asdict(load_world(config.world)), "code": code_fingerprint()}
    changed = [k for k, v in now.items() if json.loads(json.dumps(v)) != attrs.get(k)]
    if changed and say:
        print(f"datasets: {path} was written with another {' and '.join(changed)}: generating it anew")
    return bool(changed)


def is_done(path: Path, config) -> bool:
    """Whether ``path`` holds a complete store of ``config`` written by this code (reused)."""
    from rcnav.sim.store import is_complete

    return is_complete(path) and not stale(path, config)


def _generate(group) -> tuple[str, float]:
    """Writes one dataset, or a group of consecutive seeds of one config in lockstep
    (``sim.generate``'s C batch path); returns the first path and the seconds it took."""
    from rcnav.sim.generate import _generate_group

    configs, paths = group   # an incomplete store of an earlier run of this command is resumed
    start = time.perf_counter()
    _generate_group((configs[0], paths, any(stale(p, c, say=False) for p, c in zip(paths, configs))))
    return str(paths[0]), time.perf_counter() - start


def lockstep_jobs(jobs: list) -> list[tuple[list, list]]:
    """``(config, path)`` jobs gathered into groups (of at most ``LOCKSTEP``) of the same config
    with consecutive seeds (trajectories of one experiment), each run in lockstep by one process."""
    import dataclasses as dc

    from rcnav.sim.generate import LOCKSTEP

    groups: list[tuple[list, list]] = []
    for config, path in jobs:
        if groups:
            last, paths = groups[-1]
            if (len(last) < LOCKSTEP and dc.replace(last[-1], seed=config.seed) == config
                    and config.seed == last[-1].seed + 1 and path.parent == paths[-1].parent):
                last.append(config)
                paths.append(path)
                continue
        groups.append(([config], [path]))
    return groups


def generate_all(out: Path, scale: Scale, trajectories: int, progress: bool = True) -> list[tuple[str, float]]:
    """Writes every dataset not complete yet; returns (dataset, seconds) per dataset written."""
    from rcnav.sim.config import RolloutConfig
    from rcnav.sim.generate import default_backend, generate_batch
    from rcnav.sim.processes import cpu_process_pool

    jobs = generation_jobs(out, scale, trajectories)
    timings = []
    if default_backend(trajectories) == "mjx":   # many trajectories on a GPU: one MJX batch per world
        for e in EXPERIMENTS:
            steps = scale.steps(e)
            config = RolloutConfig(world=e.world, steps=steps, seed=0, full_rate=False)
            configs = [dataclasses.replace(config, seed=t) for t in range(trajectories)]
            paths = [dataset_path(out, e.world, steps, t) for t in range(trajectories)]
            if not all(is_done(p, c) for p, c in zip(paths, configs)):
                start = time.perf_counter()       # a batch of this code resumes; one of other code is replaced
                generate_batch(config, paths[0].parent, trajectories, backend="mjx", progress=progress,
                               overwrite=any(stale(p, c) for p, c in zip(paths, configs)))
                timings.append((f"{e.world} x{trajectories} (MJX batch)", time.perf_counter() - start))
    # complete stores of an earlier run of this code are reused; stale ones are made anew;
    # the trajectories of one experiment run in lockstep in one process
    groups = lockstep_jobs([j for j in jobs if not is_done(j[1], j[0])])
    if not groups:
        return timings
    workers = min(len(groups), os.cpu_count() or 1)
    # the longest first, so the pool stays busy to the end
    groups.sort(key=lambda g: -g[0][0].steps * len(g[0]))
    with cpu_process_pool(workers) as pool, \
            tqdm(total=sum(g[0][0].steps * len(g[0]) for g in groups), unit="step", unit_scale=True,
                 disable=not progress, desc="datasets (C MuJoCo)") as bar:
        futures = [(pool.submit(_generate, g), g) for g in groups]
        for f, (configs, paths) in futures:
            path, seconds = f.result()
            name = str(Path(path).relative_to(out / "data"))
            timings.append((name if len(paths) == 1 else f"{name} and {len(paths) - 1} more seeds (lockstep)",
                            seconds))
            bar.update(configs[0].steps * len(configs))
    return timings


def _train(store: Path, e: Experiment, seeds: int, arch, key: int, columns=None, prediction_seeds: int = 1,
           radii=(PAPER_RADIUS, BASELINE_RADIUS)):
    """``analysis.train.train`` (the nested readout and the paper's beside it) on one store,
    at the paper's spectral radius and (by default) the memoryless baseline's."""
    from .train import TaskData, TrainConfig, load_task_data, train

    data = load_task_data(store, e.task)
    if columns is not None:
        data = TaskData(data.inputs[:, columns], *data[1:])
    config = TrainConfig(task=e.task, seeds=seeds, folds=e.folds, key=key, neurons=arch.n_neurons,
                         spectral_radius=tuple(radii), readout="nested",
                         select_input_scaling=SELECTED_INPUT_SCALINGS)
    return data, train(data, config, prediction_seeds=prediction_seeds)


def _pooled(confusion: np.ndarray, reject: bool) -> dict:
    from rcnav.reservoir.metrics import rates
    return rates(confusion.sum(axis=2), reject)          # each (H, S, 2)


def run_experiment(out: Path, e: Experiment, scale: Scale, seeds: int, trajectories: int, arch,
                   key: int = 0) -> ExperimentResult:
    """Both readouts on every trajectory of ``e``; the warnings of underdetermined fits are
    kept with the result (the report lists them) instead of printed."""
    found: list[str] = []
    with underdetermined_warnings(found):
        result = _run_experiment(out, e, scale, seeds, trajectories, arch, key)
    result.warnings = found
    result.exploration = [exploration_of(dataset_path(out, e.world, scale.steps(e), t)) for t in range(trajectories)]
    return result


def exploration_of(store: Path) -> dict:
    """The exploration figures of a store (``sim.exploration.store_figures``)."""
    from rcnav.sim.dataset import open_dataset
    from rcnav.sim.exploration import store_figures

    return store_figures(open_dataset(store))


@contextlib.contextmanager
def underdetermined_warnings(into: list):
    """Collects the distinct underdetermined-fit warnings raised inside into ``into``; other
    warnings pass through."""
    from rcnav.reservoir.readout import UnderdeterminedWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UnderdeterminedWarning)
        yield
    for w in caught:
        if not issubclass(w.category, UnderdeterminedWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    into.extend(sorted({str(w.message) for w in caught if issubclass(w.category, UnderdeterminedWarning)}))


def _run_experiment(out: Path, e: Experiment, scale: Scale, seeds: int, trajectories: int, arch,
                    key: int = 0) -> ExperimentResult:
    from rcnav.sim.dataset import open_dataset, store_world

    from .error_anatomy import anatomy, event_slips, mean_anatomy
    from .event_metrics import mean_event_figures

    errors = {r: {k: [] for k in ("train", "test", "baseline_train", "baseline_test")} for r in READOUTS}
    no_event, dist, choices = [], [], {}
    detection = {r: {"hit_rate": [], "false_alarm_rate": [], "detected_fraction": [],
                     "false_alarms_per_traverse": []} for r in READOUTS}
    figure, samples, anatomies, event_counts = {}, 0, {r: [] for r in READOUTS}, {}
    for t in range(trajectories):
        store = dataset_path(out, e.world, scale.steps(e), t)
        data, result = _train(store, e, seeds, arch, key, prediction_seeds=seeds)
        classes, reject, samples = data.classes, data.reject, len(data.classes)
        for name, confusion in (("paper", result.paper_confusion), ("selected", result.confusion)):
            pooled = _pooled(confusion, reject)
            for split, col in (("train", 0), ("test", 1)):
                errors[name][split].append(pooled["error"][0, :, col])
                errors[name][f"baseline_{split}"].append(pooled["error"][1, :, col])
            if reject:
                detection[name]["hit_rate"].append(float(np.nanmean(pooled["hit_rate"][0, :, 1])))
                detection[name]["false_alarm_rate"].append(float(np.nanmean(pooled["false_alarm_rate"][0, :, 1])))
        if reject:
            no_event.append(float(np.nanmean(_pooled(result.confusion, True)["no_event_error"][0, :, 1])))
            for name, pred in (("paper", result.paper_predicted), ("selected", result.predictions["predicted"])):
                figs = mean_event_figures(classes, pred)
                detection[name]["detected_fraction"].append(figs["detected_fraction"])
                detection[name]["false_alarms_per_traverse"].append(figs["false_alarms_per_traverse"])
        for row in result.selection:
            if row["spectral_radius"] == np.float32(PAPER_RADIUS):
                for label in (f"ridge {row['ridge']:g}", _decision_label(row),
                              f"input scaling {row['input_scaling']:g}"):
                    choices[label] = choices.get(label, 0) + 1
        predicted, outputs = result.predictions["predicted"], result.predictions["outputs"]
        stored = open_dataset(store)
        pose, world = np.asarray(stored["pose"]), store_world(stored)   # the store's own copy of its world
        if not reject:
            points = np.asarray(world.location_points, np.float64)
            known = classes >= 0
            d = np.linalg.norm(points[predicted[:, known]] - pose[None, known, :2], axis=-1)
            dist.append(float(d.mean()))
        for name, pred in (("paper", result.paper_predicted), ("selected", predicted)):
            anatomies[name].append(anatomy(classes, pred, None if reject else world.location_points))
            if reject:
                event_counts[name] = event_counts.get(name, 0) + event_slips(classes, pred, data.n_classes - 1)
        if t == 0:
            from rcnav import reservoir as R
            task = R.Task(data.n_classes, reject)
            figure = {"classes": classes, "predicted": predicted[0], "outputs": outputs[0], "pose": pose,
                      "folds": e.folds, "task": task, "world": world}
    total = sum(v for k, v in choices.items() if k.startswith("ridge"))
    return ExperimentResult(
        e, samples, {r: {k: np.array(v) for k, v in d.items()} for r, d in errors.items()},
        float(np.mean(no_event)) if no_event else None,
        {r: {k: float(np.mean(v)) for k, v in d.items() if v} for r, d in detection.items()} if no_event else {},
        float(np.mean(dist)) if dist else None,
        {k: v / total for k, v in sorted(choices.items())}, figure,
        anatomy={r: {**mean_anatomy(a), "slips_by_event": [int(n) for n in event_counts[r][1:]] if r in event_counts
                     else None} for r, a in anatomies.items()})


def _decision_label(row: dict) -> str:
    if row["decision"] == "threshold":
        return f"threshold {row['threshold']:g}"
    return {"class": "no-event class", "wta": "winner-take-all"}[row["decision"]]


def run_ablation(out: Path, scale: Scale, seeds: int, arch, full: dict[int, np.ndarray],
                 key: int = 0) -> list[dict]:
    """Distance-only inputs (17 instead of 35) on exp. 3-5, trajectory 0, beside ``full``:
    the test errors (per seed) of all 35 inputs that ``run_experiment`` measured (the
    selected readout)."""
    from rcnav.sim.schema import input_columns

    rows = []
    for e in EXPERIMENTS:
        if e.id not in ABLATION_EXPERIMENTS:
            continue
        data, result = _train(dataset_path(out, e.world, scale.steps(e), 0), e, seeds, arch, key,
                              columns=input_columns("distance"), radii=(PAPER_RADIUS,))   # no baseline: unreported
        err = _pooled(result.confusion, False)["error"][0, :, 1]
        rows.append({"experiment": e.id, "all 35 inputs": (float(full[e.id].mean()), float(full[e.id].std())),
                     "17 distances": (float(err.mean()), float(err.std()))})
    return rows


def run_kidnapping(out: Path, scale: Scale, seeds: int, arch, key: int = 0) -> dict:
    """Readouts trained on all of exp. 3's trajectory 0; steps to the first correct
    prediction after each kidnapping on the fresh trajectories."""
    from rcnav import reservoir as R
    from rcnav.reservoir.model import paper_model, predict_model
    from rcnav.sim.dataset import open_dataset, store_world

    from .train import load_task_data

    k = scale.kidnap
    e = EXPERIMENTS[k.train_experiment - 1]
    store = dataset_path(out, e.world, scale.steps(e), 0)
    data = open_dataset(store)
    inputs, classes, n_classes, reject, _ = load_task_data(store, e.task)   # the label checks of rcnav train
    task = R.Task(n_classes, reject)
    # the paper's readout fitted on the whole dataset, as `rcnav train --readout paper --save`
    model = paper_model(key, arch, R.Hyperparameters(), seeds, inputs, classes, task)
    factor = int(data.attrs["resample_factor"])
    recovery, never, example = [], 0, None
    for t in range(k.trajectories):
        trial = open_dataset(kidnap_path(out, scale, k.first_seed + t))
        truth = np.asarray(trial["location"], np.int64)
        outputs, predicted = predict_model(model, np.asarray(trial["inputs"], np.float32))   # `rcnav predict`
        for step, location in k.kidnaps():
            i = step // factor
            nxt = [s for s, _ in k.kidnaps() if s > step]
            end = nxt[0] // factor if nxt else len(truth)
            for s in range(seeds):
                hits = np.nonzero(predicted[s, i:end] == truth[i:end])[0]
                if len(hits):
                    recovery.append(int(hits[0]))
                else:
                    never += 1
        if t == 0:
            example = {"pose": np.asarray(trial["pose"]), "truth": truth, "predicted": predicted[0],
                       "outputs": outputs[0], "kidnaps": [(s // factor, loc) for s, loc in k.kidnaps()],
                       "world": store_world(trial)}
    recovery = np.array(recovery)
    return {"recovery": recovery, "never": never, "median": float(np.median(recovery)) if len(recovery) else None,
            "kidnaps": len(k.kidnaps()) * k.trajectories, "seeds": seeds, "example": example,
            "locations": k.locations}


def write_videos(out: Path, scale: Scale, results: list[ExperimentResult], kidnap: dict,
                 progress: bool = True) -> dict[str, Path]:
    """A short top-view video per experiment and one around the first kidnapping, with the
    predictions of reservoir seed 0 (``videos/<name>_predictions.npz`` beside each video)."""
    from rcnav.sim.dataset import open_dataset

    from .render import RenderConfig, render_jobs

    folder = out / "videos"
    folder.mkdir(parents=True, exist_ok=True)

    def job(name: str, store: Path, task: str, classes, predicted, outputs, first_sample: int = 0):
        predictions = folder / f"{name}_predictions.npz"
        np.savez_compressed(predictions, classes=classes, predicted=predicted, outputs=outputs, task=np.array(task))
        factor = int(open_dataset(store).attrs["resample_factor"])
        config = RenderConfig(view="top", start=first_sample * factor,
                              stop=(first_sample + VIDEO_FRAMES) * factor)
        return store, folder / f"{name}.mp4", config, predictions

    jobs = {}
    for r in results:
        e, d = r.experiment, r.figure_data
        jobs[f"exp{e.id}"] = job(f"exp{e.id}", dataset_path(out, e.world, scale.steps(e), 0), e.task,
                                 d["classes"], d["predicted"], d["outputs"])
    example = kidnap["example"]
    if example is not None:
        first = example["kidnaps"][0][0] if example["kidnaps"] else 0
        jobs["kidnap"] = job("kidnap", kidnap_path(out, scale, scale.kidnap.first_seed), "location",
                             example["truth"], example["predicted"], example["outputs"],
                             max(0, first - VIDEO_FRAMES // 4))
    done = render_jobs(list(jobs.values()), progress)
    return {name: path for name, (path, _, _) in zip(jobs, done)}


@dataclasses.dataclass
class Reproduction:
    """The reproduction as a value: every experiment's results, the ablation and the kidnapping
    test (``table1()`` gives Table 1's rows); ``write_reproduction`` turns it into files."""
    results: list[ExperimentResult]
    ablation: list[dict]
    ablation_warnings: list[str]
    kidnap: dict
    scale: Scale
    trajectories: int
    seeds: int
    timings: list = dataclasses.field(default_factory=list)   # (stage, seconds), in the order run
    claims: dict | None = None    # ``claims.run_claims``: sweeps and trained baselines per experiment

    def table1(self) -> list[dict]:
        """One row per experiment: both readouts' errors beside the paper's figures."""
        from .report import table1_rows

        return table1_rows(self.results)


def run_reproduction(out: str | Path, scale: Scale = PAPER_SCALE, trajectories: int = 1,
                     seeds: int | None = None, progress: bool = True, key: int = 0,
                     claims: bool = False) -> Reproduction:
    """Generates the datasets into ``out/data`` (complete ones are kept), trains and tests every
    experiment, the ablation and the kidnapping, and with ``claims`` the sweeps and trained
    baselines that test the paper's claims (``claims.run_claims``, under ``out/claims``); writes
    nothing else."""
    from rcnav import reservoir as R

    arch = R.Architecture(n_neurons=scale.neurons)
    out = Path(out)
    (out / "data").mkdir(parents=True, exist_ok=True)
    seeds = seeds or scale.seeds
    clock = time.perf_counter()
    timings = [(f"generation: {name}", seconds) for name, seconds in generate_all(out, scale, trajectories, progress)]
    timings.append(("generation, wall (all datasets, in parallel)", time.perf_counter() - clock))
    results = []
    for e in tqdm(EXPERIMENTS, desc="reservoirs (train + test)", unit="experiment", disable=not progress):
        clock = time.perf_counter()
        results.append(run_experiment(out, e, scale, seeds, trajectories, arch, key))
        timings.append((f"training + test: exp. {e.id}", time.perf_counter() - clock))
    ablation_warnings: list[str] = []
    clock = time.perf_counter()
    with underdetermined_warnings(ablation_warnings):
        ablation = run_ablation(out, scale, seeds, arch, {r.experiment.id: r.test[0] for r in results}, key)
    timings.append(("distance-only ablation", time.perf_counter() - clock))
    clock = time.perf_counter()
    kidnap = run_kidnapping(out, scale, seeds, arch, key)
    timings.append(("kidnapping test", time.perf_counter() - clock))
    tested = None
    if claims:
        from .claims import run_claims

        clock = time.perf_counter()
        tested = run_claims(out, seeds, neurons=scale.neurons, key=key, progress=progress)
        timings.append(("the paper's claims (sweeps and trained baselines)", time.perf_counter() - clock))
    return Reproduction(results, ablation, ablation_warnings, kidnap, scale, trajectories, seeds, timings, tested)


def write_reproduction(out: str | Path, run: Reproduction, videos: bool = False, progress: bool = True) -> dict:
    """Tables, figures, ``report.md`` and ``results.json`` (and with ``videos`` the videos) of
    ``run`` into ``out``; returns what ``results.json`` holds."""
    from . import figures, report

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    timings = list(run.timings)
    clock = time.perf_counter()
    paths = figures.write_all(out, run.results, run.kidnap)
    timings.append(("figures 3-5", time.perf_counter() - clock))
    clips = {}
    if videos:
        clock = time.perf_counter()
        clips = write_videos(out, run.scale, run.results, run.kidnap, progress)
        timings.append((f"videos ({len(clips)}, in parallel)", time.perf_counter() - clock))
    tables = report.write_all(out, run.results, run.ablation, run.kidnap, run.scale, run.trajectories, run.seeds,
                              paths, clips, run.ablation_warnings, timings, run.claims)
    (out / "results.json").write_text(json.dumps(tables, indent=1))
    return tables


def reproduce(out: str | Path, scale: Scale = PAPER_SCALE, trajectories: int = 1, seeds: int | None = None,
              progress: bool = True, key: int = 0, videos: bool = False, claims: bool = False) -> dict:
    """Runs everything and writes tables, figures and the report into ``out``."""
    run = run_reproduction(out, scale, trajectories, seeds, progress, key, claims)
    return write_reproduction(out, run, videos, progress)
