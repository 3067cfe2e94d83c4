"""The ``rcnav`` command line.

Every failure the user can cause (an unknown world, a malformed layout or config,
an output that exists, a broken store) ends in one line ``rcnav: error: ...`` naming
the field and the value, and exit status 2; nothing already written is changed.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tomllib
from pathlib import Path

from rcnav.compile_cache import enable_compile_cache
from rcnav.errors import RcnavError
from rcnav.kinds import BackendChoice, Readout, Start, Task, View, values


class UserError(RcnavError):
    """An error in what the user asked for, reported as one line."""


def _positive_int(text: str) -> int:
    try:
        value = int(text.replace("_", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{value} must be > 0")
    return value


def _nonneg_int(text: str) -> int:
    try:
        value = int(text.replace("_", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{value} must be >= 0")
    return value


def _load_config_file(path: str | None) -> dict:
    if path is None:
        return {}
    try:
        data = tomllib.loads(Path(path).read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise UserError(f"--config {path!r}: not found") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise UserError(f"--config {path!r}: not valid TOML ({exc})") from None
    table = data.get("rollout", data)
    if not isinstance(table, dict):
        raise UserError(f"--config {path!r}: 'rollout' = {table!r}: must be a table ([rollout])")
    return table


def _kidnap(text: str) -> tuple[int, int]:
    try:
        step, location = (int(v) for v in text.split(":"))
    except ValueError:
        raise UserError(f"--kidnap {text!r}: must be STEP:LOCATION, two integers") from None
    return step, location


def cmd_generate(args) -> int:
    from rcnav.sim.config import RolloutConfig
    from rcnav.sim.generate import generate

    data = _load_config_file(args.config)
    for key in ("world", "steps", "seed", "chunk_steps", "start"):
        value = getattr(args, key)
        if value is not None:
            data[key] = value
    if args.full_rate is not None:
        data["full_rate"] = args.full_rate
    elif args.batch > 1:
        data.setdefault("full_rate", False)     # full-rate data is off by default in batch
    if args.no_noise:
        data["noise"] = False
    if args.kidnap:
        data["kidnap"] = [_kidnap(k) for k in args.kidnap]
    config = RolloutConfig.from_dict(data)
    out = Path(args.out)
    if args.batch == 1 and args.backend in ("c", "auto"):
        path = generate(config, out, overwrite=args.overwrite, progress=not args.quiet)
        print(f"wrote {path}")
        return 0
    from rcnav.sim.determinism import deterministic_gpu

    deterministic_gpu()
    from rcnav.sim.generate import generate_batch

    paths = generate_batch(config, out, args.batch, backend=args.backend, overwrite=args.overwrite,
                           progress=not args.quiet)
    print(f"wrote {len(paths)} stores under {out}/")
    return 0


def cmd_worlds(args) -> int:
    from rcnav import mjcf
    if not args.files:
        for name in mjcf.world_names():
            spec = mjcf.load_world(name)
            w, h = spec.size
            print(f"{name:16s} {w:.1f} x {h:.1f} m  {len(spec.location_points):3d} locations  "
                  f"{len(spec.events)} events  {len(spec.obstacles):2d} obstacles  {spec.paper}")
        return 0
    for path in args.files:      # a world file is validated as it loads: an error names the file and the place
        print(f"{path}:\n" + "\n".join("  " + line for line in world_summary(mjcf.load_world_file(path))))
    return 0


def world_summary(spec) -> list[str]:
    """Lines describing a world: size, location points, events, obstacles, where the robot goes."""
    from collections import Counter

    from rcnav.mjcf.reach import reach
    from rcnav.mjcf.spec import LOCATION

    (w, h), (rows, cols) = spec.size, spec.shape
    floor = reach(spec)
    area = floor.home.sum() * (spec.cell_size / floor.k) ** 2
    points = sum(floor.enters(r, c) for r, c in spec.cells(LOCATION))
    targets = sum(floor.within(x, y, spec.targets.capture_radius) for x, y in spec.target_points)
    kinds = Counter(o.kind for o in spec.obstacles)
    x, y = spec.start_point
    return ([f"name {spec.name!r}: {w:.2f} x {h:.2f} m, {rows} x {cols} cells of {spec.cell_size:g} m",
            f"{len(spec.location_points)} location points"
            + (f" (classes 0..{len(spec.location_points) - 1})" if spec.location_points else "")
            + f", {len(spec.target_points)} targets; reachable from the start: {points} points, {targets} targets",
            f"start x {x:.2f}, y {y:.2f} m, heading {spec.robot.start_heading_deg:g} deg; robot radius "
            f"{spec.robot.radius:g} m, speed {spec.robot.speed:g} m/s",
            f"reachable floor (robot centre) {area:.2f} m^2; {spec.wall_islands} wall islands "
            f"({'loops: the explorer switches sides' if spec.wall_islands else 'no loops'})",
            f"{len(spec.events)} events"]
            + [f"  E{e.id} {e.name!r}: {e.duration} resampled samples" for e in spec.events]
            + [f"{len(spec.obstacles)} obstacles" + (" (" + ", ".join(f"{n} {k}" for k, n in sorted(kinds.items()))
                                                     + ")" if kinds else "")])


def cmd_show_world(args) -> int:
    from rcnav import mjcf
    from rcnav.analysis.world_plot import save_world_png

    spec = mjcf.load_world(args.world)
    _check_new(args.out, args.overwrite)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    save_world_png(spec, args.out)
    print(f"wrote {args.out}")
    return 0


def cmd_export_world(args) -> int:
    from rcnav import mjcf
    spec = mjcf.load_world(args.world)
    _check_new(args.out, args.overwrite)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(mjcf.to_xml(spec))
    print(f"wrote {args.out} (load keyframe 'start' for the robot's start pose)")
    return 0


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of numbers") from None


def _ints(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of integers") from None
    if min(values) < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: every value must be > 0")
    return values


def _host_devices() -> None:
    """One XLA CPU device per core (reservoirs are split over devices), unless set already."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={os.cpu_count() or 1}".strip()


