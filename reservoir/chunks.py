"""Long sequences in chunks of one size, so that a harvest's memory is bounded by the chunk.

A chunk's harvest starts from the previous chunk's last state, so chunked states equal one
pass's; the last chunk is padded to the same size (one compiled shape), its padding
labelled -1 (counted nowhere) where labels go with it. A sequence no longer than the chunk
is one chunk of its own length, unpadded: the same program as an unchunked harvest.
"""

from __future__ import annotations

import numpy as np

CHUNK = 16_384      # samples harvested at once by the nested selection and the predictions


def chunk_size(n: int, chunk: int) -> int:
    """The size of every chunk of a sequence of ``n`` samples (``n`` itself when it fits one)."""
    return max(1, min(chunk, n))


def spans(n: int, size: int) -> list[tuple[int, int]]:
    """(start, stop) of the chunks of ``n`` samples."""
    return [(a, min(a + size, n)) for a in range(0, n, size)]


def padded(x: np.ndarray, a: int, b: int, size: int, value=0) -> np.ndarray:
    """``x[a:b]`` padded with ``value`` to ``size`` rows."""
    part = np.asarray(x[a:b])
    return np.pad(part, ((0, size - (b - a)),) + ((0, 0),) * (part.ndim - 1), constant_values=value)


def block_samples(bounds) -> np.ndarray:
    """(B, L) sample indices of the blocks ``bounds[j]:bounds[j + 1]``, each padded to the
    longest one's length L with ``bounds[-1]`` (one past the last sample: the caller appends
    a padding row there). A function mapped over the padded blocks is compiled once; a loop
    written out per block put one copy of it per block in the program."""
    bounds = np.asarray(bounds)
    lengths = np.diff(bounds)
    offset = np.arange(lengths.max())
    return np.where(offset < lengths[:, None], bounds[:-1, None] + offset, bounds[-1])


def padded_rows(x, sample: np.ndarray, value=0):
    """``x`` (T, ...) gathered at ``sample`` (from ``block_samples``), index T reading ``value``."""
    import jax.numpy as jnp

    return jnp.concatenate([x, jnp.full((1,) + x.shape[1:], value, x.dtype)])[sample]
