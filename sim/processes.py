"""Child processes that keep JAX off the accelerator.

On a GPU machine every child would otherwise claim most of the GPU's memory for its
own JAX client (and fail): the children here do CPU work (C MuJoCo rollouts, store
writes, rendering). They are spawned, not forked: forking a process in which JAX runs
threads can deadlock the children.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor


@contextlib.contextmanager
def cpu_children():
    """While open, spawned children inherit ``JAX_PLATFORMS=cpu``."""
    saved = os.environ.get("JAX_PLATFORMS")
    os.environ["JAX_PLATFORMS"] = "cpu"
    try:
        yield multiprocessing.get_context("spawn")
    finally:
        if saved is None:
            os.environ.pop("JAX_PLATFORMS", None)
        else:
            os.environ["JAX_PLATFORMS"] = saved


class cpu_process_pool(ProcessPoolExecutor):
    """A pool of ``workers`` spawned processes whose JAX stays on the CPU."""

    def __init__(self, workers: int):
        # the children are spawned lazily, inheriting the environment at that moment,
        # so the setting is held for the pool's lifetime
        self._env = cpu_children()
        context = self._env.__enter__()
        try:
            super().__init__(workers, mp_context=context)
        except BaseException:
            self._env.__exit__(None, None, None)
            raise

    def shutdown(self, *args, **kwargs):
        try:
            super().shutdown(*args, **kwargs)
        finally:
            self._env.__exit__(None, None, None)