def cmd_train(args) -> int:
    _host_devices()
    from rcnav.analysis.train import TrainConfig, load_trajectories, store_paths, train, write_results

    out = Path(args.out)
    if out.exists() and any(out.iterdir()) and not args.overwrite:
        raise UserError(f"--out {args.out!r}: exists and is not empty; pass --overwrite to replace its results")
    fields = [f.name for f in dataclasses.fields(TrainConfig)]
    config = TrainConfig(**{f: getattr(args, f) for f in fields if hasattr(args, f)}).validate()
    from tqdm import tqdm

    stores = [str(p) for p in store_paths(args.data)]
    save = getattr(args, "save", None)
    if save is not None and os.path.exists(save) and not args.overwrite:
        raise UserError(f"--save {save!r}: exists; pass --overwrite to replace it")
    held = getattr(args, "held_out", 0)
    if held and not 0 < held < len(stores):
        raise UserError(f"--held-out {held}: must leave at least one of the {len(stores)} stores to train on")
    washout = getattr(args, "trajectory_washout", None)
    if washout is None and len(stores) > 1:
        from rcnav.analysis.train import TRAJECTORY_WASHOUT
        washout = TRAJECTORY_WASHOUT
    data = load_trajectories(stores[:len(stores) - held], config.task, washout)
    held_out = load_trajectories(stores[len(stores) - held:], config.task, washout) if held else None
    n = len(data.classes)
    from rcnav.reservoir.crossval import DEFAULT_CHUNK
    passes = 2 if config.readout == "paper" and n > (config.chunk or DEFAULT_CHUNK) else 1   # nested: calls add to n
    with tqdm(total=n * passes, unit="sample", unit_scale=True, disable=args.quiet,
              desc=f"{config.task}, {config.seeds} seeds x {config.folds} folds") as bar:
        result = train(data, config, progress=bar.update, held_out=held_out, model=save is not None)
    summary = write_results(out, stores[0] if len(stores) == 1 else stores[:len(stores) - held], config, result,
                            stores[len(stores) - held:] if held else None)
    nested = config.readout == "nested"
    for row in summary:
        point = ", ".join(f"{k}={row[k]:g}" for k in ("spectral_radius", "input_scaling", "leak_rate",
                                                     "bias_input") + (() if nested else ("ridge",)))
        print(f"{point}: {'selected readout: ' if nested else ''}train error {row['train_error_mean']:.4f} "
              f"+- {row['train_error_std']:.4f}, test error {row['test_error_mean']:.4f} +- "
              f"{row['test_error_std']:.4f}")
        if nested:
            print(f"{' ' * len(point)}  paper's readout:   train error {row['paper_train_error_mean']:.4f} +- "
                  f"{row['paper_train_error_std']:.4f}, test error {row['paper_test_error_mean']:.4f} +- "
                  f"{row['paper_test_error_std']:.4f}")
    if held_out is not None:
        sel, pap = result.held_out_error("selected"), result.held_out_error("paper")
        print(f"held-out trajectories ({held}): selected readout test error {sel.mean():.4f} +- {sel.std():.4f}, "
              f"paper's readout {pap.mean():.4f} +- {pap.std():.4f}")
    if nested:
        ridges = sorted({r["ridge"] for r in result.selection})
        scalings = sorted({r["input_scaling"] for r in result.selection})
        print(f"chosen on the training folds: ridge in {ridges}"
              + (f", input scaling in {scalings}" if config.select_input_scaling is not None else "")
              + " (selection.csv)")
    print(f"wrote {out}/errors.csv, summary.csv, summary.json, confusion.npz, predictions.npz"
          + (", selection.csv" if nested else ""))
    if save is not None:
        from rcnav.reservoir.model import save_model
        save_model(save, result.model)
        print(f"wrote {save}: {result.model.seeds} reservoirs, the {result.model.readout} readout")
    return 0


