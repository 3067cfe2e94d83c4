"""Coverage of the reactive explorer on worlds nobody tuned it on, beside the shipped worlds.

The suite (``mjcf.mazes.suite``): 20 labmaze layouts by seed (4 sizes x seeds 0-4: rooms,
loops, open areas; a location point at every maze cell), the hand-written loop mazes and two
random loop mazes. Each world runs ``--steps`` control steps (default 180,000, the longest of
the paper's static runs) per trajectory seed with the C backend, one process per core; the
shipped worlds run their paper length (Table 1). Prints one table: locations, visited in the
whole run and per third, loitering, touches, effective number of locations
(``sim.exploration``), and the targets of issue 17 (>= 95 % of every suite world's locations;
every location of a shipped world in each third; loitering <= 1 %).

``--set dev`` runs the development set instead (``mjcf.mazes.dev_suite``: other labmaze seeds,
other halls of pillars and loop mazes, no shipped world), on which explorer changes are tried
before the suite sees them, so that the suite stays a set of worlds nobody tuned on.

    python bench/explore_suite.py [--set suite|dev] [--steps 180000] [--seeds 0]
                                  [--out bench/results/explore-suite-cpu2.md]
"""

from __future__ import annotations

import argparse
import os
import time


def _run(job):
    import numpy as np

    from rcnav.sim.backend_c import rollout_c
    from rcnav.sim.config import RolloutConfig
    from rcnav.sim.exploration import exploration_figures
    from rcnav.sim.world import make_world

    name, spec, steps, seed = job
    world = make_world(spec)
    config = RolloutConfig(world=name, steps=steps, seed=seed, chunk_steps=10_000, full_rate=False)
    parts = list(rollout_c(world, config))
    arrays = {k: np.concatenate([c.resampled[k] for c in parts]) for k in ("location", "pose", "contact")}
    return name, seed, exploration_figures(arrays["location"], arrays["pose"], arrays["contact"],
                                           len(world.spec.location_points))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=180_000)
    parser.add_argument("--seeds", default="0", help="trajectory seeds, comma-separated")
    parser.add_argument("--set", choices=("suite", "dev"), default="suite",
                        help="the suite beside the shipped worlds, or the development set alone")
    parser.add_argument("--out")
    args = parser.parse_args()
    from results_table import emit    # bench/ is first on sys.path when run as a script

    from rcnav.analysis.experiments import EXPERIMENTS
    from rcnav.mjcf import load_world
    from rcnav.mjcf.mazes import dev_suite, suite
    from rcnav.sim.processes import cpu_process_pool

    seeds = [int(s) for s in args.seeds.split(",")]
    shipped = [(e.world, load_world(e.world), e.steps) for e in EXPERIMENTS] if args.set == "suite" else []
    worlds = [(name, spec, args.steps) for name, spec in (suite() if args.set == "suite" else dev_suite()).items()]
    jobs = [(name, spec, steps, seed) for name, spec, steps in shipped + worlds for seed in seeds]
    start = time.perf_counter()
    with cpu_process_pool(min(len(jobs), os.cpu_count() or 1)) as pool:
        results = list(pool.map(_run, sorted(jobs, key=lambda j: -j[2])))
    wall = time.perf_counter() - start
    by_name = {(n, s): f for n, s, f in results}
    kinds = {name: "shipped" for name, _, _ in shipped}
    kinds.update({name: args.set for name, _, _ in worlds})
    what = ("shipped worlds at their paper length, the suite" if args.set == "suite" else "the development set")
    lines = [f"Explorer coverage, trajectory seeds {args.seeds}; {what} at {args.steps:,} control steps; "
             f"{len(jobs)} rollouts in {wall:.0f} s on "
             f"{os.cpu_count()} cores (C backend).", "",
             "| world | kind | seed | steps | locations | visited | per third | loitering | touches | "
             "effective locations | target met |",
             "|---|---|---:|---:|---:|---:|---|---:|---:|---:|---|"]
    missed = []
    for name, spec, steps in shipped + worlds:
        for seed in seeds:
            f = by_name[name, seed]
            n = f["n_locations"]
            if n == 0:                       # the corridors: no location points, loitering only
                ok = True
            elif kinds.get(name) == "shipped":
                ok = min(f["visited_per_third"]) == n
            else:
                ok = f["visited"] >= 0.95 * n
            ok = ok and f["loitering"] <= 0.01
            if not ok:
                missed.append(f"{name} s{seed}")
            visits = (f"{n} | {f['visited']} | {'/'.join(map(str, f['visited_per_third']))}" if n else "- | - | -")
            lines.append(f"| {name} | {kinds[name]} | {seed} | {steps:,} | {visits} | "
                         f"{100 * f['loitering']:.1f} % | "
                         f"{100 * f['touches']:.1f} % | {f['effective_locations']:.1f} | {'yes' if ok else '**no**'} |")
    lines += ["", f"targets met on {len(jobs) - len(missed)} of {len(jobs)} rollouts"
              + (f"; not met: {', '.join(missed)}" if missed else "")]
    emit(lines, args.out)


if __name__ == "__main__":
    main()
