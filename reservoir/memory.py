"""How many reservoirs one compiled program may hold, from the device's memory.

Reservoirs are computed together by vmapping over a seed axis (on accelerators), so a
program's memory grows linearly with the reservoirs it holds: for the nested selection each
one carries its sub-blocks' sums and the inner fits of every ridge, (N + 1)^2 float64 each
(30 reservoirs of 2,000 neurons on 9,000 samples asked an H200 for 129 GiB). XLA states what
a compiled program needs (``Compiled.memory_analysis``) and the device what it may use
(``memory_stats()["bytes_limit"]``); :func:`fitting_group` compiles for all the reservoirs,
and for fewer while that is too much. On a CPU the device states no limit (and the seeds are
looped over, not vmapped): nothing is compiled twice there.
"""

from __future__ import annotations

import math
from typing import Callable

import jax

from .config import ReservoirConfigError

MEMORY_SHARE = 0.9      # of the device's limit: room for the allocator's fragmentation and the host copies
REMEDY = "fewer neurons, fewer samples (a larger resampling factor) or a smaller chunk"


def device_budget() -> int | None:
    """Bytes a program may use on one device of the default backend (None: not stated)."""
    stats = jax.local_devices()[0].memory_stats()
    if not stats or not stats.get("bytes_limit"):
        return None
    return int(stats["bytes_limit"] * MEMORY_SHARE)


def program_bytes(compiled) -> int:
    """Device bytes of a compiled program: arguments, outputs and temporaries (aliases once)."""
    m = compiled.memory_analysis()
    return int(m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes - m.alias_size_in_bytes)


def _size(n: int) -> str:
    return f"{n / 2 ** 30:.1f} GiB" if n >= 2 ** 30 else f"{n / 2 ** 20:.1f} MiB"


def fitting_group(compile_for: Callable[[int], object], n_seeds: int, budget: int | None,
                  what: str, unit: str = "reservoir") -> tuple[int, object]:
    """The largest balanced number of units (reservoirs in ``nested_cross_validate``, grid
    points in ``crossval.cross_validate``) per program that fits ``budget``, and that program
    compiled.

    ``compile_for(g)`` compiles the program for ``g`` of the ``n_seeds`` units. Starting from
    all of them, the group shrinks in proportion to the measured excess (memory is linear in
    the group), or halves where the compile itself runs out of device memory, and is balanced
    over the groups needed (30 seeds that fit 14 at a time run as 3 x 10). ``what`` names the
    workload in the error raised when even one ``unit`` does not fit.
    """
    group = n_seeds
    while True:
        compiled = _compiled(compile_for, group)
        if compiled is None:            # the compiler itself ran out of device memory: halve
            if group == 1:
                raise ReservoirConfigError(
                    f"{what}: the program of one {unit} does not compile in the device memory of "
                    f"{jax.local_devices()[0].device_kind}: {REMEDY}")
            group = _balanced(n_seeds, -(-group // 2), group)
            continue
        if budget is None:
            return group, compiled
        used = program_bytes(compiled)
        if used <= budget:
            return group, compiled
        if group == 1:
            raise ReservoirConfigError(
                f"{what}: one {unit} needs {_size(used)} on {jax.local_devices()[0].device_kind}, "
                f"over the {_size(budget)} it may use: {REMEDY}")
        group = _balanced(n_seeds, max(1, math.floor(group * budget / used)), group)


def _balanced(n_units: int, fits: int, group: int) -> int:
    """The group size, below ``group``, that splits ``n_units`` into as few even groups as
    groups of ``fits`` need."""
    groups = -(-n_units // fits)
    return min(group - 1, -(-n_units // groups))


def _compiled(compile_for: Callable[[int], object], group: int):
    """``compile_for(group)``, or None where compiling it ran out of device memory (XLA's GPU
    autotuner allocates the program's buffers to time its kernels: a program far over the
    device's memory fails there, before ``memory_analysis`` can be asked)."""
    try:
        return compile_for(group)
    except jax.errors.JaxRuntimeError as e:
        if "RESOURCE_EXHAUSTED" not in str(e):
            raise
        return None
