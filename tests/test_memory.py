"""Reservoirs per program from the device's memory: the group search against a linear memory
model, and the nested selection run in the groups it finds (as on a GPU, where the seeds are
vmapped) against one program holding every reservoir."""

from __future__ import annotations

from types import SimpleNamespace

import jax
import numpy as np
import pytest

from rcnav import reservoir as R
from rcnav.reservoir import memory, nested
from rcnav.reservoir.config import ReservoirConfigError


def _fake(fixed: int, per_seed: int, compiled: list):
    """compile_for(g) whose program needs fixed + per_seed * g bytes; records each g."""
    def compile_for(g):
        compiled.append(g)
        stats = SimpleNamespace(argument_size_in_bytes=fixed, output_size_in_bytes=0,
                                temp_size_in_bytes=per_seed * g, alias_size_in_bytes=0)
        return SimpleNamespace(memory_analysis=lambda: stats, group=g)
    return compile_for


@pytest.mark.parametrize("budget, expected", [(None, 30), (10 ** 9, 30), (14_500, 10), (7_300, 6), (1_200, 1)])
def test_group_is_the_largest_balanced_one_that_fits(budget, expected):
    compiled = []
    group, program = memory.fitting_group(_fake(200, 1_000, compiled), 30, budget, "neurons = 400")
    assert group == expected and program.group == expected
    assert compiled[0] == 30 and compiled == sorted(compiled, reverse=True) and len(set(compiled)) == len(compiled)
    if budget is not None:
        assert 200 + 1_000 * group <= budget
        # balanced: as many groups as the largest fitting group needs, none larger than needed
        largest = (budget - 200) // 1_000
        assert group == -(-30 // -(-30 // largest))


def test_no_reservoir_fits_names_the_workload_and_the_sizes():
    with pytest.raises(ReservoirConfigError, match=r"neurons = 2000 on 9000 samples: one reservoir needs "
                                                   r"1\.1 MiB .* over the 0\.5 MiB"):
        memory.fitting_group(_fake(200_000, 1_000_000, []), 30, 2 ** 19, "neurons = 2000 on 9000 samples")


def test_a_program_the_compiler_cannot_fit_is_halved():
    """XLA's GPU autotuner allocates a program's buffers while compiling it: a group far over the
    device's memory fails in ``compile()`` (RESOURCE_EXHAUSTED) before its memory can be asked.
    Such a group halves (balanced) until one compiles, then the budget decides as before; any
    other compile error propagates, and one unit that cannot compile is refused by name."""
    compiled, fits = [], _fake(200, 1_000, [])

    def compile_for(g):
        compiled.append(g)
        if g > 10:
            raise jax.errors.JaxRuntimeError("RESOURCE_EXHAUSTED: Out of memory while trying to allocate 103.27GiB")
        return fits(g)

    group, program = memory.fitting_group(compile_for, 128, 7_300, "neurons = 2000")
    assert compiled == [128, 64, 32, 16, 8, 7] and group == program.group == 7     # 8 compiles, 8.2 kB > 7.3 kB
    group, _ = memory.fitting_group(compile_for, 30, None, "neurons = 2000")
    assert group == 8                                        # 30 -> 15 -> 8: no budget stated, the compiler decides

    def broken(g):
        raise jax.errors.JaxRuntimeError("INVALID_ARGUMENT: not a memory error")
    with pytest.raises(jax.errors.JaxRuntimeError, match="INVALID_ARGUMENT"):
        memory.fitting_group(broken, 30, 10 ** 9, "neurons = 2000")

    def never(g):
        raise jax.errors.JaxRuntimeError("RESOURCE_EXHAUSTED: Out of memory")
    with pytest.raises(ReservoirConfigError, match=r"neurons = 4000: the program of one grid point does not compile"):
        memory.fitting_group(never, 5, 10 ** 9, "neurons = 4000", unit="grid point")


def test_the_cpu_states_no_limit():
    if jax.default_backend() == "cpu":
        assert memory.device_budget() is None


@pytest.mark.slow
def test_nested_selection_in_fitted_groups_equals_one_program(monkeypatch):
    """vmapped seeds (``vectorize=True``, the accelerators' path) under a budget that holds two
    of five reservoirs: groups of two, two and one, the same choices and counts as
    one program of five; the float64 fits agree to the float32 harvest's rounding (a vmapped
    batch of another size rounds the harvest differently in its last bits)."""
    rng = np.random.default_rng(0)
    n, n_in = 300, 6
    u = rng.uniform(0, 1, (n, n_in)).astype(np.float32)
    classes = ((np.arange(n) // 23) % 4).astype(np.int32)
    res = R.make_reservoirs(jax.random.PRNGKey(0), 5, n_in, R.Architecture(n_neurons=20))
    grid = R.Hyperparameters(spectral_radius=np.array([0.5, 0.95], np.float32))
    task = R.Task(4, False)
    whole = nested.nested_cross_validate(res, grid, u, classes, task, 3, vectorize=True)

    measured = []
    program_bytes = memory.program_bytes
    monkeypatch.setattr(memory, "program_bytes", lambda c: measured.append(program_bytes(c)) or measured[-1])
    monkeypatch.setattr(nested, "device_budget", lambda: None)
    nested.nested_cross_validate(res, grid, u, classes, task, 3, vectorize=True)
    assert measured == []                                   # no limit stated: nothing measured
    monkeypatch.setattr(nested, "device_budget", lambda: 10 ** 12)
    nested.nested_cross_validate(res, grid, u, classes, task, 3, vectorize=True)
    five = measured[-1]
    budget = int(0.5 * five)                                 # memory is linear in the group: two fit, not three
    monkeypatch.setattr(nested, "device_budget", lambda: budget)
    grouped = nested.nested_cross_validate(res, grid, u, classes, task, 3, vectorize=True)
    assert measured[-1] <= budget < measured[-2]
    for field in ("paper_confusion", "confusion", "chosen", "inner_error", "inner_samples"):
        np.testing.assert_array_equal(getattr(grouped, field), getattr(whole, field), err_msg=field)
    for field in ("paper_readouts", "readouts"):     # the paper's fit is unregularised: its conditioning
        want = getattr(whole, field)                 # amplifies the harvest's float32 rounding (~1e-4 here)
        np.testing.assert_allclose(getattr(grouped, field), want, rtol=1e-3, atol=1e-4 * np.abs(want).max(),
                                   err_msg=field)

    monkeypatch.setattr(nested, "device_budget", lambda: 1000)
    with pytest.raises(ReservoirConfigError, match="neurons = 20 on 300 samples: one reservoir needs"):
        nested.nested_cross_validate(res, grid, u, classes, task, 3, vectorize=True)
