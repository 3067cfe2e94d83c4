"""The record schema: every array a rollout records, in one table.

One row per array: its dtype at the control rate (empty: not recorded per step, derived
when resampling), its dtype resampled, the names of its trailing dimensions, how a block
of ``resample_factor`` steps becomes one sample, the values it may hold, and whether it is
one of the reservoir's inputs (in the table's order: 17 distances, 17 colours, steering,
sec. 4 of the paper). The step record (``agent.StepRecord``), the store layout
(``store``), ``rcnav check``, resampling (``resample``), the in-memory rollout arrays and
the reservoir inputs are all derived from it: adding a sensor is a row here plus its
computation in ``agent.agent_step``.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

from rcnav.mjcf.constants import N_RAYS

Rule = Literal["inputs", "mean", "heading", "majority"]


class Field(NamedTuple):
    full: str                  # dtype per control step ("": derived at resampling, never recorded)
    resampled: str             # dtype per resampled sample
    dims: tuple[str, ...]      # trailing dimensions (after time)
    rule: Rule                 # inputs: the reservoir inputs; mean: block mean; heading: pose with a
                               # circular mean of its heading; majority: the block's most frequent label
    bounds: tuple[float, float] | Literal["label"] | None   # inclusive range; label: by the world
    reservoir_input: bool = False
    meaning: str = ""          # one control step's value (the README's table and each array's attrs)


SCHEMA: dict[str, Field] = {
    "inputs": Field("", "float32", ("input",), "inputs", None,
                    meaning="the reservoir inputs: 17 distances, 17 colours, steering"),
    "distance": Field("float32", "float32", ("ray",), "mean", (0.0, 1.0), reservoir_input=True,
                      meaning="distance from the rim over the sensor range, noisy, in [0, 1]; 1 = nothing in range"),
    "colour": Field("float32", "float32", ("ray",), "mean", (0.0, 1.0), reservoir_input=True,
                    meaning="class code of what the ray hits: 0 nothing, 1/3 wall, 2/3 obstacle, 1 target"),
    "contact": Field("uint8", "float32", ("ray",), "mean", (0.0, 1.0),
                     meaning="touch sensor at each of the 17 positions: 1 while touching"),
    "steering": Field("float32", "float32", (), "mean", (0.0, 1.0), reservoir_input=True,
                      meaning="steering adjustment, -15..+15 degrees mapped to [0, 1]"),
    "pose": Field("float32", "float32", ("pose_component",), "heading", None,
                  meaning="x, y [m], heading [rad]"),
    "location": Field("int16", "int16", (), "majority", "label",
                      meaning="nearest reachable location point, -1 where the world has none"),
    "event": Field("int8", "int8", (), "majority", "label", meaning="0 = no event, 1..n: the event's label"),
    "obstacles": Field("float32", "float32", ("obstacle", "obstacle_state"), "mean", None,
                       meaning="x, y [m], visible (1/0) of each dynamic obstacle"),
    "targets": Field("uint8", "float32", ("target",), "mean", (0.0, 1.0),
                     meaning="1 while a target is in its place"),
}
RECORDED = tuple(name for name, f in SCHEMA.items() if f.full)          # agent.StepRecord's fields
INPUTS = tuple(name for name, f in SCHEMA.items() if f.reservoir_input)  # concatenated in this order
FILL = {"location": -1}                                                   # written where nothing is known
# dimensions whose size is the same in every world (the others: obstacles, targets)
FIXED_DIMS = {"ray": N_RAYS, "pose_component": 3, "obstacle_state": 3}


def dims(n_obstacles: int, n_targets: int) -> dict[str, int]:
    """The size of every named dimension in a world with these obstacles and targets."""
    out = dict(FIXED_DIMS, obstacle=n_obstacles, target=n_targets)
    out["input"] = sum(_size(SCHEMA[name].dims, out) for name in INPUTS)
    return out


def _size(names: tuple[str, ...], sizes: dict[str, int]) -> int:
    n = 1
    for name in names:
        n *= sizes[name]
    return n


def input_columns(name: str) -> slice:
    """The columns of the reservoir inputs that hold the reading ``name`` (e.g. ``distance``)."""
    sizes = dims(0, 0)
    start = 0
    for field in INPUTS:
        width = _size(SCHEMA[field].dims, sizes)
        if field == name:
            return slice(start, start + width)
        start += width
    raise KeyError(f"{name!r} is not a reservoir input (inputs: {', '.join(INPUTS)})")


def record_shapes(sizes: dict[str, int]) -> dict[str, tuple[int, ...]]:
    """The per-step shape of every recorded array."""
    return {name: tuple(sizes[d] for d in SCHEMA[name].dims) for name in RECORDED}


def reservoir_inputs(xp, readings: dict):
    """The reservoir's inputs from the readings (the ``INPUTS`` arrays, concatenated)."""
    return xp.concatenate([readings[n] if SCHEMA[n].dims else readings[n][..., None] for n in INPUTS], axis=-1)


RESAMPLED_RULE = {
    "inputs": "distance, colour and steering resampled, side by side",
    "mean": "the mean of each block of resample_factor steps (a fraction for codes and flags)",
    "heading": "the block mean of x and y and the circular mean of the heading",
    "majority": "the block's most frequent value (the smallest on a tie)",
}


IMPORTED = {"inputs": "the reservoir inputs, one row per sample", "event": "0 = no event, 1..n: the event's label",
            "location": "location class, -1 where unknown"}


def description(name: str, group: str, imported: bool = False) -> str:
    """What array ``name`` of store group ``group`` ('full' or 'resampled') holds, as computed;
    ``imported``: a store of ``rcnav import`` (inputs and labels as given, not simulated)."""
    field = SCHEMA[name]
    if imported:
        return f"as imported (rcnav import), not simulated: {IMPORTED[name]}"
    if group == "full" or field.rule == "inputs":
        return field.meaning
    return f"{RESAMPLED_RULE[field.rule]} of: {field.meaning}"
