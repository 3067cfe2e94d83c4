"""Small helpers for array-API code that runs on numpy and jax.numpy alike."""


def clip(xp, x, lo, hi):
    """``clip`` as maximum/minimum: the same result, and several times faster than
    ``numpy.clip`` on the tiny arrays of one control step."""
    return xp.minimum(xp.maximum(x, lo), hi)
