"""JAX's persistent compilation cache for rcnav's command line (and the test suite).

Every ``rcnav`` command compiles its JAX programs (reservoir harvests, nested selection,
MJX rollouts, the noise of the C backend) in a fresh process; with the cache a program
compiled once is loaded by every later command, worker process and child process with
the same shapes. On the 2-core machine a second ``rcnav train`` of one store (5 reservoirs
of 400 neurons) takes 5.8 s instead of 13.1 s, its result files byte-for-byte the same:
XLA compiles deterministically, and a loaded executable is the one compiled.

Set through environment variables before JAX is imported, so that child processes inherit
it. The user's own settings win: ``JAX_COMPILATION_CACHE_DIR`` (empty: no cache),
``JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS``, ``JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES``.
The Python API leaves JAX as the user configured it.
"""

from __future__ import annotations

import os
from pathlib import Path

CACHE_DIR = "JAX_COMPILATION_CACHE_DIR"
# JAX's defaults cache only programs that took >= 1 s to compile; rcnav's many small ones
# (one per fold, shape and readout) add up to most of a short command's compile time
EVERY_PROGRAM = {"JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0", "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0"}


def default_dir() -> Path:
    """``$XDG_CACHE_HOME/rcnav/jax``, or ``~/.cache/rcnav/jax``."""
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "rcnav" / "jax"


def enable_compile_cache() -> str | None:
    """Turns the cache on in this process's environment (see the module docstring); returns
    its folder, or None where it stays off (the user emptied ``JAX_COMPILATION_CACHE_DIR``,
    or the default folder cannot be made: the commands then compile as without it)."""
    if CACHE_DIR not in os.environ:
        path = default_dir()
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError:
            return None
        os.environ[CACHE_DIR] = str(path)
    for name, value in EVERY_PROGRAM.items():
        os.environ.setdefault(name, value)
    return os.environ[CACHE_DIR] or None