def cmd_predict(args) -> int:
    import numpy as np

    from rcnav.analysis.train import TASKS, load_task_data, store_paths
    from rcnav.reservoir.model import load_model, predict_model
    from rcnav.sim.dataset import open_dataset

    model = load_model(args.model)
    task = "events" if model.task.reject else "location"
    out = Path(args.out)
    stores = store_paths(args.data)
    names = [Path(p).name.removesuffix(".zarr") + ".npz" for p in stores]
    if not args.overwrite:
        for name in names:
            if (out / name).exists():
                raise UserError(f"--out {str(out / name)!r}: exists; pass --overwrite to replace it")
    out.mkdir(parents=True, exist_ok=True)
    for store, name in zip(stores, names):
        data = open_dataset(store)
        labelled = load_task_data(store, task) if TASKS[task] in data.arrays else None   # labels checked
        inputs = labelled.inputs if labelled else np.asarray(data["inputs"], np.float32)
        outputs, classes = predict_model(model, inputs)
        truth = labelled.classes if labelled else np.full(len(inputs), -1, np.int64)
        shown = outputs[0][:, 1:] if model.task.reject and model.readout == "selected" else outputs[0]
        # reservoir 0's as `rcnav train`'s predictions.npz (so `rcnav render --predictions` draws it),
        # every reservoir's as *_all
        saved = {"predicted": classes[0], "outputs": shown, "classes": truth, "task": np.array(task),
                 "predicted_all": classes, "outputs_all": outputs}
        line = f"{store}: {model.seeds} reservoirs ({model.readout} readout)"
        if labelled:
            known = truth >= 0
            error = (classes[:, known] != truth[None, known]).mean(axis=1)
            line += f", test error {error.mean():.4f} +- {error.std():.4f}"
        np.savez_compressed(out / name, **saved)
        print(line)
    return 0


def cmd_reproduce(args) -> int:
    _host_devices()
    from rcnav.analysis.experiments import PAPER_SCALE, QUICK_SCALE
    from rcnav.analysis.reproduce import reproduce

    if args.trajectories < 1:
        raise UserError(f"--trajectories {args.trajectories}: must be >= 1")
    tables = reproduce(args.out, QUICK_SCALE if args.quick else PAPER_SCALE, trajectories=args.trajectories,
                       seeds=args.seeds, progress=not args.quiet, videos=args.videos, claims=args.claims)
    print(Path(args.out, "table1.md").read_text())
    print(Path(args.out, "timings.md").read_text())
    missed = [name for name, ok, _ in tables["targets"] if not ok]
    print(f"targets met: {len(tables['targets']) - len(missed)} of {len(tables['targets'])}"
          + (f" (not met: {'; '.join(missed)})" if missed else ""))
    print(f"wrote {args.out}/report.md, table1.md, table1.csv, ablation.md, timings.md, figure3-5 PNGs"
          + (", videos/*.mp4" if args.videos else ""))
    return 0


