"""The reservoir: random matrices (sec. 2) and the harvesting of its states (eq. 1).

Time alignment: the state that has seen ``u(t)`` classifies sample ``t``::

    x(t) = (1 - a) x(t-1) + a tanh(s W_in [u(t); b] + W x(t-1)),   x(-1) = 0

which is the paper's eq. 1 with the time index shifted by one (its ``x(t+1)`` is our
``x(t)``); ``a`` (leak rate) = 1, ``s`` (input scaling) = 1 and ``b`` (bias input) = 0
give the paper's network exactly. All functions are for one reservoir; ``vmap`` them
over a batch of keys or hyperparameters.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .config import Architecture, Hyperparameters
from .lanes import Lanes

HIGHEST = jax.lax.Precision.HIGHEST   # full float32 products on GPUs (no TF32)
SQUARINGS = 12                        # spectral radius from ||W^(2^12)||^(2^-12), extrapolated


class Reservoir(NamedTuple):
    w_in: jax.Array     # (N, n_inputs + 1): input weights, last column for the bias input
    w_unit: jax.Array   # (N, N): recurrent weights scaled to spectral radius 1


def spectral_radius(w: jax.Array, squarings: int = SQUARINGS) -> jax.Array:
    """Largest absolute eigenvalue of a square matrix, by Gelfand's formula.

    ``L_j = log ||W^k||/k`` with ``k = 2^j`` (repeated squaring of the normalised matrix, the
    logarithms of the norms accumulated) tends to ``log rho`` with an error ``c / k``; the
    Richardson step ``2 L_J - L_(J-1)`` removes that term. Pure matrix products, fast on
    any device (``jnp.linalg.eigvals`` runs on the CPU only). For 400 x 400 Gaussian
    matrices, 12 squarings agree with ``numpy.linalg.eigvals`` to 1.5e-4 (worst of 60;
    the tests check 1e-3 over 30 seeds).
    """
    def square(carry, _):
        a, log_norm = carry
        a2 = jnp.matmul(a, a, precision=HIGHEST)
        n = jnp.linalg.norm(a2)
        log_norm = 2.0 * log_norm + jnp.log(n)
        return (a2 / n, log_norm), log_norm

    n0 = jnp.linalg.norm(w)
    safe = jnp.where(n0 > 0, n0, 1.0)
    _, log_norms = jax.lax.scan(square, (w / safe, jnp.log(safe)), None, length=squarings)
    level = log_norms[-2:] / 2.0 ** jnp.arange(squarings - 1, squarings + 1)
    return jnp.where(n0 > 0, jnp.exp(2.0 * level[1] - level[0]), 0.0)


def make_reservoir(key: jax.Array, n_inputs: int, arch: Architecture = Architecture()) -> Reservoir:
    """Draws one reservoir: W ~ N(0, 1) rescaled to unit spectral radius; sparse +-w W_in."""
    k_w, k_connect, k_sign = jax.random.split(key, 3)
    n = arch.n_neurons
    w = jax.random.normal(k_w, (n, n), jnp.float32)
    rho = spectral_radius(w)
    connect = jax.random.bernoulli(k_connect, arch.input_fraction, (n, n_inputs + 1))
    sign = jnp.where(jax.random.bernoulli(k_sign, 0.5, (n, n_inputs + 1)), 1.0, -1.0)
    w_in = jnp.where(connect, sign * arch.input_weight, 0.0).astype(jnp.float32)
    return Reservoir(w_in=w_in, w_unit=(w / rho).astype(jnp.float32))


def recurrent_weights(res: Reservoir, hyper: Hyperparameters) -> jax.Array:
    """W of the network: the unit-radius matrix times the spectral radius.

    ``harvest`` never forms it: it scales the product, ``rho (W_unit x)``, so that the
    points of a hyperparameter grid vmapped over one reservoir share its matrix (one
    matrix-matrix product per step, not one matrix per point)."""
    return res.w_unit * jnp.asarray(hyper.spectral_radius, jnp.float32)


def _drive(res: Reservoir, hyper: Hyperparameters, u: jax.Array) -> jax.Array:
    """``s (W_in [u; b])`` of inputs (..., n_inputs): (..., N)."""
    scale = jnp.asarray(hyper.input_scaling, jnp.float32)
    return scale * (jnp.matmul(u, res.w_in[:, :-1].T, precision=HIGHEST)
                    + jnp.asarray(hyper.bias_input, jnp.float32) * res.w_in[:, -1].reshape((1,) * (u.ndim - 1) + (-1,)))


def harvest(res: Reservoir, hyper: Hyperparameters, inputs: jax.Array,
            x0: jax.Array | None = None, unroll: int = 8, resets: jax.Array | Lanes | None = None
            ) -> tuple[jax.Array, jax.Array]:
    """States of the reservoir driven by ``inputs`` (T, n_inputs).

    ``resets`` (T,) bool: where true, the sample starts a new trajectory and the previous
    state is dropped (``x(t-1) = 0``), so that several trajectories concatenated harvest as
    each one alone from the zero state. Or the ``lanes.Lanes`` of such a sequence: its
    trajectories advance side by side, one matrix-matrix product per step (the same
    states to float32 rounding; samples in no lane get a zero state).

    Returns:
      (states (T, N) float32, last state (N,)): pass the state of a chunk's last real sample
      (``states[length - 1]``; the last state itself where the chunk is unpadded) as ``x0``
      of the next chunk to harvest a long sequence in pieces (the result equals one pass).
      With lanes, padding samples have zero states and the carried state enters lane 0.
    """
    n = res.w_unit.shape[0]
    x0 = jnp.zeros((n,), jnp.float32) if x0 is None else x0
    u = inputs.astype(jnp.float32)
    w_t = res.w_unit.T
    rho = jnp.asarray(hyper.spectral_radius, jnp.float32)
    a = jnp.asarray(hyper.leak_rate, jnp.float32)

    def step(x, d):
        x = (1.0 - a) * x + a * jnp.tanh(d + rho * jnp.matmul(x, w_t, precision=HIGHEST))
        return x, x

    def step_reset(x, xs):
        d, reset = xs
        return step(jnp.where(reset[..., None], 0.0, x), d)

    if isinstance(resets, Lanes):
        u = jnp.concatenate([u, jnp.zeros_like(u[:1])])[resets.take]               # (W, L, n_inputs)
        x = jnp.broadcast_to(x0, resets.take.shape[1:] + (n,))
        _, states = jax.lax.scan(step_reset, x, (_drive(res, hyper, u), resets.reset), unroll=unroll)
        states = jnp.concatenate([states.reshape(-1, n), jnp.zeros_like(x0)[None]])[resets.put]
        return states, states[-1]
    drive = _drive(res, hyper, u)
    if resets is None:
        last, states = jax.lax.scan(step, x0, drive, unroll=unroll)
    else:
        last, states = jax.lax.scan(step_reset, x0, (drive, jnp.asarray(resets, bool)), unroll=unroll)
    return states, last
