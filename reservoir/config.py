"""Hyperparameters of an Echo State Network: the paper's values are the defaults (sec. 2, 4).

Two parts: :class:`Architecture` fixes array shapes and how the random matrices are
drawn (static under ``jit``); :class:`Hyperparameters` is a pytree of scalars that
``vmap`` can sweep (a grid is the same tuple with array leaves).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from rcnav.errors import RcnavError


class ReservoirConfigError(RcnavError, ValueError):
    """A hyperparameter out of range; the message names the field and the value."""


class Architecture(NamedTuple):
    n_neurons: int = 400          # paper: 400 nodes
    input_fraction: float = 0.3   # each input reaches a neuron with this probability
    input_weight: float = 0.15    # connected input weights are -w or +w with equal probability


class Hyperparameters(NamedTuple):
    spectral_radius: float = 0.95  # of W; 0 gives W = 0 (the memoryless baseline)
    input_scaling: float = 1.0     # multiplies W_in u
    leak_rate: float = 1.0         # 1 = the paper's non-leaky update
    bias_input: float = 0.0        # value of a constant extra input (0 = off)
    ridge: float = 0.0             # Tikhonov term on the readout (0 = plain least squares)


MAX_NEURONS = 16_384     # a dense reservoir of this size is 1 GiB of float32 weights per seed


def validate_architecture(a: Architecture) -> Architecture:
    if not (isinstance(a.n_neurons, (int, np.integer)) and 1 <= a.n_neurons <= MAX_NEURONS):
        raise ReservoirConfigError(f"n_neurons = {a.n_neurons!r}: must be an integer in [1, {MAX_NEURONS}]")
    if not 0.0 < a.input_fraction <= 1.0:
        raise ReservoirConfigError(f"input_fraction = {a.input_fraction!r}: must lie in (0, 1]")
    if not (math.isfinite(a.input_weight) and a.input_weight > 0):
        raise ReservoirConfigError(f"input_weight = {a.input_weight!r}: must be finite and > 0")
    return a


_RANGES = {
    "spectral_radius": (0.0, None, "must be >= 0"),
    "input_scaling": (0.0, None, "must be >= 0"),
    "leak_rate": (0.0, 1.0, "must lie in (0, 1]"),
    "bias_input": (None, None, "must be finite"),
    "ridge": (0.0, None, "must be >= 0"),
}


def validate_hyperparameters(h: Hyperparameters) -> Hyperparameters:
    """Checks every value (scalars or grid arrays) and returns ``h`` unchanged."""
    for name, value in h._asdict().items():
        low, high, rule = _RANGES[name]
        v = np.asarray(value, np.float64)
        bad = ~np.isfinite(v)
        if low is not None:
            bad |= v <= low if name == "leak_rate" else v < low
        if high is not None:
            bad |= v > high
        if bad.any():
            raise ReservoirConfigError(f"{name} = {float(v[bad].ravel()[0])!r}: {rule}")
    return h


def hyperparameter_grid(**axes) -> Hyperparameters:
    """The outer product of the given value lists, flattened: leaves of shape (H,).

    ``hyperparameter_grid(spectral_radius=[0, 0.5, 0.95], ridge=[0, 1e-6])`` has 6 points;
    fields not named keep their defaults.
    """
    unknown = set(axes) - set(Hyperparameters._fields)
    if unknown:
        raise ReservoirConfigError(f"hyperparameter {sorted(unknown)[0]!r}: unknown "
                                   f"(known: {', '.join(Hyperparameters._fields)})")
    values = [np.atleast_1d(np.asarray(axes.get(f, d), np.float32))
              for f, d in zip(Hyperparameters._fields, Hyperparameters())]
    mesh = np.meshgrid(*values, indexing="ij")
    return validate_hyperparameters(Hyperparameters(*(jnp.asarray(m.ravel()) for m in mesh)))
