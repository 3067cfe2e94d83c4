"""Bitwise-reproducible GPU runs: XLA's deterministic kernels.

On a GPU, XLA's scatter (MJX's contact and constraint assembly uses it) adds with
atomics in whatever order the threads arrive, and autotuning may pick other kernels
from one compilation to the next; either changes the last bits of a rollout. With
``--xla_gpu_deterministic_ops`` the same command on the same card gives the same
stores bit for bit. XLA reads its flags when JAX starts its backends, so this must
run before the first JAX computation; it changes nothing on a CPU.
"""

from __future__ import annotations

import os

FLAG = "--xla_gpu_deterministic_ops=true"


def deterministic_gpu() -> None:
    """Adds XLA's deterministic-ops flag to ``XLA_FLAGS`` unless the user set it either way."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_gpu_deterministic_ops" not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} {FLAG}".strip()
