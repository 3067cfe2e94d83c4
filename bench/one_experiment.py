"""One experiment of the reproduction over several trajectory seeds: its datasets generated
(C MuJoCo, in lockstep over the cores) and both readouts trained and tested on each, as
``rcnav reproduce`` does for every experiment; prints one table (test error per trajectory,
mean and sd over trajectories, the memoryless baseline, where the errors lie, exploration of
each trajectory).

    python bench/one_experiment.py --experiment 5 --trajectories 5 [--seeds 5] --out-dir /tmp/e5 [--out F.md]

``--seeds`` reservoirs per trajectory (default: the quick scale's, within 0.2 points of 30 on
the same datasets: bench/results/quick-vs-full-cpu2.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--experiment", type=int, required=True)
    parser.add_argument("--trajectories", type=int, default=5)
    parser.add_argument("--seeds", type=int)
    parser.add_argument("--out-dir", required=True)
    parser.add_argument("--out")
    args = parser.parse_args()
    from results_table import emit    # bench/ is first on sys.path when run as a script

    os.environ.setdefault("XLA_FLAGS", f"--xla_force_host_platform_device_count={os.cpu_count() or 1}")
    import numpy as np

    from rcnav import reservoir as R
    from rcnav.analysis.experiments import EXPERIMENTS, QUICK_SCALE
    from rcnav.analysis.reproduce import dataset_path, is_done, run_experiment
    from rcnav.sim.config import RolloutConfig
    from rcnav.sim.generate import generate_batch

    e = EXPERIMENTS[args.experiment - 1]
    scale, out = QUICK_SCALE, Path(args.out_dir)
    seeds = args.seeds or scale.seeds
    steps = scale.steps(e)
    folder = dataset_path(out, e.world, steps, 0).parent
    start = time.perf_counter()
    config = RolloutConfig(world=e.world, steps=steps, seed=0, full_rate=False)
    if not all(is_done(dataset_path(out, e.world, steps, t), dataclasses.replace(config, seed=t))
               for t in range(args.trajectories)):        # complete stores of this code are reused
        generate_batch(config, folder, args.trajectories, backend="c", progress=False, overwrite=True)
    generation = time.perf_counter() - start
    start = time.perf_counter()
    result = run_experiment(out, e, scale, seeds, args.trajectories, R.Architecture(n_neurons=scale.neurons))
    training = time.perf_counter() - start
    lines = [f"exp. {e.id} ({e.world}, {e.task}), {args.trajectories} trajectory seeds x {seeds} reservoirs of "
             f"{scale.neurons} neurons, {steps:,} control steps each; {os.cpu_count()} CPU cores "
             f"({platform.machine()}); test error, mean over reservoirs", "",
             "| readout | " + " | ".join(f"traj. {t}" for t in range(args.trajectories))
             + " | mean ± sd over trajectories | memoryless | paper's figure |",
             "|---|" + "---:|" * (args.trajectories + 3)]
    for name, label in (("paper", "paper's"), ("selected", "selected")):
        test = [float(np.mean(x)) for x in result.errors[name]["test"]]
        memoryless = float(np.mean([np.mean(x) for x in result.errors[name]["baseline_test"]]))
        lines.append(f"| {label} | " + " | ".join(f"{100 * x:.1f} %" for x in test)
                     + f" | {100 * np.mean(test):.1f} ± {100 * np.std(test):.1f} % | {100 * memoryless:.1f} % | "
                     f"{100 * e.paper_test:.1f} % |")
    from rcnav.analysis.report import anatomy_markdown, table1_rows
    lines += [""] + anatomy_markdown(table1_rows([result])).rstrip().split("\n")   # the report's own table
    if e.task == "events":
        counts = result.anatomy["selected"]["slips_by_event"]
        lines += ["", "Slips of the selected readout by event (summed over reservoirs and trajectories): "
                  + ", ".join(f"E{k + 1} {n}" for k, n in enumerate(counts))]
    lines += ["", "| traj. | visited | per third | loitering | touches | effective locations |",
              "|---:|---:|---|---:|---:|---:|"]
    for t, x in enumerate(result.exploration):
        if x:
            lines.append(f"| {t} | {x['visited']} / {x['n_locations']} | {x['visited_per_third']} | "
                         f"{100 * x['loitering']:.1f} % | {100 * x['touches']:.1f} % | "
                         f"{x['effective_locations']:.1f} |")
    lines += ["", f"wall: generation {generation:.0f} s, training and test {training:.0f} s"]
    emit(lines, args.out)


if __name__ == "__main__":
    main()
