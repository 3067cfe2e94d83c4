"""Random draws of a rollout, from explicit JAX keys.

The draws of resampled block ``b`` come from ``fold_in(key(seed), b)`` alone, so they
do not depend on how a rollout is split into chunks, nor on the backend: the C and
MJX backends see the same noise for the same seed.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from rcnav.mjcf.constants import N_RAYS


class StepNoise(NamedTuple):
    distance: jax.Array   # (T, 17) standard normal
    wander: jax.Array     # (T,) standard normal
    blink: jax.Array      # (T, K) uniform [0, 1)
    switch: jax.Array     # (T,) uniform [0, 1): the explorer's random side switches


def rollout_key(seed: int) -> jax.Array:
    return jax.random.PRNGKey(seed)


@partial(jax.jit, static_argnames=("n_blocks", "factor", "n_obstacles"))
def block_noise(key, first_block, n_blocks: int, factor: int, n_obstacles: int) -> StepNoise:
    """Draws for blocks ``first_block .. first_block + n_blocks - 1`` (``factor`` steps each)."""
    def one(b):
        k_dist, k_wander, k_blink, k_switch = jax.random.split(jax.random.fold_in(key, b), 4)
        return StepNoise(jax.random.normal(k_dist, (factor, N_RAYS), jnp.float32),
                         jax.random.normal(k_wander, (factor,), jnp.float32),
                         jax.random.uniform(k_blink, (factor, n_obstacles), jnp.float32),
                         jax.random.uniform(k_switch, (factor,), jnp.float32))
    draws = jax.vmap(one)(first_block + jnp.arange(n_blocks))
    return jax.tree.map(lambda x: x.reshape((n_blocks * factor,) + x.shape[2:]), draws)


def chunk_noise(key, first_block: int, n_blocks: int, factor: int, n_obstacles: int) -> StepNoise:
    """``block_noise`` as NumPy float32 arrays, drawn one block per call: the C backend's
    chunks differ in length from one run to the next, and a program per length cost 2-5 s
    of compilation each (the same draws bit for bit: tests/test_step.py)."""
    blocks = [block_noise(key, b, 1, factor, n_obstacles) for b in range(first_block, first_block + n_blocks)]
    return StepNoise(*(np.concatenate([np.asarray(b[j]) for b in blocks]) for j in range(len(StepNoise._fields))))
