"""Trained baselines beside the reservoir (``rcnav baselines``): a GRU, an LSTM and a memoryless
MLP (``reservoir.trained``) cross-validated on exactly the folds and inputs of the reservoir's
run on one of the paper's experiments, their test error, training time and inference time in
one table with the reservoir's (its selected readout, the paper's readout and the memoryless
reservoir, as ``rcnav reproduce`` trains them).

The data is the experiment's trajectory 0 at the paper's length (``reproduce.dataset_path``,
generated under ``DIR/data`` unless ``--data`` names a store). Output under ``--out``:
``baselines.csv`` (one row per model, rewritten atomically after each: a killed run continues
with the models it has not finished), ``baselines.json`` (what the rows depend on; another
configuration refuses the folder unless ``--overwrite``) and ``baselines.md`` (the table).
"""

from __future__ import annotations

import csv
import dataclasses
import statistics
import time
from pathlib import Path
from typing import Callable

import numpy as np

from rcnav.errors import RcnavError

from .experiments import EXPERIMENTS

ESN_MODELS = ("esn_selected", "esn_paper", "esn_memoryless")
COLUMNS = ("model", "test_error", "test_sd", "train_error", "train_seconds_per_seed", "inference_us_per_sample",
           "choice")
LABELS = {"esn_selected": "ESN, selected readout (nested CV)", "esn_paper": "ESN, the paper's readout",
          "esn_memoryless": "ESN memoryless (spectral radius 0), selected readout",
          "gru": "GRU (trained, early stopping)", "lstm": "LSTM (trained, early stopping)",
          "mlp": "MLP, memoryless (trained, early stopping)"}


class BaselineError(RcnavError, ValueError):
    """A baseline run that cannot run as asked (the message names the field and the value)."""


@dataclasses.dataclass(frozen=True)
class BaselineConfig:
    experiment: int = 3
    kinds: tuple[str, ...] = ("gru", "lstm", "mlp")
    seeds: int = 3                 # initialisations of each trained network
    reservoirs: int = 30           # the reservoir's seeds beside them (the paper's 30)
    neurons: int = 400
    key: int = 0
    data: str | None = None        # a store of the experiment's world (None: its trajectory 0)
    training: object = None        # reservoir.trained.Training (None: its defaults)

    def validate(self) -> "BaselineConfig":
        from rcnav.reservoir.config import ReservoirConfigError
        from rcnav.reservoir.recurrent import KINDS
        from rcnav.reservoir.trained import Training

        if self.experiment not in {e.id for e in EXPERIMENTS}:
            raise BaselineError(f"experiment = {self.experiment!r}: must be 1..{len(EXPERIMENTS)}")
        for k in self.kinds:
            if k not in KINDS:
                raise BaselineError(f"kinds: {k!r}: must be among {', '.join(KINDS)}")
        if len(set(self.kinds)) != len(self.kinds):
            raise BaselineError(f"kinds = {self.kinds!r}: names a network twice")
        for field in ("seeds", "reservoirs", "neurons"):
            value = getattr(self, field)
            if not isinstance(value, (int, np.integer)) or value < 1:
                raise BaselineError(f"{field} = {value!r}: must be an integer >= 1")
        if self.training is not None and not isinstance(self.training, Training):
            raise BaselineError(f"training = {self.training!r}: must be a reservoir.trained.Training")
        try:
            self.train_config.validate()
        except ReservoirConfigError as exc:
            raise BaselineError(str(exc)) from None
        return self

    @property
    def train_config(self):
        from rcnav.reservoir.trained import Training
        return Training() if self.training is None else self.training

    def identity(self) -> dict:
        """What every row depends on."""
        return {"experiment": self.experiment, "seeds": self.seeds, "reservoirs": self.reservoirs,
                "neurons": self.neurons, "key": self.key, "training": self.train_config._asdict(),
                "data": None if self.data is None else str(Path(self.data).resolve())}


def dataset(out: Path, config: BaselineConfig, progress: bool = True) -> Path:
    """The experiment's trajectory 0 at the paper's length, as ``rcnav reproduce`` writes it
    (generated unless a complete store of the same config is there), or ``config.data``."""
    from rcnav.sim.config import RolloutConfig
    from rcnav.sim.generate import generate

    from .reproduce import dataset_path, is_done, stale

    if config.data is not None:
        return Path(config.data)
    e = EXPERIMENTS[config.experiment - 1]
    rollout = RolloutConfig(world=e.world, steps=e.steps, seed=0, full_rate=False)
    path = dataset_path(out, e.world, e.steps, 0)
    if not is_done(path, rollout):
        generate(rollout, path, overwrite=stale(path, rollout, say=progress), progress=progress)
    return path