def cmd_learning_curve(args) -> int:
    _host_devices()
    from rcnav.analysis.learning_curve import CurveConfig, learning_curve, table, write_curve

    config = CurveConfig(experiment=args.experiment, trajectories=args.trajectories, held_out=args.held_out,
                         neurons=args.neurons, seeds=args.seeds, steps_factor=args.steps_factor).validate()
    Path(args.out).mkdir(parents=True, exist_ok=True)
    rows = learning_curve(args.out, config, progress=not args.quiet)
    paths = write_curve(args.out, rows)
    print(table(rows))
    print(f"wrote {paths['md']}, {paths['csv'].name}, {paths['png'].name}")
    return 0


def cmd_sweep(args) -> int:
    _host_devices()
    from rcnav.analysis.sweep import SweepConfig, sweep

    given = {f: getattr(args, f) for f in ("spectral_radius", "input_scaling", "leak_rate", "neurons", "resample")
             if getattr(args, f) is not None}
    config = SweepConfig(experiment=args.experiment, seeds=args.seeds, key=args.key, data=args.data,
                         readout=args.readout, **given)
    rows = sweep(args.out, config, progress=not args.quiet, overwrite=args.overwrite)
    print((Path(args.out) / "sweep.md").read_text())
    print(f"wrote {args.out}/sweep.csv, sweep.md and the heat maps ({len(rows)} points)")
    return 0


def cmd_baselines(args) -> int:
    _host_devices()
    from rcnav.analysis.baselines import BaselineConfig, run_baselines
    from rcnav.reservoir.trained import Training

    given = {f: getattr(args, f) for f in ("hidden", "learning_rates", "weight_decays", "max_epochs", "patience")
             if getattr(args, f) is not None}
    config = BaselineConfig(experiment=args.experiment, kinds=args.kinds, seeds=args.seeds,
                            reservoirs=args.reservoirs, neurons=args.neurons, key=args.key, data=args.data,
                            training=Training(**given))
    rows = run_baselines(args.out, config, progress=not args.quiet, overwrite=args.overwrite)
    print((Path(args.out) / "baselines.md").read_text())
    print(f"wrote {args.out}/baselines.csv and baselines.md ({len(rows)} models)")
    return 0


def cmd_render(args) -> int:
    from rcnav.analysis.render import RenderConfig, render, render_many

    config = RenderConfig(width=args.width, height=args.height, view=args.view, fps=args.fps,
                          stride=args.stride, start=args.start, stop=args.stop).validate()
    if len(args.data) == 1 and args.out.endswith(".mp4"):
        _check_new(args.out, args.overwrite)
        path, frames, codec = render(args.data[0], args.out, config, args.predictions, progress=not args.quiet)
        print(f"wrote {path} ({frames} frames, {codec})")
        return 0
    if args.predictions:
        raise UserError("--predictions: only with one --data store and an --out FILE.mp4")
    for store in args.data:
        target = Path(args.out) / (Path(store).name.removesuffix(".zarr") + ".mp4")
        _check_new(str(target), args.overwrite)
    results = render_many(args.data, args.out, config, progress=not args.quiet)
    print(f"wrote {len(results)} videos under {args.out}/")
    return 0


def cmd_check(args) -> int:
    from rcnav.sim.check import check_store

    bad = 0
    for store in args.stores:
        report = check_store(store)
        if report.ok:
            print(f"{store}: ok ({report.summary})")
        else:
            bad += 1
            print(f"{store}: {len(report.problems)} problem(s)")
            for problem in report.problems:
                print(f"  - {problem}")
    return 1 if bad else 0


def cmd_explore(args) -> int:
    from rcnav.sim.dataset import open_dataset
    from rcnav.sim.exploration import format_figures, store_figures, tour_agreement

    tours = []
    for store in args.stores:
        try:
            figures = store_figures(open_dataset(store))
        except KeyError as exc:
            raise UserError(str(exc).strip("'\"")) from None
        print(f"{store}: {format_figures(figures)}")
        tours.append(figures["first_visits"])
    agreement = tour_agreement(tours)
    if agreement is not None:
        print(f"tours: first-visit order agreement between the {len(tours)} trajectories (Kendall tau, mean over "
              f"pairs; 1 = the same tour): {agreement:.2f}")
    return 0


