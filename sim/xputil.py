"""Small helpers for array-API code that runs on numpy and jax.numpy alike."""


def clip(xp, x, lo, hi):
    """``clip`` as maximum/minimum: the same result, and several times faster than
    ``numpy.clip`` on the tiny arrays of one control step."""
    return xp.minimum(xp.maximum(x, lo), hi)


def stack_last(xp, parts):
    """``stack(parts, axis=-1)`` of arrays of one shape, as a concatenation: the same result,
    and about 2.5 times faster than ``numpy.stack`` on the tiny arrays of one control step."""
    return xp.concatenate([x[..., None] for x in parts], axis=-1)
