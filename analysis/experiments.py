"""The paper's experiments as configs (Table 1, sec. 4-5), the kidnapping test and the ablation.

``PAPER_*`` are the figures of Table 1 (fractions). Steps are control steps before the
resampling by 100 (Table 1 lists the samples after it: 1200, 1200, 1800, 1200, 3600).
"""

from __future__ import annotations

import dataclasses

from rcnav.kinds import Task


@dataclasses.dataclass(frozen=True)
class Experiment:
    id: int
    world: str
    steps: int
    task: Task
    folds: int
    paper_train: float
    paper_test: float
    dynamic: bool        # dynamic objects in the world

    @property
    def name(self) -> str:
        return f"exp{self.id}"


EXPERIMENTS = (
    Experiment(1, "corridor", 120_000, "events", 3, 0.006, 0.010, False),
    Experiment(2, "corridor_blink", 120_000, "events", 3, 0.009, 0.042, True),
    Experiment(3, "maze64", 180_000, "location", 3, 0.029, 0.103, False),
    Experiment(4, "symmetric29", 120_000, "location", 3, 0.017, 0.124, False),
    Experiment(5, "maze64_moving", 360_000, "location", 6, 0.109, 0.221, True),
)


@dataclasses.dataclass(frozen=True)
class KidnapTest:
    """Train on exp. 3's data; on fresh trajectories of its world move the robot between
    two locations far apart, again and again (the paper: from 54 to 27, once)."""
    train_experiment: int = 3
    locations: tuple[int, int] = (27, 54)
    trajectories: int = 4
    steps: int = 60_000
    every: int = 5_000           # control steps between kidnappings (a multiple of 100)
    first_seed: int = 1000       # trajectory seeds: fresh, not those of the training data

    def kidnaps(self) -> tuple[tuple[int, int], ...]:
        return tuple((step, self.locations[i % 2])
                     for i, step in enumerate(range(self.every, self.steps, self.every)))


ABLATION_EXPERIMENTS = (3, 4, 5)

PAPER_TARGETS = {"kidnap_median_steps": 7, "ablation_points": 0.02, "baseline_factor": 2.0}


@dataclasses.dataclass(frozen=True)
class Scale:
    """How big a run is: the paper's (default) or ``--quick``."""
    steps_factor: float = 1.0
    seeds: int = 30
    neurons: int = 400
    kidnap: KidnapTest = KidnapTest()

    def steps(self, e: Experiment) -> int:
        return max(int(e.steps * self.steps_factor) // 1000 * 1000, 6000)


PAPER_SCALE = Scale()
# The paper's data lengths and reservoirs, 5 of them instead of 30, and one kidnapping trajectory
# instead of 4: with fewer samples or neurons the errors move by tens of points (training samples
# ~ weights), with fewer reservoirs only the sd does (5 and 30 agree within 0.2 points on every
# experiment with the selected readout, 0.6 with the paper's: bench/results/quick-vs-full-cpu2.md).
QUICK_SCALE = Scale(seeds=5, kidnap=KidnapTest(trajectories=1))
# the smallest run that exercises every step (6,000 control steps per dataset, 2 reservoirs of
# 20 neurons): to see the pipeline work in about a minute, not to read its numbers
SMOKE_SCALE = Scale(steps_factor=0.0, seeds=2, neurons=20, kidnap=KidnapTest(trajectories=1, steps=6000, every=2000))