def cmd_import(args) -> int:
    from rcnav.analysis.import_data import import_arrays

    path = import_arrays(args.source, args.out, inputs_key=args.inputs_key, event_key=args.event_key,
                         location_key=args.location_key, label_base=args.label_base,
                         overwrite=args.overwrite)
    print(f"wrote {path}")
    return 0


def _check_new(path: str, overwrite: bool) -> None:
    if os.path.exists(path) and not overwrite:
        raise UserError(f"--out {path!r}: exists; pass --overwrite to replace it")


class _Parser(argparse.ArgumentParser):
    """argparse with its errors as one line (``rcnav: error: ...``), exit status 2."""

    def error(self, message):
        self.exit(2, f"rcnav: error: {message} (see: {self.prog} --help)\n")


def parser() -> argparse.ArgumentParser:
    top = _Parser(prog="rcnav", description=__doc__.splitlines()[0])
    sub = top.add_subparsers(dest="command", required=True, parser_class=_Parser)

    g = sub.add_parser("generate", help="run one rollout and write its labelled dataset (Zarr)")
    g.add_argument("--world", help="world name (see `rcnav worlds`) or path to a world .toml")
    g.add_argument("--steps", type=_positive_int, help="control steps at full rate")
    g.add_argument("--seed", type=_nonneg_int)
    g.add_argument("--chunk-steps", dest="chunk_steps", type=_positive_int)
    g.add_argument("--config", help="TOML file with rollout settings ([rollout] table)")
    g.add_argument("--kidnap", action="append", metavar="STEP:LOCATION",
                   help="move the robot to a location point at a step (repeatable)")
    g.add_argument("--full-rate", action=argparse.BooleanOptionalAction, default=None,
                   help="also store every control step (default: on for one rollout, off for a batch)")
    g.add_argument("--no-noise", action="store_true", help="no Gaussian noise on distances")
    g.add_argument("--start", choices=values(Start),
                   help="paper (default): the world's start pose for every seed; random: a free place and "
                        "heading drawn from each seed (trajectories that differ)")
    g.add_argument("--backend", choices=values(BackendChoice), default="auto",
                   help="c: C MuJoCo, one process per core; mjx: one vmapped batch (GPU); "
                        "auto: mjx for batches >= 64 on a GPU, else c")
    g.add_argument("--batch", type=_positive_int, default=1,
                   help="rollouts with seeds SEED..SEED+B-1; with B > 1 (or --backend mjx) --out is a "
                        "folder holding <world>_seed<S>.zarr")
    g.add_argument("--out", required=True, help="output store (NAME.zarr), or folder for a batch")
    g.add_argument("--overwrite", action="store_true")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.set_defaults(run=cmd_generate)

    # options left out keep TrainConfig's defaults (the paper's configuration)
    t = sub.add_parser("train", help="cross-validate reservoirs on a store (events or location)",
                       argument_default=argparse.SUPPRESS)
    t.add_argument("--data", nargs="+", required=True,
                   help="a store with resampled inputs and labels, or several (stores, folders of stores, "
                        "globs): one trajectory each, the reservoir restarted at each, folds of whole trajectories")
    t.add_argument("--held-out", dest="held_out", type=_nonneg_int,
                   help="the last K stores of --data are held out: never fitted nor used to choose, each "
                        "fold's models score them apart (default 0)")
    t.add_argument("--trajectory-washout", dest="trajectory_washout", type=_nonneg_int,
                   help="samples at the start of each store left out of fits and scores (default 0 for one "
                        "store, 20 for several)")
    t.add_argument("--task", choices=values(Task), required=True)
    t.add_argument("--seeds", type=_positive_int, help="random reservoirs (default 30)")
    t.add_argument("--folds", type=int, help="contiguous cross-validation folds, >= 2 (default 3)")
    t.add_argument("--key", type=_nonneg_int, help="PRNG key of the reservoirs (default 0)")
    t.add_argument("--neurons", type=_positive_int, help="reservoir size (default 400)")
    for name in ("spectral-radius", "input-scaling", "leak-rate", "bias-input", "ridge"):
        t.add_argument(f"--{name}", dest=name.replace("-", "_"), type=_floats,
                       help="value or comma-separated grid (default: the paper's)" + (
                           "; with the nested readout, the ridges it chooses from (default 0,1e-6..1)"
                           if name == "ridge" else ""))
    t.add_argument("--readout", choices=values(Readout),
                   help="nested (default): ridge and event decision chosen by nested cross-validation on "
                        "the training folds, the paper's readout beside it; paper: the paper's exact method")
    t.add_argument("--inner-folds", dest="inner_folds", type=_positive_int,
                   help="nested: inner folds per outer fold, at least (default 5)")
    t.add_argument("--washout", type=_nonneg_int,
                   help="nested: samples after each sub-block boundary kept out of fits (default 5)")
    t.add_argument("--select-input-scaling", dest="select_input_scaling", type=_floats,
                   help="nested: input scalings the selected readout chooses from on the training folds, "
                        "comma-separated (each is one more harvest; default: the grid's)")
    t.add_argument("--chunk", type=_positive_int,
                   help="samples harvested at once (default: 4096 for the paper readout, 16384 for the nested "
                        "selection, which takes three passes over longer data)")
    t.add_argument("--seeds-at-once", dest="seeds_at_once", type=_positive_int,
                   help="nested and its --save refit: reservoirs computed together (default: all on a CPU, as many "
                        "as fit the memory of a GPU; fewer bound the memory of large reservoirs, whose sums grow as "
                        "neurons^2)")
    t.add_argument("--out", required=True, help="output folder")
    t.add_argument("--save", metavar="MODEL.npz",
                   help="also write the reported readout refitted on all training samples (the reservoirs' "
                        "key, hyperparameters and readouts) for `rcnav predict`")
    t.add_argument("--overwrite", action="store_true", default=False)
    t.add_argument("--quiet", action="store_true", default=False, help="no progress bar")
    t.set_defaults(run=cmd_train)

    r = sub.add_parser("reproduce", help="the paper end to end: datasets, Table 1, figures 3-5, report")
    r.add_argument("--out", required=True, help="output folder (datasets under DIR/data are reused)")
    r.add_argument("--quick", action="store_true", help="the same pipeline at a smaller scale")
    r.add_argument("--trajectories", type=int, default=1, help="trajectory seeds per experiment")
    r.add_argument("--seeds", type=_positive_int, help="reservoirs per experiment (default 30; quick 5)")
    r.add_argument("--videos", action="store_true",
                   help="also a short top-view video per experiment and one of a kidnapping (videos/)")
    r.add_argument("--claims", action="store_true",
                   help="also test the paper's claims without figures: a sweep over spectral radius x resampling "
                        "factor and trained GRU / LSTM / MLP baselines per experiment (under DIR/claims; a GPU "
                        "job: hours on a 2-core CPU)")
    r.add_argument("--quiet", action="store_true")
    r.set_defaults(run=cmd_reproduce)

    lc = sub.add_parser("learning-curve", help="test error on held-out trajectories against training "
                                               "trajectories and reservoir size, with the memoryless baseline")
    lc.add_argument("--experiment", type=_positive_int, default=3, help="the paper's experiment 1-5 (default 3)")
    lc.add_argument("--trajectories", type=_positive_int, default=8,
                    help="training trajectories at the largest size (sizes 1, 2, 4, ...; default 8)")
    lc.add_argument("--held-out", dest="held_out", type=_positive_int, default=2, help="held-out trajectories")
    lc.add_argument("--neurons", type=_ints, default=(100, 400), help="reservoir sizes, e.g. 100,400")
    lc.add_argument("--seeds", type=_positive_int, default=5, help="reservoirs per point (default 5)")
    lc.add_argument("--steps-factor", dest="steps_factor", type=float, default=1.0,
                    help="trajectory length as a fraction of the paper's (default 1)")
    lc.add_argument("--out", required=True, help="output folder (trajectories under DIR/data are reused)")
    lc.add_argument("--quiet", action="store_true")
    lc.set_defaults(run=cmd_learning_curve)

    sw = sub.add_parser("sweep", help="test error over a grid of reservoir hyperparameters (resumable; table "
                                      "and heat maps)")
    sw.add_argument("--experiment", type=_positive_int, default=3, help="the paper's experiment 1-5 (default 3)")
    sw.add_argument("--data", help="a store with full-rate readings (default: the experiment's trajectory 0 at "
                                   "the paper's length, generated under DIR/data)")
    sw.add_argument("--spectral-radius", dest="spectral_radius", type=_floats,
                    help="comma-separated (default 0,0.5,0.95,1.2,1.5)")
    sw.add_argument("--input-scaling", dest="input_scaling", type=_floats, help="comma-separated (default 0.5,1,2)")
    sw.add_argument("--leak-rate", dest="leak_rate", type=_floats, help="comma-separated (default 0.5,1)")
    sw.add_argument("--neurons", type=_ints, help="reservoir sizes (default 100,400)")
    sw.add_argument("--resample", type=_ints, help="resampling factors, from the full-rate readings (default 100)")
    sw.add_argument("--seeds", type=_positive_int, default=5, help="reservoirs per point (default 5)")
    sw.add_argument("--key", type=int, default=0, help="the reservoirs come from jax.random.PRNGKey(key)")
    sw.add_argument("--readout", choices=values(Readout), default="nested",
                    help="nested (default): the selection on the training folds, the paper's readout beside it; "
                         "paper: the paper's readout alone (the same paper column, far faster)")
    sw.add_argument("--out", required=True, help="output folder (a sweep there is continued)")
    sw.add_argument("--overwrite", action="store_true", default=False, help="start the sweep in --out anew")
    sw.add_argument("--quiet", action="store_true")
    sw.set_defaults(run=cmd_sweep)

    bl = sub.add_parser("baselines", help="trained GRU, LSTM and MLP beside the reservoir on the same folds and "
                                          "inputs (test error, training and inference time; resumable)")
    bl.add_argument("--experiment", type=_positive_int, default=3, help="the paper's experiment 1-5 (default 3)")
    bl.add_argument("--data", help="a store of the experiment's world (default: its trajectory 0 at the paper's "
                                   "length, generated under DIR/data)")
    bl.add_argument("--kinds", type=lambda t: tuple(t.split(",")), default=("gru", "lstm", "mlp"),
                    help="comma-separated networks among gru, lstm, mlp (default all three)")
    bl.add_argument("--seeds", type=_positive_int, default=3, help="initialisations of each network (default 3)")
    bl.add_argument("--reservoirs", type=_positive_int, default=30, help="reservoirs beside them (default 30)")
    bl.add_argument("--neurons", type=_positive_int, default=400, help="reservoir size (default 400)")
    bl.add_argument("--hidden", type=_ints, help="hidden sizes tried (default 32,64,128,256)")
    bl.add_argument("--learning-rates", dest="learning_rates", type=_floats,
                    help="AdamW learning rates tried (default 0.001,0.003,0.01,0.03)")
    bl.add_argument("--weight-decays", dest="weight_decays", type=_floats,
                    help="AdamW weight decays tried (default 0,0.001)")
    bl.add_argument("--max-epochs", dest="max_epochs", type=_positive_int, help="default 400")
    bl.add_argument("--patience", type=_positive_int, help="epochs without a better validation error (default 40)")
    bl.add_argument("--key", type=int, default=0, help="reservoirs and initialisations from PRNGKey(key)")
    bl.add_argument("--out", required=True, help="output folder (a run there is continued)")
    bl.add_argument("--overwrite", action="store_true", default=False, help="start the run in --out anew")
    bl.add_argument("--quiet", action="store_true")
    bl.set_defaults(run=cmd_baselines)

    v = sub.add_parser("render", help="off-screen MP4 of recorded trajectories (OSMesa)")
    v.add_argument("--data", nargs="+", required=True, help="one or more stores")
    v.add_argument("--predictions", help="an `rcnav train` output folder (predictions.npz) for the store")
    v.add_argument("--out", required=True, help="FILE.mp4 for one store, a folder for several")
    v.add_argument("--view", choices=values(View), default="top")
    v.add_argument("--width", type=_positive_int, default=640)
    v.add_argument("--height", type=_positive_int, default=480)
    v.add_argument("--fps", type=_positive_int, default=30)
    v.add_argument("--stride", type=_positive_int, default=5, help="control steps per frame")
    v.add_argument("--start", type=_nonneg_int, default=0, help="first control step")
    v.add_argument("--stop", type=_positive_int, help="last control step (exclusive)")
    v.add_argument("--overwrite", action="store_true")
    v.add_argument("--quiet", action="store_true")
    v.set_defaults(run=cmd_render)

    c = sub.add_parser("check", help="verify stores: schema, shapes, dtypes, ranges, NaN, checksums, "
                                     "completeness (exit 1 if any is unsound)")
    c.add_argument("stores", nargs="+")
    c.set_defaults(run=cmd_check)

    p = sub.add_parser("predict", help="apply a model saved by `rcnav train --save` to stores: predictions "
                                       "written per store, scored where the store has labels")
    p.add_argument("--model", required=True, help="a model file of `rcnav train --save`")
    p.add_argument("--data", nargs="+", required=True, help="stores, folders of stores or globs")
    p.add_argument("--out", required=True, help="folder for <store>.npz: classes and outputs of every reservoir "
                                                "(*_all) and reservoir 0's, which `rcnav render --predictions` draws")
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(run=cmd_predict)

    x = sub.add_parser("explore", help="how well each store's trajectory explores its world: locations "
                                       "visited per third, loitering, touches, effective locations")
    x.add_argument("stores", nargs="+")
    x.set_defaults(run=cmd_explore)

    i = sub.add_parser("import", help="NumPy .npz or MATLAB .mat arrays -> a store rcnav train reads")
    i.add_argument("source")
    i.add_argument("--out", required=True, help="output store (NAME.zarr)")
    i.add_argument("--inputs-key", default="inputs")
    i.add_argument("--event-key", default="event")
    i.add_argument("--location-key", default="location")
    i.add_argument("--label-base", type=int, default=0, help="1 for 1-based (MATLAB) labels")
    i.add_argument("--overwrite", action="store_true")
    i.set_defaults(run=cmd_import)

    w = sub.add_parser("worlds", help="list the shipped worlds, or validate and summarise world files")
    w.add_argument("files", nargs="*", metavar="FILE.toml", help="world files to validate and summarise")
    w.set_defaults(run=cmd_worlds)

    s = sub.add_parser("show-world", help="draw a world top-down (PNG)")
    s.add_argument("world")
    s.add_argument("--out", required=True)
    s.add_argument("--overwrite", action="store_true")
    s.set_defaults(run=cmd_show_world)

    e = sub.add_parser("export-world", help="write a world as a stand-alone MJCF file")
    e.add_argument("world")
    e.add_argument("--out", required=True)
    e.add_argument("--overwrite", action="store_true")
    e.set_defaults(run=cmd_export_world)
    return top


def _one_line_warnings() -> None:
    """rcnav's own warnings (an underdetermined readout, a changed world file) as one line
    ``rcnav: warning: ...``."""
    import warnings

    from rcnav.reservoir.readout import UnderdeterminedWarning
    from rcnav.sim.dataset import WorldChangedWarning

    default = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, (UnderdeterminedWarning, WorldChangedWarning)):
            print(f"rcnav: warning: {message}", file=file or sys.stderr)
        else:
            default(message, category, filename, lineno, file, line)
    warnings.showwarning = show


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    enable_compile_cache()        # before JAX is imported; worker and child processes inherit it
    _one_line_warnings()
    from rcnav.analysis.render import RenderError, select_gl

    if args.command == "render" or getattr(args, "videos", False):   # a clear error before any work
        try:
            select_gl()
        except RenderError as exc:
            print(f"rcnav: error: {exc}", file=sys.stderr)
            return 2
    try:
        return args.run(args)
    except RcnavError as exc:    # every error of ours: bad input or a failed run, named in one line
        print(f"rcnav: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:       # the system refused something (a full disk, a permission)
        where = f" {exc.filename!r}" if exc.filename else ""
        print(f"rcnav: error:{where} {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rcnav: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
