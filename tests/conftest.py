import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MUJOCO_GL", "osmesa")   # read once, when MuJoCo is first imported

from rcnav.compile_cache import enable_compile_cache  # noqa: E402
from rcnav.sim.determinism import deterministic_gpu  # noqa: E402

enable_compile_cache()   # as the command line does: every program compiled once per suite run
# XLA_FLAGS as `rcnav generate` sets them (no effect on a CPU, but part of every program's
# cache key): the MJX programs compiled here and in the commands' child processes are shared
deterministic_gpu()

import pytest  # noqa: E402

# jax_numpy_rank_promotion="raise" is not set globally: MJX itself relies on rank
# promotion (mjx.forward fails under it). Tests of our own JAX code use
# ``jax.numpy_rank_promotion("raise")`` locally.


@pytest.fixture(autouse=True)
def _environment_kept():
    """A test that runs the command line in this process (``main([...])``) leaves the
    environment as it found it: the commands set ``XLA_FLAGS`` for the rest of their
    process (host devices, deterministic kernels), and a later test's child process would
    inherit them, start other XLA devices and miss every program the suite compiled."""
    saved = dict(os.environ)
    yield
    if dict(os.environ) != saved:
        os.environ.clear()
        os.environ.update(saved)


@pytest.fixture(scope="session")
def worlds():
    from rcnav.sim.world import make_world
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = make_world(name)
        return cache[name]
    return get


# session fixtures that take a while to build: their tests form one xdist group, run in one
# worker, which builds the fixture once (pyproject's --dist loadgroup). So do the tests of each
# module that share one of its module-scoped fixtures (built twice when two workers ran them:
# 35-60 s of an MJX batch in test_faults, 32 s in test_determinism). Grouping every module
# whole measured slower: 1,310 s against 1,241 s cold on 2 cores.
SHARED = ("smoke_reproduction", "trajectory_stores")


def _group(item) -> str | None:
    names = getattr(item, "fixturenames", ())
    for name in SHARED:
        if name in names:
            return name
    module = item.nodeid.split("::")[0]
    defs = getattr(getattr(item, "_fixtureinfo", None), "name2fixturedefs", {})
    if any(d.scope == "module" and d.baseid == module for name in names for d in defs.get(name, ())):
        return module
    return None


def pytest_collection_modifyitems(config, items):
    """The check of the mujoco / mujoco-mjx pair runs first: a broken pair fails in
    seconds, before the long MJX tests. Tests of a SHARED fixture form one xdist group, and
    so do the tests of a module that use its module-scoped fixtures."""
    items.sort(key=lambda item: item.module.__name__ != "test_mjx_pair")
    if not config.pluginmanager.hasplugin("xdist"):      # run with -p no:xdist
        return
    for item in items:
        group = _group(item)
        if group:
            item.add_marker(pytest.mark.xdist_group(group))


@pytest.fixture(scope="session")
def trajectory_stores(tmp_path_factory):
    """Four short corridor_blink trajectories from random starts (seeds 0-3, 240 samples each),
    shared by the many-trajectory training tests."""
    from rcnav.sim.config import RolloutConfig
    from rcnav.sim.generate import generate_batch

    config = RolloutConfig(world="corridor_blink", steps=24_000, chunk_steps=6_000, seed=0, start="random",
                           full_rate=False)
    return generate_batch(config, tmp_path_factory.mktemp("trajectories"), 4, backend="c", progress=False)


@pytest.fixture(scope="session")
def smoke_reproduction(tmp_path_factory):
    """``reproduce`` at SMOKE_SCALE into a folder (its tables returned with it), shared by
    tests/test_reproduce.py and the README test (which reuses its datasets)."""
    from rcnav.analysis.experiments import SMOKE_SCALE
    from rcnav.analysis.reproduce import reproduce

    out = tmp_path_factory.mktemp("reproduce")
    return out, reproduce(out, SMOKE_SCALE, progress=False)
