"""How the paper's event rule depends on what the paper leaves open: event duration and
sensor noise (exp. 1's corridor), beside rcnav's nested-selected readout.

For each variant the shipped `corridor` world file is copied with one field changed
(`duration` of every event, or `sensors.noise_sigma`), a paper-length dataset is
generated (120,000 control steps, trajectory seed 0) and both readouts are cross-validated
on the same reservoirs. Prints one table: the variant, the events' share of the samples,
test error of the paper's readout and of the selected one, the error of always answering
"no event", and both readouts' false-alarm rates. The shipped worlds are not changed.

    python bench/paper_rule.py [--seeds 30] [--out bench/results/paper-rule-cpu2.md]
"""

from __future__ import annotations

import argparse
import os
import re
import tempfile
import time
from pathlib import Path


STEPS = 120_000
DURATIONS = (1, 2, 3, 5, 8)        # resampled samples (the shipped worlds: 3)
NOISES = (0.0, 0.02, 0.05)         # sigma on normalised distances (the shipped worlds: 0.02)


def variant_file(folder: Path, duration: int, noise: float) -> Path:
    from rcnav import mjcf
    text = (Path(mjcf.__file__).parent / "worlds" / "corridor.toml").read_text()
    text = re.sub(r"(?m)^duration = \d+", f"duration = {duration}", text)
    text = re.sub(r"(?m)^noise_sigma = [0-9.]+", f"noise_sigma = {noise}", text)
    name = f"corridor_d{duration}_n{noise:g}".replace(".", "p")
    text = re.sub(r'(?m)^name = ".*"', f'name = "{name}"', text)
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


def _generate(job) -> str:
    from rcnav.sim.config import RolloutConfig
    from rcnav.sim.generate import generate

    world, out = job
    return str(generate(RolloutConfig(world=str(world), steps=STEPS, seed=0, full_rate=False), out, progress=False))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, default=30)
    parser.add_argument("--out")
    args = parser.parse_args()
    from results_table import emit    # bench/ is first on sys.path when run as a script
    os.environ.setdefault("XLA_FLAGS", f"--xla_force_host_platform_device_count={os.cpu_count() or 1}")
    from rcnav.analysis.train import TrainConfig, load_task_data, train
    from rcnav.reservoir.metrics import rates
    from rcnav.sim.processes import cpu_process_pool

    variants = sorted({(d, 0.02) for d in DURATIONS} | {(3, n) for n in NOISES})
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        jobs = [(variant_file(tmp, d, n), tmp / f"d{d}_n{n:g}.zarr") for d, n in variants]
        start = time.perf_counter()
        with cpu_process_pool(min(len(jobs), os.cpu_count() or 1)) as pool:
            list(pool.map(_generate, jobs))
        generated = time.perf_counter() - start
        for (d, n), (_, store) in zip(variants, jobs):
            data = load_task_data(store, "events")
            result = train(data, TrainConfig(task="events", seeds=args.seeds, readout="nested"))
            paper = rates(result.paper_confusion.sum(axis=2), True)
            selected = rates(result.confusion.sum(axis=2), True)
            rows.append((d, n, float((data.classes > 0).mean()), paper["error"][0, :, 1].mean(),
                         selected["error"][0, :, 1].mean(), selected["no_event_error"][0, :, 1].mean(),
                         paper["false_alarm_rate"][0, :, 1].mean(), selected["false_alarm_rate"][0, :, 1].mean()))
            print(rows[-1], flush=True)
    lines = [f"exp. 1 corridor, {STEPS:,} control steps (trajectory seed 0), {args.seeds} reservoirs of 400 "
             f"neurons, 3 folds; datasets generated in {generated:.0f} s. Shipped world: duration 3, noise 0.02.",
             "", "| event duration [samples] | noise sigma | event share | paper's readout: test error | "
             "selected: test error | 'no event' error | paper's false alarms | selected false alarms |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for d, n, share, p, s, none, fa_p, fa_s in rows:
        lines.append(f"| {d} | {n:g} | {100 * share:.1f} % | {100 * p:.1f} % | {100 * s:.1f} % | {100 * none:.1f} % | "
                     f"{100 * fa_p:.1f} % | {100 * fa_s:.1f} % |")
    emit(lines, args.out)


if __name__ == "__main__":
    main()
