"""Resampling by the paper's factor (sec. 4): block means of readings, block majority of labels.

Array-API code (numpy or jax.numpy). A block of ``factor`` control steps becomes one
sample: inputs, readings and positions are averaged over the block, the heading is
the circular mean, and a label is the block's most frequent value (the smallest one
on a tie).
"""

from __future__ import annotations

from .schema import SCHEMA, reservoir_inputs


def block_mean(xp, x, factor: int):
    """(T, ...) -> (T // factor, ...) means over consecutive blocks."""
    return xp.mean(x.reshape((x.shape[0] // factor, factor) + x.shape[1:]), axis=1).astype(x.dtype)


def block_heading(xp, heading, factor: int):
    """Circular mean of headings over blocks, in (-pi, pi]."""
    s = block_mean(xp, xp.sin(heading), factor)
    c = block_mean(xp, xp.cos(heading), factor)
    return xp.arctan2(s, c).astype(heading.dtype)


def block_majority(xp, labels, factor: int, n_classes: int, lowest: int = 0):
    """Most frequent label of each block; labels lie in ``lowest .. lowest + n_classes - 1``."""
    blocks = labels.reshape(labels.shape[0] // factor, factor) - lowest
    counts = xp.sum(blocks[:, :, None] == xp.arange(n_classes)[None, None, :], axis=1)
    return (xp.argmax(counts, axis=1) + lowest).astype(labels.dtype)


def resample_records(xp, full: dict, factor: int, n_locations: int, n_events: int) -> dict:
    """Resamples a chunk of full-rate records (``agent.StepRecord`` fields, stacked over time),
    each by its rule in ``schema.SCHEMA``.

    Returns:
      The resampled arrays, ``inputs`` (T, 35) first.
    """
    labels = {"location": (n_locations + 1, -1), "event": (n_events + 1, 0)}   # (classes, lowest)
    out = {}
    for name, field in SCHEMA.items():
        if field.rule == "inputs":
            continue
        x = full[name]
        if field.rule == "mean":
            out[name] = block_mean(xp, x if x.dtype == field.resampled else x.astype(getattr(xp, field.resampled)),
                                   factor)
        elif field.rule == "heading":
            out[name] = xp.concatenate([block_mean(xp, x[:, :2], factor),
                                        block_heading(xp, x[:, 2], factor)[:, None]], axis=-1)
        else:
            out[name] = block_majority(xp, x, factor, *labels[name])
    return {"inputs": reservoir_inputs(xp, out), **out}