def per_sample_seconds(fn, args, samples: int, repeats: int = 5) -> float:
    """Median wall time of ``fn(*args)`` after its compilation, per sample."""
    import jax

    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(repeats):
        begin = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - begin)
    return statistics.median(times) / samples


def _errors(confusion: np.ndarray, reject: bool) -> tuple[np.ndarray, np.ndarray]:
    """(test, train) error per seed, pooled over the folds, of (S, k, 2, C, C) counts."""
    from rcnav.reservoir.metrics import rates

    error = rates(confusion.sum(axis=1), reject)["error"]          # (S, 2)
    return error[:, 1], error[:, 0]


def esn_rows(store: Path, config: BaselineConfig) -> list[dict]:
    """The reservoir's three rows: ``reproduce``'s training (nested readout with the paper's
    beside it, at the paper's radius and radius 0) on the store."""
    import jax
    import jax.numpy as jnp

    from rcnav import reservoir as R

    from .reproduce import PAPER_RADIUS, _train

    e = EXPERIMENTS[config.experiment - 1]
    arch = R.Architecture(n_neurons=config.neurons)
    begin = time.perf_counter()
    data, result = _train(store, e, config.reservoirs, arch, config.key)
    seconds = (time.perf_counter() - begin) / config.reservoirs
    reservoir = R.make_reservoirs(jax.random.PRNGKey(config.key), 1, data.inputs.shape[1], arch)
    reservoir = jax.tree.map(lambda x: x[0], reservoir)
    point = R.Hyperparameters(spectral_radius=PAPER_RADIUS)
    task = R.Task(data.n_classes, data.reject)
    readout = jnp.zeros((config.neurons + 1, task.n_outputs), jnp.float32)
    forward = jax.jit(lambda res, u, w: R.harvest(res, point, u)[0] @ w[:-1] + w[-1])
    inference = per_sample_seconds(forward, (reservoir, jnp.asarray(data.inputs), readout), len(data.inputs))
    rows = []
    for model, readout_name, h in (("esn_selected", "reported", 0), ("esn_paper", "paper", 0),
                                   ("esn_memoryless", "reported", 1)):
        test, train = result.error("test", readout_name)[h], result.error("train", readout_name)[h]
        rows.append({"model": model, "test_error": float(test.mean()), "test_sd": float(test.std()),
                     "train_error": float(train.mean()), "train_seconds_per_seed": seconds,
                     "inference_us_per_sample": 1e6 * inference,
                     "choice": f"{config.reservoirs} reservoirs of {config.neurons} neurons"})
    return rows


def trained_row(store: Path, config: BaselineConfig, kind: str, progress=None) -> dict:
    """One trained baseline's row (``reservoir.trained.cross_validate_trained``)."""
    import jax
    import jax.numpy as jnp

    from rcnav.reservoir.readout import Task
    from rcnav.reservoir.recurrent import init_params, logits
    from rcnav.reservoir.trained import cross_validate_trained

    from .train import load_task_data

    e = EXPERIMENTS[config.experiment - 1]
    data = load_task_data(store, e.task)
    training = config.train_config
    begin = time.perf_counter()
    result = cross_validate_trained(jax.random.PRNGKey(config.key), kind, data.inputs, data.classes,
                                    Task(data.n_classes, data.reject), e.folds, config.seeds, training,
                                    progress=progress)
    seconds = (time.perf_counter() - begin) / config.seeds
    test, train = _errors(result.confusion, data.reject)
    picks = [result.candidates[g] for g in result.chosen.ravel()]
    hidden = max(training.hidden, key=lambda h: sum(p["hidden"] == h for p in picks))     # the most chosen size
    params = init_params(jax.random.PRNGKey(0), kind, data.inputs.shape[1], hidden, data.n_classes)
    restart = jnp.zeros(len(data.inputs), bool).at[0].set(True)
    forward = jax.jit(lambda p, u: logits(p, kind, u, restart))
    inference = per_sample_seconds(forward, (params, jnp.asarray(data.inputs)), len(data.inputs))
    counts = {h: sum(p["hidden"] == h for p in picks) for h in training.hidden}
    choice = (f"hidden {'/'.join(f'{h}:{n}' for h, n in counts.items() if n)} of {len(picks)} fits, "
              f"median {int(np.median(result.epochs))} epochs")
    return {"model": kind, "test_error": float(test.mean()), "test_sd": float(test.std()),
            "train_error": float(train.mean()), "train_seconds_per_seed": seconds,
            "inference_us_per_sample": 1e6 * inference, "choice": choice}


