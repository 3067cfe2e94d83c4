"""Imports ``mujoco.mjx`` lazily, with the "Failed to import warp" lines it prints hidden."""

from __future__ import annotations

import contextlib
import io
import os
import sys


def load_mjx():
    """Returns the ``mujoco.mjx`` module; anything it prints while importing is dropped."""
    if "mujoco.mjx" in sys.modules:
        return sys.modules["mujoco.mjx"]
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull, contextlib.redirect_stdout(io.StringIO()):
            os.dup2(devnull.fileno(), 1)
            from mujoco import mjx
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    return mjx