def read_rows(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return [{k: (v if k in ("model", "choice") else float(v)) for k, v in row.items()}
                for row in csv.DictReader(f)]


def write_rows(path: Path, rows: list[dict]) -> None:
    """All rows in the order run, atomically (``resumable.write_rows``)."""
    from .resumable import write_rows as write
    write(path, rows, COLUMNS)


def run_baselines(out: str | Path, config: BaselineConfig, progress: bool = True, overwrite: bool = False,
                  on_model: Callable[[str], None] | None = None) -> list[dict]:
    """Runs (or continues) the comparison into ``out``; returns its rows (the reservoir's
    first). ``on_model`` is called with each finished model's name (after its row is written)."""
    from tqdm import tqdm

    from .resumable import claim_folder

    config = config.validate()
    out = Path(out)
    path = out / "baselines.csv"
    claim_folder(out, "baselines", config.identity(), [path, out / "baselines.md"], overwrite, BaselineError,
                 "baselines")
    store = dataset(out, config, progress)
    rows = read_rows(path)
    done = {r["model"] for r in rows}
    e = EXPERIMENTS[config.experiment - 1]
    if not set(ESN_MODELS) <= done:
        rows = [r for r in rows if r["model"] not in ESN_MODELS] + esn_rows(store, config)
        write_rows(path, rows)
        if on_model:
            on_model("esn")
    training = config.train_config
    per_kind = config.seeds * e.folds * (len(training.candidates()) + 1)
    for kind in config.kinds:
        if kind in done:
            continue
        with tqdm(total=per_kind, unit="fit", disable=not progress, desc=f"exp{e.id} {kind}") as bar:
            rows.append(trained_row(store, config, kind, progress=bar.update))
        write_rows(path, rows)
        if on_model:
            on_model(kind)
    wanted = set(ESN_MODELS) | set(config.kinds)
    mine = [r for r in rows if r["model"] in wanted]
    (out / "baselines.md").write_text(table(mine, config, store))
    return mine


def table(rows: list[dict], config: BaselineConfig, store: Path | None = None) -> str:
    e = EXPERIMENTS[config.experiment - 1]
    t = config.train_config
    lines = [f"# Trained baselines beside the reservoir: exp. {e.id} ({e.world}, {e.task})", "",
             f"Same {e.folds} contiguous outer folds and the same inputs for every model"
             + (f" (store {store})" if store else "") + f"; the paper's test error {100 * e.paper_test:.1f} %. "
             f"Trained networks: {config.seeds} initialisations each, {len(t.candidates())} candidates (hidden "
             f"{', '.join(map(str, t.hidden))} x learning rate {', '.join(f'{v:g}' for v in t.learning_rates)} x "
             f"weight decay {', '.join(f'{v:g}' for v in t.weight_decays)}) chosen on the last "
             f"{100 * t.validation:g} % of each outer training set, early stopping on it (patience {t.patience}, "
             f"at most {t.max_epochs} epochs), the choice refitted on the whole training set. Times on this "
             "machine, compilation included in training (the ESN's: its whole training, the paper's radius and "
             "radius 0 with both readouts, per reservoir); inference: one trained model's forward pass over the "
             "trajectory, compiled.", "",
             "| model | test error | train error | training s per seed | inference us per sample | choice |",
             "|---|---:|---:|---:|---:|---|"]
    for r in rows:
        lines.append(f"| {LABELS.get(r['model'], r['model'])} | {100 * r['test_error']:.1f} ± "
                     f"{100 * r['test_sd']:.1f} % | {100 * r['train_error']:.1f} % | "
                     f"{r['train_seconds_per_seed']:.1f} | {r['inference_us_per_sample']:.2f} | {r['choice']} |")
    return "\n".join(lines) + "\n"
